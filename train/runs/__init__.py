"""The run directory, shared by the learners: ``checkpoint`` (whole, atomic checkpoints), ``run_dir``
(``config.json``, reading any run back) and ``logs`` (``eval_log.csv``, ``progress.csv``,
``evaluations.npz``)."""
