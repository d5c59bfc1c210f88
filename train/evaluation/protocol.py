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
0.05 rad); ``return`` (sum of rewards); plus ``length`` and ``terminated``, accumulated by
:class:`coop_env.metrics.EpisodeMetrics` (the one definition, shared with the TorchRL env and the
BenchMARL logs). Aggregates over episodes and runs: :mod:`train.evaluation.statistics`.
"""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from baselines.policy import POLICY_NAMES, make_policy
from coop_env import CoopPushCore, EnvConfig
from coop_env.metrics import HIGHER_IS_BETTER, METRICS, SUCCESS_POS, SUCCESS_THETA, EpisodeMetrics

__all__ = ["METRICS", "HIGHER_IS_BETTER", "SUCCESS_POS", "SUCCESS_THETA", "make_eval_policy",
           "evaluate_policy_on_seeds", "evaluation_code_version"]

#: the packages whose code decides an evaluation's numbers: the physics and views, the analytic
#: policies, the learners' loaders and this protocol
_EVALUATED_CODE = ("coop_env", "baselines", "train/evaluation", "train/learners")


@cache
def evaluation_code_version() -> str:
    """A digest of the source files that decide an evaluation's episodes (:data:`_EVALUATED_CODE`),
    for caches of evaluations: any edit of them, e.g. a new commit, gives a new version."""
    root = Path(__file__).resolve().parents[2]
    h = hashlib.sha256()
    for pkg in _EVALUATED_CODE:
        for f in sorted((root / pkg).rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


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
    ``(T, B)`` (``normal_forces``, ``tangential_forces`` ``(T, B, N)``) of ``time``, ``pos_err``,
    ``theta_err``, ``max_normal``, ``reward``, NaN after an episode ended (``traces=False``: empty
    dict).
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
    metrics = EpisodeMetrics(B)
    tr: dict[str, np.ndarray] = {}
    if traces:
        tr = {k: np.full((T, B), np.nan) for k in ("time", "pos_err", "theta_err", "max_normal",
                                                   "reward")}
        tr["normal_forces"] = np.full((T, B, N), np.nan)
        tr["tangential_forces"] = np.full((T, B, N), np.nan)
    for t in range(T):
        a = np.asarray(pol.act_batch(obs, core.state()), dtype=float)
        a = np.where(active[:, None, None] & np.isfinite(a), a, 0.0)
        obs, r, te, tru, info = core.step(a)
        metrics.update(info, r, te, active)
        act = active
        if traces:
            for k, v in (("time", info["time"]), ("pos_err", info["pos_err"]),
                         ("theta_err", np.abs(info["theta_err"])), ("max_normal", info["max_normal"]),
                         ("reward", r)):
                tr[k][t] = np.where(act, v, np.nan)
            for k in ("normal_forces", "tangential_forces"):
                tr[k][t] = np.where(act[:, None], info[k], np.nan)
        active = active & ~(te | tru)
        if not active.any():
            break
    v = metrics.values()
    episodes = [{"seed": seeds[i], **{m: float(v[m][i]) for m in METRICS}, "length": int(v["length"][i]),
                 "terminated": bool(v["terminated"][i])} for i in range(B)]
    if traces:
        tr = {k: x[: int(v["length"].max())] for k, x in tr.items()}
    return {"episodes": episodes, "traces": tr}
