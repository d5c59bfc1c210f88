"""Flags shared by the commands that evaluate policies (``evaluate``, ``compare``) and by the
studies in ``docs/`` that do: one definition of the evaluation protocol's arguments."""

from __future__ import annotations

import argparse

from coop_env.config import add_env_arguments
from train.evaluation.splits import SPLITS

__all__ = ["add_evaluation_arguments", "add_study_arguments"]


def add_evaluation_arguments(parser: argparse.ArgumentParser) -> None:
    """``--episodes``, ``--seed`` (the evaluation seed list), ``--split`` and
    ``--allow-reward-difference``."""
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed list index")
    parser.add_argument("--split", choices=SPLITS, default="id",
                        help="id: the preset's friction draws; ood: held-out friction outside the "
                             "training ranges; both: the two and the generalisation gap")
    parser.add_argument("--allow-reward-difference", action="store_true",
                        help="accept runs trained with other reward weights (same dynamics); the "
                             "evaluation's reward (the first run's, or the flags') defines the "
                             "return column")


def add_study_arguments(parser: argparse.ArgumentParser, split: bool = True) -> None:
    """``--policy`` (analytic names or run directories), ``--episodes``, ``--seed`` and (``split``)
    ``--split`` (one split: ``id`` or ``ood``), then the env flags: the arguments of the ``docs/``
    studies that evaluate policies (``docs/force_need.py``, ``docs/tracking_phases.py``,
    ``docs/held_out_factors.py``)."""
    parser.add_argument("--policy", nargs="+", required=True, help="analytic policy names or run directories")
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed list index")
    if split:
        parser.add_argument("--split", choices=tuple(s for s in SPLITS if s != "both"), default="id")
    add_env_arguments(parser)
