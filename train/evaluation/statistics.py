"""Statistics of evaluation scores (after rliable, Agarwal et al. 2021, "Deep RL at the edge of the
statistical precipice"; implemented here with numpy, rliable itself fails to import with pandas 3).

Over the episodes of one policy: the interquartile mean (IQM, the mean of the middle 50 %) and a 95 %
percentile-bootstrap interval of it (:func:`aggregate`). Over a method's runs (training seeds):

- scores of a method form a matrix ``(runs, episodes)``; the evaluation episodes play the role of
  rliable's tasks (the same episodes for every method);
- the IQM over all entries of the matrix;
- 95 % stratified bootstrap interval (:func:`stratified_bootstrap`): each replicate resamples, for
  every episode column, the runs with replacement (rliable's stratified bootstrap) and resamples the
  episode columns with replacement too, so the interval covers both training-seed and
  evaluation-episode variability (for a single deterministic policy it reduces to the episode
  bootstrap);
- probability of improvement ``P(X better than Y)`` (:func:`probability_of_improvement`): for each
  episode the fraction of run pairs (one run of X, one of Y) where X is better (ties count 1/2),
  averaged over episodes (rliable's ``probability_of_improvement``); "better" is lower for errors and
  forces, higher for success and return; interval from the same bootstrap.

And the generalisation gap between two splits (:func:`generalisation_gap`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import trim_mean

from train.evaluation.protocol import METRICS

__all__ = ["iqm", "bootstrap_ci", "aggregate", "stratified_bootstrap", "probability_of_improvement",
           "aggregate_matrix", "generalisation_gap"]


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``, the
    definition of rliable, Agarwal et al. 2021)."""
    return trim_mean(np.asarray(x, float), 0.25, axis=axis)


def bootstrap_ci(x: np.ndarray, stat=iqm, n_boot: int = 2000, alpha: float = 0.05,
                 seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap ``(1 - alpha)`` interval of ``stat`` over the entries of ``x``."""
    x = np.asarray(x, float)
    if x.size < 2 or n_boot < 1:
        v = float(stat(x)) if x.size else float("nan")
        return v, v
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(n_boot, x.size))
    s = stat(x[idx], axis=1)
    return float(np.quantile(s, alpha / 2)), float(np.quantile(s, 1 - alpha / 2))


def aggregate(episodes: list[dict[str, Any]], bootstrap: int = 2000,
              seed: int = 0) -> dict[str, dict[str, float]]:
    """Per metric: ``mean``, ``iqm``, ``ci_low``, ``ci_high`` (95 % bootstrap of the IQM)."""
    out = {}
    for m in METRICS:
        x = np.array([e[m] for e in episodes], float)
        lo, hi = bootstrap_ci(x, n_boot=bootstrap, seed=seed)
        out[m] = {"mean": float(x.mean()), "iqm": float(iqm(x)), "ci_low": lo, "ci_high": hi}
    return out



def generalisation_gap(id_agg: dict[str, dict[str, float]],
                       ood_agg: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per metric: ``gap = IQM(ood) - IQM(id)`` (success: the mean) and ``relative = gap / |id|``."""
    out = {}
    for m in METRICS:
        stat = "mean" if m == "success" else "iqm"
        a, b = float(id_agg[m][stat]), float(ood_agg[m][stat])
        out[m] = {"id": a, "ood": b, "gap": b - a,
                  "relative": (b - a) / abs(a) if a != 0 else float("nan")}
    return out


def _resample(rng: np.random.Generator, n_runs: int, n_eps: int) -> tuple[np.ndarray, np.ndarray]:
    """One replicate: run indices per episode column (n_runs, n_eps) and episode columns (n_eps,)."""
    cols = rng.integers(0, n_eps, size=n_eps)
    runs = rng.integers(0, n_runs, size=(n_runs, n_eps))
    return runs, cols


def stratified_bootstrap(scores: np.ndarray, stat=lambda x: float(iqm(x.ravel())),
                         n_boot: int = 2000, alpha: float = 0.05,
                         seed: int = 0) -> tuple[float, float, float]:
    """``(statistic, low, high)`` of ``stat`` on a ``(runs, episodes)`` score matrix with the
    stratified (runs within each episode) and episode bootstrap of the module docstring."""
    s = np.asarray(scores, float)
    if s.ndim != 2:
        raise ValueError(f"scores must be (runs, episodes), got shape {s.shape}")
    point = stat(s)
    if n_boot < 1 or s.size < 2:
        return point, point, point
    rng = np.random.default_rng(seed)
    R, E = s.shape
    reps = np.empty(n_boot)
    for b in range(n_boot):
        runs, cols = _resample(rng, R, E)
        reps[b] = stat(s[runs, np.arange(E)[None, :]][:, cols])
    return point, float(np.quantile(reps, alpha / 2)), float(np.quantile(reps, 1 - alpha / 2))


def _poi(x: np.ndarray, y: np.ndarray, higher_better: bool) -> float:
    """rliable's probability of improvement of X over Y for (runs, episodes) matrices."""
    if not higher_better:
        x, y = -x, -y
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float((gt + 0.5 * eq).mean())


def probability_of_improvement(x: np.ndarray, y: np.ndarray, higher_better: bool,
                               n_boot: int = 2000, alpha: float = 0.05,
                               seed: int = 0) -> tuple[float, float, float]:
    """``P(X better than Y)`` with a 95 % bootstrap interval (module docstring); ``x`` and ``y``
    are ``(runs, episodes)`` on the same episodes."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape[1] != y.shape[1]:
        raise ValueError("x and y must be scored on the same episodes")
    point = _poi(x, y, higher_better)
    if n_boot < 1:
        return point, point, point
    rng = np.random.default_rng(seed)
    E = x.shape[1]
    reps = np.empty(n_boot)
    ar = np.arange(E)[None, :]
    for b in range(n_boot):
        cols = rng.integers(0, E, size=E)
        rx = rng.integers(0, x.shape[0], size=(x.shape[0], E))
        ry = rng.integers(0, y.shape[0], size=(y.shape[0], E))
        reps[b] = _poi(x[rx, ar][:, cols], y[ry, ar][:, cols], higher_better)
    return point, float(np.quantile(reps, alpha / 2)), float(np.quantile(reps, 1 - alpha / 2))


def aggregate_matrix(scores: dict[str, np.ndarray], n_boot: int = 2000) -> dict[str, dict]:
    """Per metric: ``iqm``, ``ci_low``, ``ci_high`` (stratified bootstrap) and ``mean``."""
    out = {}
    for m, s in scores.items():
        stat = (lambda x: float(x.mean())) if m == "success" else (lambda x: float(iqm(x.ravel())))
        p, lo, hi = stratified_bootstrap(s, stat=stat, n_boot=n_boot)
        out[m] = {"iqm": p, "ci_low": lo, "ci_high": hi, "mean": float(np.mean(s))}
    return out
