"""How much of a policy's force the wrench it applies needs: at every step the least max normal
force that applies the fingers' own wrench ``W F`` (the minimax distribution, eq. 36-37),
against the max normal force the fingers used. The difference is force that cancels among the
fingers (squeezing the object) instead of moving it."""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.coordination import least_max_normal
from coop_env import EnvConfig
from train.evaluation.protocol import evaluate_policy_on_seeds

__all__ = ["needed_normal", "force_need"]


def needed_normal(traces: dict[str, np.ndarray], config: EnvConfig) -> np.ndarray:
    """(T, B) least ``max_i F_in`` (eq. 37, with the config's finger friction ``mu_f`` and
    ``f_max``) of the wrench the fingers applied at each step of ``traces``
    (:func:`~train.evaluation.protocol.evaluate_policy_on_seeds`'s), NaN after an episode ended.
    The body-frame wrench ``W F`` (eq. 4) is used: the world-frame ``G(theta) F = R(theta) W F``
    (eq. 36) has the same force distributions."""
    fn, ft = traces["normal_forces"], traces["tangential_forces"]
    T, B, N = fn.shape
    live = np.isfinite(fn).all(axis=-1)
    out = np.full((T, B), np.nan)
    out[live] = least_max_normal(config.grasp.W, np.stack([fn, ft], axis=-1)[live], config.mu_f, config.f_max)
    return out


def force_need(policy: Any, config: EnvConfig, seeds: list[int],
               options: dict[str, Any] | None = None) -> list[dict[str, float]]:
    """Per evaluation episode: ``mean_max_normal`` (the time mean of ``max_i F_in``, the protocol's
    metric), ``mean_needed_normal`` (the time mean of :func:`needed_normal`) and ``excess``
    (``1 - needed / used``: the share of the force that does not move the object)."""
    tr = evaluate_policy_on_seeds(policy, config, seeds, traces=True, options=options)["traces"]
    used, needed = np.nanmean(tr["max_normal"], axis=0), np.nanmean(needed_normal(tr, config), axis=0)
    return [{"seed": int(s), "mean_max_normal": float(u), "mean_needed_normal": float(n),
             "excess": float(1.0 - n / u) if u > 0 else 0.0} for s, u, n in zip(seeds, used, needed, strict=True)]
