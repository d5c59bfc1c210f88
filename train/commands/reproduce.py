"""``coop-push reproduce``: the paper's Section IV reproduction (figures, ``summary.json``), which
lives with the planner in :mod:`baselines.reproduce`."""

from __future__ import annotations

from baselines.reproduce import add_arguments, run

__all__ = ["add_arguments", "run"]
