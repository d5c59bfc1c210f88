"""``coop-push evaluate``: the evaluation protocol, one code path for every policy.

Every policy, analytic (``baseline``, ``pd-lp``, ``oracle``, ``qp``) or learned (a run directory
of :mod:`train.ppo`), is evaluated by :func:`evaluate_policy_on_seeds` on the same fixed list of
evaluation seeds :func:`evaluation_seeds` (derived from ``--seed``, disjoint from training seeds
(< 1e6) and from the validation seeds used during training (>= 1e10)), batched over episodes
on one :class:`coop_env.CoopPushCore` with ``num_envs`` = number of episodes, with deterministic
actions. Episode ``k`` with seed ``s_k`` is exactly the episode of a single environment reset
with ``seed=s_k`` (the core's env 0 of a batch seeded ``s_k``).

Metrics per episode (DESIGN.md "Metrics"): ``rms_pos_err`` (m) and ``rms_theta_err`` (rad) over
all control steps of the episode; ``mean_max_normal`` and ``peak_normal`` (N), the mean and the
peak over steps of ``max_i F_in`` (the paper's objective, eq. 2); ``final_pos_err``,
``final_theta_err`` (m, rad; at the last step); ``success`` (final errors below 1 cm and
0.05 rad); ``return`` (sum of rewards); plus ``length`` and ``terminated``. Aggregates: mean,
interquartile mean (IQM, the mean of the middle 50 %) and a 95 % percentile-bootstrap interval
of the IQM over episodes.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import CoopPushCore, EnvConfig

TEST_SEED_BASE = 20_000_000_000
ANALYTIC = ("baseline", "pd-lp", "oracle", "qp")
METRICS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal", "final_pos_err",
           "final_theta_err", "success", "return")
#: True where a higher value is better (used by reports)
HIGHER_IS_BETTER = {m: m in ("success", "return") for m in METRICS}
SUCCESS_POS, SUCCESS_THETA = 0.01, 0.05

__all__ = ["evaluation_seeds", "evaluate_policy_on_seeds", "make_eval_policy", "aggregate",
           "iqm", "bootstrap_ci", "format_table", "METRICS", "HIGHER_IS_BETTER", "add_arguments",
           "run"]


def evaluation_seeds(seed: int = 0, n: int = 32) -> list[int]:
    """The fixed per-episode evaluation seeds for ``--seed`` (``n`` <= 1000)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 1000:
        raise ValueError(f"episodes must be an int in [1, 1000], got {n!r}")
    return [TEST_SEED_BASE + 1000 * int(seed) + k for k in range(int(n))]


def make_eval_policy(spec: Any, cfg: EnvConfig, num_envs: int, core: CoopPushCore):
    """A policy object from a name (``baseline``, ``pd-lp``, ``oracle``, ``qp``), a run
    directory, a factory ``f(cfg, num_envs, core)``, or a ready policy (returned as is)."""
    if isinstance(spec, (str, Path)):
        s = str(spec)
        if s in ANALYTIC:
            from baselines.policy import make_policy

            return make_policy(s, cfg, num_envs, core=core)
        if Path(s).is_dir():
            from .policies import load_policy

            return load_policy(s, cfg, num_envs, core=core)
        raise ValueError(f"policy must be one of {ANALYTIC} or a training run directory, got {s!r}")
    if callable(spec) and not hasattr(spec, "act_batch"):
        return spec(cfg, num_envs, core)
    if not hasattr(spec, "act_batch"):
        raise TypeError(f"policy must have act_batch(obs, state), got {type(spec).__name__}")
    return spec


def _seed_core(core: CoopPushCore, seeds: list[int]) -> None:
    """Give env ``k`` the generator of a single env seeded ``seeds[k]`` (env 0 of
    ``SeedSequence(s).spawn(B)``)."""
    core.seed_envs([int(s) for s in seeds])


def evaluate_policy_on_seeds(policy: Any, cfg: EnvConfig, seeds: list[int],
                             traces: bool = True) -> dict[str, Any]:
    """Run one episode per seed (all at once) with deterministic actions.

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
    obs = core.reset()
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


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``, the
    definition of rliable, Agarwal et al. 2021)."""
    from scipy.stats import trim_mean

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


_SHOW = (("rms_pos_err", "rms pos err (cm)", 100.0), ("rms_theta_err", "rms theta err (rad)", 1.0),
         ("mean_max_normal", "mean max F_n (N)", 1.0), ("peak_normal", "peak F_n (N)", 1.0),
         ("final_pos_err", "final pos err (cm)", 100.0), ("success", "success", 1.0),
         ("return", "return", 1.0))


def format_table(results: dict[str, dict[str, dict[str, float]]], markdown: bool = True) -> str:
    """A table, one row per method: IQM [95 % CI] of each metric (success: mean)."""
    head = ["method"] + [h for _, h, _ in _SHOW]
    rows = []
    for name, agg in results.items():
        row = [name]
        for m, _, s in _SHOW:
            a = agg[m]
            if m == "success":
                row.append(f"{a['mean']:.2f}")
            else:
                prec = 1 if m == "return" else 2 if s != 1.0 or m.endswith("normal") else 3
                row.append(f"{a['iqm'] * s:.{prec}f} [{a['ci_low'] * s:.{prec}f}, "
                           f"{a['ci_high'] * s:.{prec}f}]")
        rows.append(row)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    w = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
    return "\n".join("  ".join(str(c).ljust(w[i]) for i, c in enumerate(r)) for r in [head] + rows)


def write_csv(path: str | Path, rows: list[dict[str, Any]]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .ppo import add_env_arguments

    parser.add_argument("--policy", nargs="+", default=["baseline"],
                        help="baseline, pd-lp, oracle, qp, or a training run directory (several "
                             "allowed)")
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed list index")
    add_env_arguments(parser, defaults_none=True)
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--csv", default=None, metavar="FILE", help="write per-episode metrics")


def _cfg_for(policies: list[str], args: argparse.Namespace) -> EnvConfig:
    """The env config: from --task/--preset/...; when none is given and a run directory is
    evaluated, that run's own config."""
    from coop_env import make_config

    from .policies import read_run_config
    from .ppo import env_config_from_args

    runs = [p for p in policies if p not in ANALYTIC]
    if runs:
        # the run's own configuration, with only the flags given on the command line changed
        base = dict(read_run_config(runs[0])["env_config"])
        for k in ("task", "preset", "f_max", "max_cycles"):
            if getattr(args, k, None) is not None:
                base[k] = getattr(args, k)
        return make_config(**base)
    ns = argparse.Namespace(task=args.task or "circle", preset=args.preset or "pressure",
                            f_max=args.f_max if args.f_max is not None else 30.0,
                            max_cycles=args.max_cycles or 500)
    return env_config_from_args(ns)


def run(args: argparse.Namespace) -> int:
    try:
        cfg = _cfg_for(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        results, rows = {}, []
        for p in args.policy:
            name = Path(p).name if p not in ANALYTIC else p
            print(f"evaluating {name} on {len(seeds)} episodes ...", file=sys.stderr, flush=True)
            eps = evaluate_policy_on_seeds(p, cfg, seeds, traces=False)["episodes"]
            results[name] = aggregate(eps)
            rows += [{"policy": name, **e} for e in eps]
    except ValueError as e:
        print(f"coop-push evaluate: error: {e}", file=sys.stderr)
        return 2
    if args.csv:
        write_csv(args.csv, rows)
    if args.json:
        print(json.dumps({"env_config": cfg.to_dict(), "seeds": seeds, "results": results,
                          "episodes": rows}, indent=2))
    else:
        print(f"task={cfg.task} preset={cfg.preset} f_max={cfg.f_max} episodes={len(seeds)} "
              f"seed={args.seed}  (IQM [95% bootstrap CI]; success: mean)")
        print(format_table(results, markdown=False))
        keys = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal",
                "final_pos_err", "final_theta_err", "success", "return")
        print("\nper episode:")
        print("  ".join(["policy", "seed"] + list(keys)))
        for r in rows:
            print("  ".join([str(r["policy"]), str(r.get("seed", ""))]
                            + [f"{float(r[k]):.4g}" for k in keys]))
    return 0
