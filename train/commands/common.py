"""Flags shared by the commands that evaluate policies (``evaluate``, ``compare``): one definition
of the evaluation protocol's arguments."""

from __future__ import annotations

import argparse

from train.evaluation.splits import SPLITS

__all__ = ["add_evaluation_arguments"]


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
