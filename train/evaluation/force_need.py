"""How much of a policy's force the wrench it applies needs: at every step the least max normal
force that applies the fingers' own wrench ``W F`` (the minimax distribution, eq. 36-37),
against the max normal force the fingers used. The difference is force that cancels among the
fingers (squeezing the object) instead of moving it. And how much of the need is the wrench's
step-to-step variation: the least max normal force of the wrench averaged over a few steps (a
policy whose forces chatter at the control rate needs more than its mean wrench does)."""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.coordination import least_max_normal
from coop_env import EnvConfig
from train.evaluation.protocol import evaluate_policy_on_seeds

__all__ = ["needed_normal", "moving_mean", "force_need"]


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


def moving_mean(x: np.ndarray, window: int) -> np.ndarray:
    """The centred mean of ``x`` (T, B, ...) over ``window`` steps along time, within each episode's
    finite steps (NaN after it ended; fewer steps at its ends)."""
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be a positive int, got {window!r}")
    live = np.isfinite(x)
    c = np.cumsum(np.where(live, x, 0.0), axis=0)
    n = np.cumsum(live, axis=0)
    c, n = np.concatenate([np.zeros_like(c[:1]), c]), np.concatenate([np.zeros_like(n[:1]), n])
    T, h = x.shape[0], window // 2
    hi, lo = np.minimum(np.arange(T) + window - h, T), np.maximum(np.arange(T) - h, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (c[hi] - c[lo]) / (n[hi] - n[lo])
    return np.where(live, out, np.nan)


def force_need(policy: Any, config: EnvConfig, seeds: list[int], options: dict[str, Any] | None = None,
               window: int = 5) -> list[dict[str, float]]:
    """Per evaluation episode: ``mean_max_normal`` (the time mean of ``max_i F_in``, the protocol's
    metric), ``mean_needed_normal`` (the time mean of :func:`needed_normal`), ``excess``
    (``1 - needed / used``: the share of the force that does not move the object),
    ``mean_needed_smooth`` (the same need of the fingers' forces averaged over ``window`` control
    steps, :func:`moving_mean`: what the wrench needs without its step-to-step variation) and
    ``normal_rate`` (the mean ``|F_in(t+1) - F_in(t)|`` over fingers and steps, N per step)."""
    tr = evaluate_policy_on_seeds(policy, config, seeds, traces=True, options=options)["traces"]
    used, needed = np.nanmean(tr["max_normal"], axis=0), np.nanmean(needed_normal(tr, config), axis=0)
    smooth = {k: moving_mean(tr[k], window) for k in ("normal_forces", "tangential_forces")}
    needed_smooth = np.nanmean(needed_normal(smooth, config), axis=0)
    rate = np.nanmean(np.abs(np.diff(tr["normal_forces"], axis=0)), axis=(0, 2))
    return [{"seed": int(s), "mean_max_normal": float(u), "mean_needed_normal": float(n),
             "excess": float(1.0 - n / u) if u > 0 else 0.0, "mean_needed_smooth": float(m),
             "normal_rate": float(r)}
            for s, u, n, m, r in zip(seeds, used, needed, needed_smooth, rate, strict=True)]
