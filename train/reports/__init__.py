"""Comparisons of runs against the planner: ``compare`` (the evaluations and files), ``tables``,
``plots`` and ``marl_eval`` (the marl-eval JSON)."""
