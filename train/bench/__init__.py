"""Benchmarks: ``timing`` (the clock), ``machine`` (what it ran on), ``ours`` (our figures),
``coordination`` (the solvers), ``peers`` (MPE2 and VMAS, one table), ``suite`` (the run, ratios and
targets), ``table``, ``profile`` and ``training`` (``coop-push bench --train``)."""
