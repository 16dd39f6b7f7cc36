"""The ``ltima`` command line: the one place that wires the env, the expert and the learners.

Each command's module imports its layers inside the command, so ``ltima --help`` stays fast and
``import ltima_gym`` never pulls in a solver or torch.
"""
