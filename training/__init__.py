"""Learning from the MILP expert: suites, evaluation, demonstrations, BC, DAgger, RL.

``training`` imports ``ltima_gym`` and ``experts``; neither imports it.
"""
