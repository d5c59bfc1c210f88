"""The evaluation protocol: every policy on the same fixed episodes, with deterministic actions.

Every policy, analytic (``baseline``, ``pd-lp``, ``oracle``, ``qp``, by name) or learned (a policy
object or a factory, e.g. a run directory loaded by :func:`train.learners.frameworks.policy_source`),
is evaluated by :func:`evaluate_policy_on_seeds` on a list of per-episode seeds (reported figures:
:func:`train.config.seeds.evaluation_seeds`, disjoint from the training seeds (< 1e6) and from the
validation seeds used during training (>= 1e10)), batched over episodes on one
:class:`coop_env.CoopPushCore` with ``num_envs`` = number of episodes. Episode ``k`` with seed
``s_k`` is exactly the episode of a single environment reset with ``seed=s_k`` (the core's env 0 of
a batch seeded ``s_k``); ``options`` override its hidden friction (the held-out split,
:mod:`train.evaluation.splits`).

Metrics per episode (docs/design.md, "Metrics"): ``rms_pos_err`` (m) and ``rms_theta_err`` (rad) over
all control steps of the episode; ``mean_max_normal`` and ``peak_normal`` (N), the mean and the
peak over steps of ``max_i F_in`` (the paper's objective, eq. 2); ``final_pos_err``,
``final_theta_err`` (m, rad; at the last step); ``success`` (final errors below 1 cm and
0.05 rad); ``return`` (sum of rewards); plus ``length`` and ``terminated``. Aggregates over
episodes and runs: :mod:`train.evaluation.statistics`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.policy import POLICY_NAMES, make_policy
from coop_env import CoopPushCore, EnvConfig

__all__ = ["METRICS", "HIGHER_IS_BETTER", "SUCCESS_POS", "SUCCESS_THETA", "make_eval_policy",
           "evaluate_policy_on_seeds"]

METRICS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal", "final_pos_err",
           "final_theta_err", "success", "return")
#: True where a higher value is better (used by reports)
HIGHER_IS_BETTER = {m: m in ("success", "return") for m in METRICS}
SUCCESS_POS, SUCCESS_THETA = 0.01, 0.05


def make_eval_policy(spec: Any, cfg: EnvConfig, num_envs: int, core: CoopPushCore) -> Any:
    """A policy object from an analytic policy's name (``baseline``, ``pd-lp``, ``oracle``,
    ``qp``), a factory ``f(cfg, num_envs, core)``, or a ready policy (returned as is)."""
    if isinstance(spec, str):
        if spec in POLICY_NAMES:
            return make_policy(spec, cfg, num_envs, core=core)
        raise ValueError(f"policy must be one of {POLICY_NAMES}, a factory f(cfg, num_envs, core) or a "
                         f"policy object, got {spec!r} (a run directory: "
                         "train.learners.frameworks.policy_source loads it)")
    if callable(spec) and not hasattr(spec, "act_batch"):
        return spec(cfg, num_envs, core)
    if not hasattr(spec, "act_batch"):
        raise TypeError(f"policy must have act_batch(obs, state), got {type(spec).__name__}")
    return spec


def _seed_core(core: CoopPushCore, seeds: list[int]) -> None:
    """Give env ``k`` the generator of a single env seeded ``seeds[k]`` (env 0 of
    ``SeedSequence(s).spawn(B)``)."""
    core.seed_envs([int(s) for s in seeds])


def evaluate_policy_on_seeds(policy: Any, cfg: EnvConfig, seeds: list[int], traces: bool = True,
                             options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run one episode per seed (all at once) with deterministic actions; ``options``: the
    ``CoopPushCore.reset(options=...)`` overrides (one row per seed, e.g. :func:`ood_options`).

    Returns ``{"episodes": [per-episode metric dicts], "traces": {...}}``; traces are arrays
    ``(T, B)`` (``normal_forces`` ``(T, B, N)``) of ``time``, ``pos_err``, ``theta_err``,
    ``max_normal``, ``reward``, NaN after an episode ended (``traces=False``: empty dict).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must not be empty")
    B, N, T = len(seeds), cfg.n_fingers, cfg.max_cycles
    core = CoopPushCore(B, config=cfg)
    _seed_core(core, seeds)
    obs = core.reset() if options is None else core.reset(options=options)
    pol = make_eval_policy(policy, cfg, B, core)
    pol.reset(None)
    active = np.ones(B, dtype=bool)
    length = np.zeros(B, dtype=np.int64)
    sq_pos, sq_th = np.zeros(B), np.zeros(B)
    sum_fn, peak_fn, ret = np.zeros(B), np.zeros(B), np.zeros(B)
    final_p, final_th = np.full(B, np.nan), np.full(B, np.nan)
    term = np.zeros(B, dtype=bool)
    tr: dict[str, np.ndarray] = {}
    if traces:
        tr = {k: np.full((T, B), np.nan) for k in ("time", "pos_err", "theta_err", "max_normal",
                                                   "reward")}
        tr["normal_forces"] = np.full((T, B, N), np.nan)
    for t in range(T):
        a = np.asarray(pol.act_batch(obs, core.state()), dtype=float)
        a = np.where(active[:, None, None] & np.isfinite(a), a, 0.0)
        obs, r, te, tru, info = core.step(a)
        ep, eth, fmax = info["pos_err"], np.abs(info["theta_err"]), info["max_normal"]
        act = active
        length += act
        sq_pos += np.where(act, ep**2, 0.0)
        sq_th += np.where(act, eth**2, 0.0)
        sum_fn += np.where(act, fmax, 0.0)
        peak_fn = np.where(act, np.maximum(peak_fn, fmax), peak_fn)
        ret += np.where(act, r, 0.0)
        final_p = np.where(act, ep, final_p)
        final_th = np.where(act, eth, final_th)
        term |= act & te
        if traces:
            for k, v in (("time", info["time"]), ("pos_err", ep), ("theta_err", eth),
                         ("max_normal", fmax), ("reward", r)):
                tr[k][t] = np.where(act, v, np.nan)
            tr["normal_forces"][t] = np.where(act[:, None], info["normal_forces"], np.nan)
        active = active & ~(te | tru)
        if not active.any():
            break
    n = np.maximum(length, 1)
    episodes = []
    for i in range(B):
        episodes.append({
            "seed": seeds[i],
            "rms_pos_err": float(np.sqrt(sq_pos[i] / n[i])),
            "rms_theta_err": float(np.sqrt(sq_th[i] / n[i])),
            "mean_max_normal": float(sum_fn[i] / n[i]),
            "peak_normal": float(peak_fn[i]),
            "final_pos_err": float(final_p[i]),
            "final_theta_err": float(final_th[i]),
            "success": float(final_p[i] < SUCCESS_POS and final_th[i] < SUCCESS_THETA
                             and not term[i]),
            "return": float(ret[i]),
            "length": int(length[i]),
            "terminated": bool(term[i]),
        })
    if traces:
        tr = {k: v[: int(length.max())] for k, v in tr.items()}
    return {"episodes": episodes, "traces": tr}
