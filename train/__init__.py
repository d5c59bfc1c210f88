"""coop-push's training layer: learners, evaluation, reports, experiments, benchmarks, command line.

Subpackages from the bottom up, each importing only those below it (docs/design.md, "train"):
``config`` (settings, method table, flags; no torch) and ``evaluation`` (the protocol and its
statistics); ``runs`` (the run directory); ``learners`` (``sb3``, ``rllib``); ``reports``;
``experiments`` and ``bench``; ``commands`` (one module per ``coop-push`` subcommand) and ``cli``.
"""
