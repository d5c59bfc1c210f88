"""Tracking against force, the Pareto front of the learned methods (``coop-push pareto``).

Sweeps the reward's force weight (``reward_weights["force"]``, the weight of ``max_i F_in / f_max``)
for each learned SB3 method, trains every (preset, method, weight, seed) with ``coop-push train``
(subprocesses, ``n_jobs`` at a time), evaluates each run on the fixed evaluation seeds
(:func:`train.config.seeds.evaluation_seeds`, the same episodes for every method, deterministic actions,
the preset's default reward for the ``return`` column), and plots the RMS position error against the
mean max normal force (the paper's objective, eq. 2) with 95 % intervals, the analytic ``baseline``
(the planner), ``qp`` and ``oracle`` as points.

Statistics: per (method, weight) the IQM over (training runs x evaluation episodes) with the
stratified bootstrap of :func:`train.evaluation.statistics.aggregate_matrix` (rliable's protocol, Agarwal et al.
2021). **Dominance**: a (method, weight) dominates the planner on a preset when its IQM RMS position
error is at or below the planner's and its IQM mean max normal force is within 5 % of the oracle's
(:data:`FORCE_TOLERANCE`); the oracle (true friction) bounds the force the minimax LP needs for a
trajectory, so this is "the planner's tracking at the least force any split can reach".

Resumable: a run directory whose ``config.json`` reports the asked number of steps is not trained
again (an interrupted one is resumed), and each run's evaluation is cached in it
(``pareto_eval.json``, keyed by the evaluation seeds, the configuration and the version of the
evaluated code, :func:`train.evaluation.protocol.evaluation_code_version`). Outputs in the output directory:
``pareto.json``, ``pareto.png``, ``pareto.md``; run directories ``PRESET/METHOD-fW-sS``
(:func:`train.config.methods.run_name`). The grid is a :class:`ParetoGrid`.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import make_config
from coop_env.presets import PRESETS
from train.config.methods import METHODS, method, run_name
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import METRICS, evaluate_policy_on_seeds, evaluation_code_version
from train.evaluation.statistics import aggregate_matrix
from train.learners.frameworks import policy_source
from train.reports.plots import force_error_axes
from train.runs.checkpoint import read_meta

DEFAULT_METHODS = ("centralized", "shared", "centralized-wrench", "centralized-wrench-residual")
DEFAULT_WEIGHTS = (0.0, 0.2, 0.5, 1.0, 2.0)
DEFAULT_PRESETS = ("pressure", "paper")
DEFAULT_SEEDS = (0, 1, 2, 3, 4)
#: the analytic points of the plot; the first is the planner dominance is measured against
POINTS = ("baseline", "qp", "oracle")
#: "within 5 % of the oracle's mean max normal force"
FORCE_TOLERANCE = 0.05
X_METRIC, Y_METRIC = "mean_max_normal", "rms_pos_err"
#: environment flags a sweep may set for every run (the preset and force weight are swept)
ENV_FLAGS = ("task", "f_max", "max_cycles")

__all__ = ["pareto_methods", "DEFAULT_WEIGHTS", "FORCE_TOLERANCE", "ENV_FLAGS", "ParetoGrid", "run_dir",
           "jobs", "pareto", "dominance", "markdown"]


def pareto_methods() -> tuple[str, ...]:
    """The methods a Pareto front trains: the SB3 ones (``coop-push train``), registered ones included."""
    return tuple(n for n, m in METHODS.items() if m.framework == "sb3")


def _check(methods: list[str], weights: list[float], seeds: list[int], presets: list[str]) -> None:
    for m in methods:
        if m not in pareto_methods():
            raise ValueError(f"method must be one of {pareto_methods()}, got {m!r}")
    for w in weights:
        if not (isinstance(w, (int, float)) and np.isfinite(w) and w >= 0):
            raise ValueError(f"force weight must be a finite number >= 0, got {w!r}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(f"seed must be a non-negative int, got {s!r}")
    for p in presets:
        if p not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {p!r}")
    if not (methods and weights and seeds and presets):
        raise ValueError("methods, weights, seeds and presets must not be empty")


@dataclass(frozen=True)
class ParetoGrid:
    """What a Pareto front trains and evaluates: every (preset, method, force weight, seed) for
    ``timesteps`` environment steps, with ``env`` (keywords of :data:`ENV_FLAGS`) and further
    ``train_args`` (``coop-push train`` flags) for every new run; evaluated on ``episodes``
    episodes of the evaluation seed list ``eval_seed``, with ``n_boot`` bootstrap replicates."""

    presets: tuple[str, ...] = DEFAULT_PRESETS
    methods: tuple[str, ...] = DEFAULT_METHODS
    weights: tuple[float, ...] = DEFAULT_WEIGHTS
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    timesteps: int = 1_000_000
    env: dict[str, Any] = field(default_factory=dict)
    train_args: tuple[str, ...] = ()
    episodes: int = 32
    eval_seed: int = 0
    n_boot: int = 2000

    def __post_init__(self) -> None:
        weights = tuple(float(w) if isinstance(w, (int, float)) and not isinstance(w, bool) else w
                        for w in self.weights)
        for name, value in (("presets", tuple(self.presets)), ("methods", tuple(self.methods)),
                            ("weights", weights), ("seeds", tuple(self.seeds)),
                            ("train_args", tuple(self.train_args)), ("env", dict(self.env))):
            object.__setattr__(self, name, value)
        _check(list(self.methods), list(self.weights), list(self.seeds), list(self.presets))
        if isinstance(self.timesteps, bool) or not isinstance(self.timesteps, (int, np.integer)) \
                or self.timesteps < 1:
            raise ValueError(f"timesteps must be a positive int, got {self.timesteps!r}")
        if set(self.env) - set(ENV_FLAGS):
            raise ValueError(f"env keys must be among {ENV_FLAGS}, got {sorted(set(self.env) - set(ENV_FLAGS))}")
        evaluation_seeds(self.eval_seed, self.episodes)  # ValueError naming a bad seed or count

    @property
    def env_flags(self) -> list[str]:
        """``env`` as ``coop-push train`` flags."""
        return [x for k in ENV_FLAGS if self.env.get(k) is not None
                for x in (f"--{k.replace('_', '-')}", str(self.env[k]))]

    @property
    def size(self) -> int:
        return len(self.presets) * len(self.methods) * len(self.weights) * len(self.seeds)


def run_dir(out: str | Path, preset: str, method_name: str, weight: float, seed: int) -> Path:
    """``OUT/PRESET/METHOD-fW-sS``."""
    return Path(out) / preset / run_name(method(method_name), seed, force_weight=weight)


def _done_steps(d: Path) -> int | None:
    """Environment steps of a finished run in ``d`` (``None``: no run, or interrupted)."""
    if not (d / "config.json").is_file():
        return None
    meta = read_meta(d)
    return None if meta.get("interrupted") else int(meta.get("timesteps_done", 0))


def jobs(out: str | Path, presets: list[str], methods: list[str], weights: list[float],
         seeds: list[int], timesteps: int, env_flags: list[str],
         train_args: list[str]) -> list[tuple[Path, list[str]]]:
    """The ``coop-push train`` command lines still to run: ``[(run dir, argv)]`` (finished runs
    are skipped; a started one is resumed)."""
    todo = []
    for p in presets:
        for name in methods:
            m = method(name)
            for w in weights:
                for s in seeds:
                    d = run_dir(out, p, name, w, s)
                    done = _done_steps(d)
                    if done is not None and done >= timesteps:
                        continue
                    if (d / "config.json").is_file():
                        argv = [m.command, "--resume", str(d), "--timesteps", str(timesteps)]
                    else:
                        argv = [m.command, *m.flags, "--preset", p, *env_flags,
                                "--force-weight", f"{w:g}", "--seed", str(s),
                                "--timesteps", str(timesteps), "--out", str(d), *train_args]
                    todo.append((d, argv + ["--no-progress", "--quiet"]))
    return todo


def _train_all(todo: list[tuple[Path, list[str]]], n_jobs: int, log) -> None:
    def one(item: tuple[Path, list[str]]) -> tuple[Path, int, float]:
        d, argv = item
        d.parent.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        with open(d.parent / f"{d.name}.log", "a") as f:
            rc = subprocess.run([sys.executable, "-m", "train.cli", *argv], stdout=f,
                                stderr=subprocess.STDOUT).returncode
        return d, rc, time.time() - t0

    with ThreadPoolExecutor(max_workers=max(1, n_jobs)) as ex:
        for k, (d, rc, dt) in enumerate(ex.map(one, todo)):
            log(f"[pareto] {k + 1}/{len(todo)} trained {d} ({dt:.0f} s, rc {rc})")
            if rc != 0:
                raise RuntimeError(f"training {d} failed (rc {rc}); see {d.parent / (d.name + '.log')}")


def _cached_eval(path: Path, key: dict[str, Any], compute, log=lambda s: None) -> list[dict[str, Any]]:
    """The episodes stored in ``path`` for ``key``, else ``compute()`` (then stored)."""
    if path.is_file():
        with open(path) as f:
            c = json.load(f)
        if c.get("key") == key:
            return c["episodes"]
    log(f"[pareto] evaluating {path.parent / path.stem}")
    eps = compute()
    with open(path, "w") as f:
        json.dump({"key": key, "episodes": eps}, f)
    return eps


def _scores(episode_lists: list[list[dict[str, Any]]]) -> dict[str, np.ndarray]:
    return {m: np.array([[e[m] for e in eps] for eps in episode_lists]) for m in METRICS}


def dominance(points: dict[str, dict[str, Any]], learned: dict[str, dict[float, dict[str, Any]]],
              tol: float = FORCE_TOLERANCE) -> dict[str, dict[str, Any]]:
    """Per method: the weights that dominate the planner (``points["baseline"]``: IQM RMS position
    error at or below the planner's, IQM mean max normal force <= (1 + tol) x the oracle's), and how
    close the others come (ratios to the planner's error and to the oracle's force)."""
    pe = points["baseline"][Y_METRIC]["iqm"]
    of = points["oracle"][X_METRIC]["iqm"]
    out = {}
    for m, by_w in learned.items():
        rows = {}
        for w, agg in by_w.items():
            e, f = agg[Y_METRIC]["iqm"], agg[X_METRIC]["iqm"]
            rows[w] = {"err_ratio_to_planner": e / pe, "force_ratio_to_oracle": f / of,
                       "dominates": bool(e <= pe and f <= (1 + tol) * of)}
        dom = [w for w, r in rows.items() if r["dominates"]]
        tracking = [w for w, r in rows.items() if r["err_ratio_to_planner"] <= 1.0]
        if dom:
            best = min(dom, key=lambda w: rows[w]["force_ratio_to_oracle"])
            why = "dominates the planner"
        elif tracking:
            best = min(tracking, key=lambda w: rows[w]["force_ratio_to_oracle"])
            why = (f"tracks at or below the planner's error but needs "
                   f"{100 * (rows[best]['force_ratio_to_oracle'] - 1):.0f} % more force than the oracle")
        else:
            best = min(rows, key=lambda w: rows[w]["err_ratio_to_planner"])
            why = (f"never reaches the planner's tracking (best: "
                   f"{rows[best]['err_ratio_to_planner']:.3f} x its RMS position error)")
        out[m] = {"dominates": bool(dom), "dominating_weights": dom, "best_weight": best,
                  "verdict": why, "by_weight": rows}
    return out


def pareto(out: str | Path, grid: ParetoGrid | None = None, n_jobs: int = 2, verbose: bool = True,
           **overrides: Any) -> dict[str, Any]:
    """Train what is missing of ``grid`` (changed by ``overrides``, e.g. ``weights=[0, 1]``),
    ``n_jobs`` trainings at a time, evaluate, and write ``pareto.json``, ``pareto.png``,
    ``pareto.md`` in ``out``; returns the results."""
    g = dataclasses.replace(grid or ParetoGrid(), **overrides)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if verbose else (lambda s: None)
    t0 = time.time()
    todo = jobs(out, list(g.presets), list(g.methods), list(g.weights), list(g.seeds), g.timesteps,
                g.env_flags, list(g.train_args))
    log(f"[pareto] {len(todo)} runs to train ({n_jobs} at a time), {g.size - len(todo)} already done")
    _train_all(todo, n_jobs, log)
    t_train = time.time() - t0
    seeds_eval = evaluation_seeds(g.eval_seed, g.episodes)
    results: dict[str, Any] = {"seeds": seeds_eval, "methods": list(g.methods), "weights": list(g.weights),
                               "training_seeds": list(g.seeds), "timesteps": g.timesteps,
                               "force_tolerance": FORCE_TOLERANCE, "presets": {}}
    for p in g.presets:
        cfg = make_config(preset=p, **g.env)
        key = {"seeds": seeds_eval, "env_config": json.loads(json.dumps(cfg.to_dict())),
               "code": evaluation_code_version()}
        points = {}
        for name in POINTS:
            eps = _cached_eval(out / p / f"{name}_eval.json", key,
                               lambda name=name, cfg=cfg: evaluate_policy_on_seeds(
                                   name, cfg, seeds_eval, traces=False)["episodes"], log)
            points[name] = aggregate_matrix(_scores([eps]), g.n_boot)
        learned: dict[str, dict[float, dict[str, Any]]] = {}
        for m in g.methods:
            for w in g.weights:
                lists = []
                for s in g.seeds:
                    d = run_dir(out, p, m, w, s)
                    policy = policy_source(d, ignore_reward=True)
                    run_key = {**key, "timesteps_done": _done_steps(d)}  # a longer run: evaluate again
                    lists.append(_cached_eval(d / "pareto_eval.json", run_key, lambda f=policy, cfg=cfg: (
                        evaluate_policy_on_seeds(f, cfg, seeds_eval, traces=False)["episodes"]), log))
                learned.setdefault(m, {})[w] = aggregate_matrix(_scores(lists), g.n_boot)
        results["presets"][p] = {"env_config": cfg.to_dict(), "points": points,
                                 "learned": {m: {f"{w:g}": a for w, a in d.items()}
                                             for m, d in learned.items()},
                                 "dominance": dominance(points, learned)}
    results["dominates_on_all_presets"] = {
        m: all(results["presets"][p]["dominance"][m]["dominates"] for p in g.presets) for m in g.methods}
    results["wall_clock_s"] = {"train": t_train, "total": time.time() - t0}
    with open(out / "pareto.json", "w") as f:
        json.dump(results, f, indent=1, default=float)
    _plot(out / "pareto.png", results)
    (out / "pareto.md").write_text(markdown(results))
    return results


def _fmt(a: dict[str, float], s: float, prec: int) -> str:
    return f"{a['iqm'] * s:.{prec}f} [{a['ci_low'] * s:.{prec}f}, {a['ci_high'] * s:.{prec}f}]"


def markdown(results: dict[str, Any]) -> str:
    """The Pareto table and the dominance verdicts."""
    n_runs, n_eps = len(results["training_seeds"]), len(results["seeds"])
    lines = ["# Tracking against force: the Pareto front", "",
             f"{n_runs} training seeds x {results['timesteps']} environment steps per (method, force "
             f"weight); {n_eps} evaluation episodes (the same for every method). IQM [95 % stratified "
             "bootstrap interval]. A method *dominates the planner* when its RMS position error is at or "
             "below the planner's (`baseline`) and its mean max normal force within "
             f"{100 * results['force_tolerance']:.0f} % of the oracle's (orientation error shown, not "
             "part of the criterion).", "",
             "![Pareto front](pareto.png)", ""]
    for p, r in results["presets"].items():
        lines += [f"## Preset `{p}`", "",
                  "| method | force weight | rms pos err (cm) | mean max F_n (N) | rms theta err (rad) | "
                  "err / planner | force / oracle | dominates |", "|---|---|---|---|---|---|---|---|"]
        for name, a in r["points"].items():
            lines.append(f"| {name} | | {_fmt(a[Y_METRIC], 100, 2)} | {_fmt(a[X_METRIC], 1, 2)} | "
                         f"{_fmt(a['rms_theta_err'], 1, 3)} | | | |")
        for m, by_w in r["learned"].items():
            dom = r["dominance"][m]["by_weight"]
            for w, a in by_w.items():
                d = dom[float(w)]
                lines.append(f"| {m} | {w} | {_fmt(a[Y_METRIC], 100, 2)} | {_fmt(a[X_METRIC], 1, 2)} | "
                             f"{_fmt(a['rms_theta_err'], 1, 3)} | {d['err_ratio_to_planner']:.3f} | "
                             f"{d['force_ratio_to_oracle']:.3f} | {'yes' if d['dominates'] else 'no'} |")
        lines += [""]
        for m, d in r["dominance"].items():
            lines.append(f"- **{m}**: {d['verdict']} (best force weight {d['best_weight']:g}).")
        lines += [""]
    lines += ["## On every preset", ""]
    for m, ok in results["dominates_on_all_presets"].items():
        lines.append(f"- {m}: {'dominates the planner on every preset' if ok else 'does not dominate on every preset'}")
    return "\n".join(lines) + "\n"


def _plot(path: Path, results: dict[str, Any]) -> None:
    import matplotlib  # matplotlib: only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = list(results["presets"])
    fig, axes = plt.subplots(1, len(presets), figsize=(6.2 * len(presets), 4.6), squeeze=False)
    cmap = plt.get_cmap("tab10")
    markers = {"baseline": "s", "qp": "D", "oracle": "*"}

    def xy(a):
        x, y = a[X_METRIC], a[Y_METRIC]
        return (x["iqm"], 100 * y["iqm"], [[x["iqm"] - x["ci_low"]], [x["ci_high"] - x["iqm"]]],
                [[100 * (y["iqm"] - y["ci_low"])], [100 * (y["ci_high"] - y["iqm"])]])

    for ax, p in zip(axes[0], presets, strict=True):
        r = results["presets"][p]
        for i, (m, by_w) in enumerate(r["learned"].items()):
            pts = [(float(w), *xy(a)) for w, a in by_w.items()]
            pts.sort()
            ax.plot([q[1] for q in pts], [q[2] for q in pts], "-", color=cmap(i), alpha=0.6)
            for k, (w, x, y, xe, ye) in enumerate(pts):
                ax.errorbar(x, y, xerr=np.maximum(xe, 0), yerr=np.maximum(ye, 0), fmt="o",
                            color=cmap(i), ms=5, capsize=2, label=m if k == 0 else None)
                ax.annotate(f"{w:g}", (x, y), textcoords="offset points", xytext=(4, 3), fontsize=7,
                            color=cmap(i))
        for name, a in r["points"].items():
            x, y, xe, ye = xy(a)
            ax.errorbar(x, y, xerr=np.maximum(xe, 0), yerr=np.maximum(ye, 0), fmt=markers.get(name, "x"),
                        color="k", ms=8 if name == "oracle" else 6, capsize=2, label=name,
                        mfc="none" if name == "qp" else "k")
        of = r["points"]["oracle"][X_METRIC]["iqm"]
        pe = 100 * r["points"]["baseline"][Y_METRIC]["iqm"]
        force_error_axes(ax, of, pe, results["force_tolerance"],
                         f"preset {p} (labels: force weight; shaded: within "
                         f"{100 * results['force_tolerance']:.0f} % of the oracle's force)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
