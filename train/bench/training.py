"""``coop-push bench --train``: training throughput and time to the planner's tracking.

For each recipe (:data:`train.config.settings.RECIPES`) and training seed, one ``coop-push train`` run
(:func:`train.learners.sb3.training.train`, ``--mode centralized`` unless ``--mode`` says otherwise, task ``circle``
/ preset ``pressure`` unless the env flags say otherwise) is evaluated every ``--eval-freq``
environment steps on its held-out validation episodes (:func:`train.config.seeds.validation_seeds`)
and stopped as soon as its rms position error (the mean over those episodes) is at or below the
paper's planner's (``baseline``) on the same episodes. Reported per run and as the IQM over
seeds with the range (min, max):

- ``env_steps_per_s``: environment steps per second of training (the periodic evaluations'
  time is kept out: ``train_wall_s`` of ``eval_log.csv``);
- ``update_percent``: the percentage of the training time spent in the network updates (the rest is
  the rollouts: simulator and policy inference); ``rollout_steps_per_s`` and
  ``update_steps_per_s``: the env-steps/s the rollouts alone and the updates alone would allow
  (the training rate is their harmonic combination, so it stays below both; with ``overlap``
  the two run at once and the rate approaches the slower one);
- ``steps_to_planner``: environment steps until the planner's tracking (not affected by the
  machine's load; resolution ``--eval-freq``);
- ``seconds_to_planner``: training wall clock until then (evaluation pauses left out);
  ``wall_to_planner``: the same with the evaluations and the run's start-up (environment and
  model construction) counted.

``--curves FILE.png`` keeps training to ``--max-steps`` (no early stop) and plots the learning
curves (rms position error against environment steps and against training wall clock, every
seed, the planner's level) of the recipes, with the data in ``FILE.json``. The figures in the
README and ``docs/results/recipe-curves.png`` come from::

    coop-push bench --train --json                       # fast recipe, 5 seeds, to the planner
    coop-push bench --train --recipes fast legacy --curves docs/results/recipe-curves.png \\
        --max-steps 600000 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig
from coop_env.config import env_config_from_args
from train.bench.machine import describe, machine_info
from train.config.seeds import validation_seeds
from train.config.settings import TrainConfig
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.statistics import iqm
from train.learners.sb3.training import train
from train.runs.logs import read_eval_log

__all__ = ["run_train_bench", "train_bench", "merge_results", "format_train_table", "plot_curves",
           "TRAIN_TARGETS"]

#: targets on 2 CPU cores, centralized mode: figure -> (description, threshold, higher is better)
TRAIN_TARGETS: dict[str, tuple[str, float, bool]] = {
    "env_steps_per_s": ("training env-steps/s (IQM over seeds)", 40_000.0, True),
    "seconds_to_planner": ("training seconds to the planner's rms position error (IQM)", 60.0, False),
}
_SUMMARY = ("env_steps_per_s", "steps_to_planner", "seconds_to_planner", "wall_to_planner",
            "update_percent", "rollout_steps_per_s", "update_steps_per_s")


def _planner_rms(cfg: EnvConfig, seeds: list[int]) -> float:
    eps = evaluate_policy_on_seeds("baseline", cfg, seeds, traces=False)["episodes"]
    return float(np.mean([e["rms_pos_err"] for e in eps]))


def train_bench(cfg: EnvConfig, recipe: str, seed: int, mode: str = "centralized",
                max_steps: int = 1_000_000, eval_freq: int = 10_000, eval_episodes: int = 16,
                stop: bool = True, run_dir: Path | None = None, **overrides: Any) -> dict[str, Any]:
    """One run of ``recipe`` with ``seed``: its figures and its learning curve."""
    tc = TrainConfig.recipe(recipe, **{**dict(mode=mode, seed=seed, timesteps=max_steps,
                                              eval_freq=eval_freq, eval_episodes=eval_episodes,
                                              checkpoint_freq=max_steps), **overrides})
    target = _planner_rms(cfg, validation_seeds(seed, eval_episodes))
    hit: dict[str, float] = {}

    def stop_when(row: dict[str, Any]) -> bool:
        if not hit and row["rms_pos_err"] <= target:
            hit.update(row)
            hit["wall_to_planner"] = time.perf_counter() - t0
        return stop and bool(hit)

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(run_dir) if run_dir is not None else Path(tmp) / "run"
        t0 = time.perf_counter()
        meta = train(cfg, tc, out, progress_bar=False, verbose=0, name=f"bench-{recipe}-s{seed}",
                     stop_when=stop_when)
        wall = time.perf_counter() - t0
        curve = read_eval_log(out)
    steps, tw = int(meta["timesteps_done"]), float(meta["train_wall_s"])
    return {"recipe": recipe, "seed": seed, "mode": mode, "planner_rms_pos_err": target,
            "env_steps": steps, "train_wall_s": tw, "wall_s": wall,
            "env_steps_per_s": steps / tw if tw > 0 else math.nan,
            **_phases(meta, steps),
            "steps_to_planner": int(hit["env_steps"]) if hit else None,
            "seconds_to_planner": float(hit["train_wall_s"]) if hit else None,
            "wall_to_planner": float(hit["wall_to_planner"]) if hit else None,
            "final_rms_pos_err": curve[-1]["rms_pos_err"] if curve else None,
            "training": tc.to_dict(),
            "curve": [{k: r[k] for k in ("env_steps", "train_wall_s", "wall_clock_s", "rms_pos_err",
                                         "mean_max_normal", "return")} for r in curve]}


def _phases(meta: dict[str, Any], steps: int) -> dict[str, float]:
    """Where the training time went: the share of the network updates, and the env-steps/s that
    the rollouts alone (simulator + policy inference) and the updates alone would allow."""
    ro, up = float(meta.get("rollout_wall_s", math.nan)), float(meta.get("update_wall_s", math.nan))
    # with overlap the learner's rollout time is its wait for the worker; the rollouts alone are
    # the worker's collection time
    alone = float(meta.get("worker_rollout_s", ro))
    return {"update_percent": 100 * up / (ro + up) if ro + up > 0 else math.nan,
            "rollout_steps_per_s": steps / alone if alone > 0 else math.nan,
            "update_steps_per_s": steps / up if up > 0 else math.nan}


def _iqm(x: list[float]) -> float:
    return float(iqm(np.asarray(x, float))) if x else math.nan


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"seeds": [r["seed"] for r in runs],
                           "reached_planner": sum(r["steps_to_planner"] is not None for r in runs)}
    for k in _SUMMARY:
        # a run that never reached the planner counts as +inf (IQM is robust to a few)
        x = [math.inf if r[k] is None else float(r[k]) for r in runs]
        finite = [v for v in x if math.isfinite(v)]
        out[k] = {"iqm": _iqm(x) if len(finite) == len(x) or len(x) >= 4 else math.nan,
                  "min": min(x) if x else math.nan, "max": max(x) if x else math.nan}
    return out


def _field_values(items: list[str]) -> dict[str, Any]:
    """``["n_epochs=4", "net_arch=[64, 64]"]`` -> TrainConfig field values (Python literals)."""
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or key not in names:
            raise ValueError(f"--set takes FIELD=VALUE with FIELD one of {sorted(names)}, got {item!r}")
        try:
            out[key] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            out[key] = text
    return out


def run_train_bench(args: argparse.Namespace) -> dict[str, Any]:
    """The ``--train`` benchmark of ``coop-push bench`` as one JSON-able dict (``args``: the
    command's flags, :mod:`train.commands.bench`)."""
    quick = bool(getattr(args, "quick", False))
    seeds = args.seeds if args.seeds is not None else ([0] if quick else [0, 1, 2, 3, 4])
    max_steps = args.max_steps or (2048 if quick else 1_000_000)
    eval_freq = args.eval_freq or (1024 if quick else 10_000)
    cfg = env_config_from_args(args, **({"max_cycles": 60} if quick else {}))
    extra: dict[str, Any] = ({"n_envs": 8, "n_steps": 64, "net_arch": [16, 16]} if quick else {})
    extra.update(_field_values(args.set))
    t0 = time.time()
    # the machine as it starts (load), its thread settings once the runs have set them up
    res: dict[str, Any] = {"machine": machine_info(), "env_config": {k: cfg.to_dict()[k] for k in
                                                                     ("task", "preset", "f_max")},
                           "mode": args.mode, "max_steps": max_steps, "eval_freq": eval_freq,
                           "set": extra,
                           "stop_at_planner": args.curves is None, "recipes": {}}
    for recipe in args.recipes:
        runs = []
        for seed in seeds:
            run_dir = Path(args.runs_dir) / f"{recipe}-s{seed}" if args.runs_dir else None
            r = train_bench(cfg, recipe, seed, args.mode, max_steps, eval_freq, args.eval_episodes,
                            stop=args.curves is None, run_dir=run_dir, **extra)
            print(f"bench --train: {recipe} seed {seed}: {r['env_steps_per_s']:.0f} env-steps/s, "
                  f"planner reached at {r['steps_to_planner']} steps / {r['seconds_to_planner']} s",
                  file=sys.stderr, flush=True)
            runs.append(r)
        res["recipes"][recipe] = {"summary": _summary(runs), "runs": runs}
        if args.mode == "centralized" and recipe != "legacy":
            s = res["recipes"][recipe]["summary"]
            res["recipes"][recipe]["targets"] = {
                k: {"description": desc, "threshold": thr, "value": s[k]["iqm"],
                    "met": bool(s[k]["iqm"] >= thr if higher else s[k]["iqm"] <= thr)}
                for k, (desc, thr, higher) in TRAIN_TARGETS.items()}
    # the default recipe's targets (the other recipes' are under "recipes")
    res["targets"] = res["recipes"].get("fast", {}).get("targets", {})
    res["machine"] = {**machine_info(), "load_average_1min": res["machine"]["load_average_1min"]}
    res["total_wall_s"] = time.time() - t0
    if args.curves:
        plot_curves(res, Path(args.curves))
    return res


def merge_results(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One result with the recipes of several ``--curves`` JSON results (same task and mode)."""
    res = dict(parts[0])
    res["recipes"] = {}
    for p in parts:
        if (p["mode"], p["env_config"]) != (parts[0]["mode"], parts[0]["env_config"]):
            raise ValueError("--from-json: the results differ in mode or environment")
        res["recipes"].update(p["recipes"])
    res["total_wall_s"] = sum(p["total_wall_s"] for p in parts)
    res["machines"] = [p["machine"] for p in parts]
    res["targets"] = next((p["targets"] for p in parts if p.get("targets")), {})
    return res


def plot_curves(res: dict[str, Any], png: Path) -> None:
    """Learning curves of every recipe and seed against env steps and training wall clock;
    writes ``png`` and the data as ``png`` with the suffix ``.json``."""
    import matplotlib  # matplotlib: only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    png.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), sharey=True)
    colours = {"fast": "tab:blue", "legacy": "tab:orange", "fast-overlap": "tab:green"}
    targets = []
    for recipe, d in res["recipes"].items():
        for i, r in enumerate(d["runs"]):
            targets.append(r["planner_rms_pos_err"])
            c = r["curve"]
            if not c:
                continue
            y = [100 * p["rms_pos_err"] for p in c]
            kw = dict(color=colours.get(recipe), alpha=0.8, lw=1.2,
                      label=f"{recipe} ({len(d['runs'])} seeds)" if i == 0 else None)
            axes[0].plot([p["env_steps"] for p in c], y, **kw)
            axes[1].plot([p["train_wall_s"] for p in c], y, **kw)
    for ax in axes:
        if targets:
            ax.axhline(100 * float(np.mean(targets)), color="k", ls="--", lw=1, label="planner (baseline)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_xlabel("environment steps")
    axes[1].set_xlabel("training wall clock (s, evaluations left out)")
    axes[0].set_ylabel("held-out rms position error (cm)")
    axes[0].legend()
    loads = [m.get("load_average_1min") for m in res.get("machines", [res["machine"]])]
    load = ", ".join(f"{x:.1f}" for x in loads if x is not None)
    fig.suptitle(f"PPO recipes, --mode {res['mode']}, {res['env_config']['task']}/"
                 f"{res['env_config']['preset']}\n{res['machine'].get('cpus', '?')} CPUs, 1-min load "
                 f"average at the start: {load or '?'} (wall clock is comparable on an idle machine only)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    png.with_suffix(".json").write_text(json.dumps(res, indent=1, default=float))


def _fmt(v: float | None, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-" if v is None else "inf"
    return f"{v:,.0f}{unit}" if abs(v) >= 100 else f"{v:.1f}{unit}"


def format_train_table(res: dict[str, Any]) -> str:
    """Per recipe: IQM [min, max] over seeds of each figure; then the targets."""
    lines = [f"training benchmark: --mode {res['mode']}, {res['env_config']['task']}/"
             f"{res['env_config']['preset']}, evaluation every {res['eval_freq']} env steps "
             f"(IQM [min, max] over seeds)", *(f"  {x}" for x in describe(res["machine"]))]
    for recipe, d in res["recipes"].items():
        s = d["summary"]
        tc = d["runs"][0]["training"] if d["runs"] else {}
        lines.append(f"  {recipe}: seeds {s['seeds']}, {s['reached_planner']} reached the planner; trained on "
                     f"{tc.get('torch_threads', '?')} torch and {tc.get('sim_threads', '?')} simulator threads")
        for k, unit in (("env_steps_per_s", ""), ("steps_to_planner", ""), ("seconds_to_planner", " s"),
                        ("wall_to_planner", " s"), ("update_percent", " %"), ("rollout_steps_per_s", ""),
                        ("update_steps_per_s", "")):
            lines.append(f"    {k:20s} {_fmt(s[k]['iqm'], unit)} [{_fmt(s[k]['min'], unit)}, "
                         f"{_fmt(s[k]['max'], unit)}]")
    for recipe, d in res["recipes"].items():
        for t in d.get("targets", {}).values():
            lines.append(f"  target ({recipe}) {t['description']}: {_fmt(t['value'])} vs "
                         f"{t['threshold']:g} {'met' if t['met'] else 'NOT met'}")
    lines.append(f"  total wall clock {res['total_wall_s']:.0f} s")
    return "\n".join(lines)


