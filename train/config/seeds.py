"""The three disjoint seed ranges: training, validation (evaluations during training) and evaluation.

A training seed is below :data:`TRAIN_SEED_LIMIT`; the periodic evaluation of a training run uses
the held-out episodes :func:`validation_seeds` (from :data:`VALIDATION_SEED_BASE` on), and every
reported evaluation uses :func:`evaluation_seeds` (from :data:`TEST_SEED_BASE` on), so no
evaluation episode is ever trained on. Each seed is the ``reset(seed=...)`` of one episode.
"""

from __future__ import annotations

import numbers

__all__ = ["TRAIN_SEED_LIMIT", "VALIDATION_SEED_BASE", "TEST_SEED_BASE", "validation_seeds",
           "evaluation_seeds"]

#: training seeds must be below this; validation and evaluation seeds live above it
TRAIN_SEED_LIMIT = 1_000_000
VALIDATION_SEED_BASE = 10_000_000_000
TEST_SEED_BASE = 20_000_000_000
#: episodes per seed list at most (the lists of neighbouring seeds must not overlap)
MAX_EPISODES = 1000


def _is_int(x: object) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def validation_seeds(seed: int, n: int) -> list[int]:
    """Held-out per-episode seeds for the periodic evaluation of the training run ``seed``."""
    return [VALIDATION_SEED_BASE + MAX_EPISODES * int(seed) + k for k in range(n)]


def evaluation_seeds(seed: int = 0, n: int = 32) -> list[int]:
    """The fixed per-episode evaluation seeds of list ``seed`` (``n`` <= 1000 episodes)."""
    if not _is_int(seed) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if not _is_int(n) or not 1 <= n <= MAX_EPISODES:
        raise ValueError(f"episodes must be an int in [1, {MAX_EPISODES}], got {n!r}")
    return [TEST_SEED_BASE + MAX_EPISODES * int(seed) + k for k in range(int(n))]
