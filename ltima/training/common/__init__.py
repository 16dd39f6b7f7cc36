"""What every trainer and the evaluation share: the suites and the seed split (``suites``), data
paths (``paths``), demonstration datasets (``dataset``), extra network inputs (``features``),
run folders and validation logs (``runs``), env contracts (``envs``), hyperparameter files
(``hyperparams``) and parallel task runners (``parallel``)."""
