"""``coop-push evaluate``: the evaluation protocol, one code path for every policy.

Every policy, analytic (``baseline``, ``pd-lp``, ``oracle``, ``qp``) or learned (a run directory
of :mod:`train.ppo`), is evaluated by :func:`evaluate_policy_on_seeds` on the same fixed list of
evaluation seeds :func:`evaluation_seeds` (derived from ``--seed``, disjoint from training seeds
(< 1e6) and from the validation seeds used during training (>= 1e10)), batched over episodes
on one :class:`coop_env.CoopPushCore` with ``num_envs`` = number of episodes, with deterministic
actions. Episode ``k`` with seed ``s_k`` is exactly the episode of a single environment reset
with ``seed=s_k`` (the core's env 0 of a batch seeded ``s_k``).

Metrics per episode (docs/design.md, "Metrics"): ``rms_pos_err`` (m) and ``rms_theta_err`` (rad) over
all control steps of the episode; ``mean_max_normal`` and ``peak_normal`` (N), the mean and the
peak over steps of ``max_i F_in`` (the paper's objective, eq. 2); ``final_pos_err``,
``final_theta_err`` (m, rad; at the last step); ``success`` (final errors below 1 cm and
0.05 rad); ``return`` (sum of rewards); plus ``length`` and ``terminated``.

Splits (``--split``): ``id`` draws every episode's hidden friction from the preset, as in
training; ``ood`` (held-out friction, :func:`ood_options`) overrides it per episode through
``CoopPushCore.reset(options=...)`` with values outside every training draw: table friction ``mu`` in
[0.15, 0.3] or [0.7, 0.9] (training: U[0.3, 0.7] on ``pressure``/``hard``, 0.5 on ``none``/``paper``),
the centre of pressure offset by 0.25-0.35 of the body radius toward a vertex, held by an exponential
pressure ramp (training: at the centroid, or within 0.2 of the radius on ``hard``), on ``paper`` the
friction force and torque scales in [0.3, 0.45] or [1.6, 1.8] (training U[0.5, 1.5]) with its ``mu``
0.5 kept, on ``hard`` the finger friction and mass scales in [0.65, 0.75] or [1.25, 1.35] (training
U[0.8, 1.2]). The OOD values of episode ``k`` come from a generator seeded by its evaluation seed
alone, so every method meets the same held-out episodes; the rest of the episode (reference, start)
is that of the ``id`` split. The *generalisation gap* of a method is ``IQM(ood) - IQM(id)`` per
metric (:func:`generalisation_gap`).

Aggregates: mean,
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

from baselines.policy import POLICY_NAMES
from coop_env import CoopPushCore, EnvConfig

TEST_SEED_BASE = 20_000_000_000
#: the planner policies evaluated by name (their one list is ``baselines.policy.POLICY_NAMES``)
ANALYTIC = POLICY_NAMES
METRICS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal", "final_pos_err",
           "final_theta_err", "success", "return")
#: True where a higher value is better (used by reports)
HIGHER_IS_BETTER = {m: m in ("success", "return") for m in METRICS}
SUCCESS_POS, SUCCESS_THETA = 0.01, 0.05
SPLITS = ("id", "ood", "both")
#: held-out friction of the ``ood`` split (module docstring): intervals per option, outside the
#: training draws; ``pressure_centre`` is the offset as a fraction of the body radius
OOD_RANGES: dict[str, tuple[tuple[float, float], ...]] = {
    "mu": ((0.15, 0.3), (0.7, 0.9)),
    "pressure_centre": ((0.25, 0.35),),
    "force_scale": ((0.3, 0.45), (1.6, 1.8)),
    "torque_scale": ((0.3, 0.45), (1.6, 1.8)),
    "mu_f_scale": ((0.65, 0.75), (1.25, 1.35)),
    "mass_scale": ((0.65, 0.75), (1.25, 1.35)),
}
#: which options the ``ood`` split sets on each preset
OOD_KEYS = {"none": ("mu", "pressure_centre"), "pressure": ("mu", "pressure_centre"),
            "paper": ("force_scale", "torque_scale", "pressure_centre"),
            "hard": ("mu", "pressure_centre", "mu_f_scale", "mass_scale")}
#: strength of the log-linear pressure ramp that holds the offset centre (``pressure_coef``)
OOD_PRESSURE_GRADIENT = 3.0
_OOD_STREAM = 0x00D  # first word of the per-episode OOD generator's seed

__all__ = ["evaluation_seeds", "evaluate_policy_on_seeds", "make_eval_policy", "aggregate",
           "iqm", "bootstrap_ci", "format_table", "METRICS", "HIGHER_IS_BETTER", "add_arguments",
           "run", "SPLITS", "OOD_RANGES", "ood_options", "split_options", "generalisation_gap"]


def evaluation_seeds(seed: int = 0, n: int = 32) -> list[int]:
    """The fixed per-episode evaluation seeds for ``--seed`` (``n`` <= 1000)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 1000:
        raise ValueError(f"episodes must be an int in [1, 1000], got {n!r}")
    return [TEST_SEED_BASE + 1000 * int(seed) + k for k in range(int(n))]


def ood_options(cfg: EnvConfig, seeds: list[int]) -> dict[str, np.ndarray]:
    """The held-out friction of the ``ood`` split for episodes ``seeds`` (rows in that order): the
    ``CoopPushCore.reset(options=...)`` dictionary of :data:`OOD_KEYS` for ``cfg.preset``. Episode
    ``k``'s values depend on ``seeds[k]`` only; ``mu`` alternates between its low and high interval
    (even ``k`` low), the other options pick an interval at random."""
    keys = OOD_KEYS[cfg.preset]
    radius = float(cfg.body.radius)
    lo_c, hi_c = OOD_RANGES["pressure_centre"][0]
    dirs = _centre_directions(cfg, hi_c) if "pressure_centre" in keys else np.zeros((1, 2))
    out: dict[str, list[Any]] = {k: [] for k in keys}
    if "pressure_centre" in keys:
        out["pressure_coef"] = []
    for k, seed in enumerate(seeds):
        rng = np.random.default_rng([_OOD_STREAM, int(seed)])
        for key in keys:
            iv = OOD_RANGES[key]
            if key == "pressure_centre":
                d = dirs[int(rng.integers(len(dirs)))]
                out[key].append(rng.uniform(lo_c, hi_c) * radius * d)
                out["pressure_coef"].append(_ramp(d))
                continue
            j = k % len(iv) if key == "mu" else int(rng.integers(len(iv)))
            out[key].append(rng.uniform(*iv[j]))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def _ramp(d: np.ndarray) -> np.ndarray:
    """Log-pressure coefficients of the exponential ramp ``exp(OOD_PRESSURE_GRADIENT d . r / radius)``."""
    return np.array([OOD_PRESSURE_GRADIENT * d[0], OOD_PRESSURE_GRADIENT * d[1], 0.0, 0.0, 0.0])


def _centre_directions(cfg: EnvConfig, offset: float) -> np.ndarray:
    """Unit directions toward the body's vertices along which a positive pressure field (the ramp of
    :func:`_ramp`) puts the centre of pressure ``offset`` radii from the centroid (checked by the
    core's own validation of ``reset(options=...)``)."""
    core = CoopPushCore(1, config=cfg)
    verts = np.asarray(cfg.body.vertices, dtype=float)
    dirs = []
    for v in verts[np.argsort(-np.linalg.norm(verts, axis=1))]:
        d = v / np.linalg.norm(v)
        try:
            core.reset(seed=0, options={"pressure_coef": _ramp(d),
                                        "pressure_centre": offset * float(cfg.body.radius) * d})
        except ValueError:
            continue
        dirs.append(d)
    if not dirs:
        raise ValueError(f"no direction of this body holds a centre of pressure {offset} radii off "
                         "the centroid (the ood split's pressure_centre range)")
    return np.array(dirs)


def split_options(split: str, cfg: EnvConfig, seeds: list[int]) -> dict[str, np.ndarray] | None:
    """``reset`` options of evaluation split ``split`` (``id``: ``None``, ``ood``: :func:`ood_options`)."""
    if split not in SPLITS[:2]:
        raise ValueError(f"split must be one of {SPLITS[:2]} here, got {split!r}")
    return ood_options(cfg, seeds) if split == "ood" else None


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


def make_eval_policy(spec: Any, cfg: EnvConfig, num_envs: int, core: CoopPushCore):
    """A policy object from a name (``baseline``, ``pd-lp``, ``oracle``, ``qp``), a run
    directory, a factory ``f(cfg, num_envs, core)``, or a ready policy (returned as is)."""
    if isinstance(spec, (str, Path)):
        s = str(spec)
        if s in ANALYTIC:
            from baselines.policy import make_policy

            return make_policy(s, cfg, num_envs, core=core)
        if Path(s).is_dir():
            from train.learners.sb3.networks import load_policy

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
    from coop_env.config import add_env_arguments

    parser.add_argument("--policy", nargs="+", default=["baseline"],
                        help="baseline, pd-lp, oracle, qp, or a training run directory (several "
                             "allowed)")
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed list index")
    add_env_arguments(parser)
    parser.add_argument("--split", choices=SPLITS, default="id",
                        help="id: the preset's friction draws; ood: held-out friction outside the "
                             "training ranges; both: the two and the generalisation gap")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--csv", default=None, metavar="FILE", help="write per-episode metrics")


def _cfg_for(policies: list[str], args: argparse.Namespace) -> EnvConfig:
    """The env config: the defaults changed by the env flags given; when a run directory is
    evaluated, that run's own config with only the flags given changed."""
    from coop_env.config import env_config_from_args
    from train.learners.sb3.networks import read_run_config

    runs = [p for p in policies if p not in ANALYTIC]
    base = dict(read_run_config(runs[0])["env_config"]) if runs else None
    return env_config_from_args(args, base=base)


_GAP_SHOW = (("rms_pos_err", "rms pos err (cm)", 100.0, 2), ("rms_theta_err", "rms theta err (rad)", 1.0, 3),
             ("mean_max_normal", "mean max F_n (N)", 1.0, 2), ("success", "success", 1.0, 2),
             ("return", "return", 1.0, 1))


def format_gap_table(gaps: dict[str, dict[str, dict[str, float]]], markdown: bool = True) -> str:
    """One row per method: ``id -> ood (gap)`` of the main metrics (:func:`generalisation_gap`)."""
    head = ["method"] + [h for _, h, _, _ in _GAP_SHOW]
    rows = [[name] + [f"{g[m]['id'] * s:.{p}f} -> {g[m]['ood'] * s:.{p}f} ({g[m]['gap'] * s:+.{p}f})"
                      for m, _, s, p in _GAP_SHOW] for name, g in gaps.items()]
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                         + ["| " + " | ".join(r) + " |" for r in rows])
    w = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
    return "\n".join("  ".join(str(c).ljust(w[i]) for i, c in enumerate(r)) for r in [head] + rows)


def run(args: argparse.Namespace) -> int:
    splits = ("id", "ood") if args.split == "both" else (args.split,)
    try:
        cfg = _cfg_for(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        by_split: dict[str, dict[str, Any]] = {sp: {} for sp in splits}
        rows = []
        for sp in splits:
            opts = split_options(sp, cfg, seeds)
            for p in args.policy:
                name = Path(p).name if p not in ANALYTIC else p
                print(f"evaluating {name} on {len(seeds)} episodes ({sp} split) ...", file=sys.stderr,
                      flush=True)
                eps = evaluate_policy_on_seeds(p, cfg, seeds, traces=False, options=opts)["episodes"]
                by_split[sp][name] = aggregate(eps)
                rows += [{"policy": name, "split": sp, **e} for e in eps]
    except ValueError as e:
        print(f"coop-push evaluate: error: {e}", file=sys.stderr)
        return 2
    results = by_split[splits[0]]
    gaps = ({n: generalisation_gap(by_split["id"][n], by_split["ood"][n]) for n in by_split["id"]}
            if len(splits) == 2 else {})
    if args.csv:
        write_csv(args.csv, rows)
    if args.json:
        print(json.dumps({"env_config": cfg.to_dict(), "seeds": seeds, "split": args.split,
                          "results": results, "splits": by_split, "generalisation_gap": gaps,
                          "episodes": rows}, indent=2))
    else:
        for sp in splits:
            print(f"task={cfg.task} preset={cfg.preset} f_max={cfg.f_max} episodes={len(seeds)} "
                  f"seed={args.seed} split={sp}  (IQM [95% bootstrap CI]; success: mean)")
            print(format_table(by_split[sp], markdown=False) + "\n")
        if gaps:
            print("generalisation gap (id -> ood (ood - id); IQM, success: mean):")
            print(format_gap_table(gaps, markdown=False) + "\n")
        keys = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal",
                "final_pos_err", "final_theta_err", "success", "return")
        print("per episode:")
        print("  ".join(["policy", "split", "seed"] + list(keys)))
        for r in rows:
            print("  ".join([str(r["policy"]), r["split"], str(r.get("seed", ""))]
                            + [f"{float(r[k]):.4g}" for k in keys]))
    return 0
