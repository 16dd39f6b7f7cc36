"""ltima: the MILP expert (:mod:`ltima.experts`), the learning layer (:mod:`ltima.training`) and
the ``ltima`` command line (:mod:`ltima.cli`) around the :mod:`ltima_gym` environment.

Importing ``ltima`` imports nothing else: each subpackage is imported where it is used, so that
``import ltima_gym`` never pulls in a solver or torch and ``ltima --help`` stays fast.
"""

__version__ = "0.2.0"
