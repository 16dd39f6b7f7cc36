"""Learning from the MILP expert: suites, evaluation, demonstrations, BC, DAgger, RL.

Rooms by job, each importing only the rooms below it (checked by ``tests/test_imports.py`` and
``lint-imports``)::

    rl, imitation     the trainers (never importing each other)
    evaluation        fly, score, report, the exact reference
    policies          networks, checkpoints, the SB3 adapter, the shield, the spec registry
    common            suites, datasets, features, run folders, env contracts, data paths

``ltima.training`` imports :mod:`ltima_gym` and :mod:`ltima.experts`; neither imports it, and
nothing in it imports the command line.
"""
