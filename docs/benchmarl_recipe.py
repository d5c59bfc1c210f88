"""Evaluate runs of the BenchMARL recipe (``python -m benchmarl.run algorithm=coop_mappo|coop_ippo
task=coop_push/<task> experiment=coop_push ...``, docs/ecosystem.md) and plot their learning curves.

Each run's newest checkpoint (``train.runs.benchmarl.experiment_meta``) is loaded with
``coop_env.benchmarl_task.BenchMARLPolicy`` and
evaluated as ``coop-push evaluate`` does (``train.evaluation.protocol.evaluate_policy_on_seeds`` on
``evaluation_seeds(seed, episodes)``, deterministic actions; IQM over the episodes, success: mean),
beside the planner (``baseline``) on the same seeds. The wall time of a run is the time from its
Hydra config (written at the start) to that checkpoint. The curves are the runs' own csv logs
(``train.runs.benchmarl.read_benchmarl_eval_log``, as ``coop-push compare`` reads them):
``eval/info/rms_pos_err`` and ``eval/info/mean_max_normal`` (BenchMARL's deterministic evaluation
episodes, every ``evaluation_interval`` frames) against the frames. Needs BenchMARL (and matplotlib
for ``--plot``). Usage::

    python docs/benchmarl_recipe.py RUN_DIR... [--episodes 32] [--json out.json] [--plot curves.png]

``RUN_DIR``: a run's ``experiment.save_folder`` or its experiment folder.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from train.runs.benchmarl import experiment_folder, experiment_meta, read_benchmarl_eval_log


def _folder(run: Path) -> Path:
    folder = experiment_folder(run)
    if folder is None:
        raise ValueError(f"run_dir must be a BenchMARL experiment folder or its save folder, got {str(run)!r}")
    return folder


def _frames_to(log: list[dict[str, float]], rms_pos_err: float) -> int | None:
    """Frames at the run's first evaluation with an rms position error <= ``rms_pos_err``."""
    return next((int(r["env_steps"]) for r in log if r["rms_pos_err"] <= rms_pos_err), None)


def evaluate(runs: list[Path], episodes: int, seed: int) -> dict[str, Any]:
    from coop_env.benchmarl_task import BenchMARLPolicy
    from train.config.seeds import evaluation_seeds
    from train.evaluation.protocol import evaluate_policy_on_seeds
    from train.evaluation.statistics import aggregate

    seeds = evaluation_seeds(seed, episodes)
    rows, cfg = [], None
    for run in runs:
        folder = _folder(run)
        meta, ckpt = experiment_meta(folder)
        policy = BenchMARLPolicy.from_checkpoint(ckpt)
        run_cfg = policy.experiment.task.env_config()
        if cfg is not None and run_cfg.to_dict() != cfg.to_dict():
            raise ValueError(f"runs must share one env configuration; {str(run)!r} differs")
        cfg = run_cfg
        agg = aggregate(evaluate_policy_on_seeds(policy, cfg, seeds, traces=False)["episodes"])
        start = min(run.rglob(".hydra/config.yaml"), key=lambda p: p.stat().st_mtime, default=ckpt)
        rows.append(dict(run=run.name, folder=str(folder), algorithm=meta["training"]["mode"],
                         seed=meta["training"]["seed"], frames=meta["timesteps_done"],
                         wall_s=round(ckpt.stat().st_mtime - start.stat().st_mtime),
                         frames_to_1cm=_frames_to(read_benchmarl_eval_log(folder), 0.01),
                         rms_pos_err_cm=100 * agg["rms_pos_err"]["iqm"], mean_max_normal=agg["mean_max_normal"]["iqm"],
                         success=agg["success"]["mean"], aggregate=agg))
    planner = aggregate(evaluate_policy_on_seeds("baseline", cfg, seeds, traces=False)["episodes"])
    return dict(env_config=cfg.to_dict(), seeds=seeds, runs=rows, planner=dict(
        rms_pos_err_cm=100 * planner["rms_pos_err"]["iqm"], mean_max_normal=planner["mean_max_normal"]["iqm"],
        success=planner["success"]["mean"], aggregate=planner))


def table(result: dict[str, Any]) -> str:
    lines = ["| algorithm | seed | frames | rms pos err (cm) | mean max F_n (N) | success | wall time (min) "
             "| frames to <= 1 cm (training evaluations) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in result["runs"]:
        to = "-" if r["frames_to_1cm"] is None else f"{r['frames_to_1cm']:,}"
        lines.append(f"| {r['algorithm']} | {r['seed']} | {r['frames']:,} | {r['rms_pos_err_cm']:.2f} | "
                     f"{r['mean_max_normal']:.1f} | {r['success']:.2f} | {r['wall_s'] / 60:.1f} | {to} |")
    p = result["planner"]
    lines.append(f"| planner (baseline) | - | - | {p['rms_pos_err_cm']:.2f} | {p['mean_max_normal']:.1f} | "
                 f"{p['success']:.2f} | - | - |")
    return "\n".join(lines)


def plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    colours: dict[str, str] = {}
    for row in result["runs"]:
        first = row["algorithm"] not in colours
        c = colours.setdefault(row["algorithm"], f"C{len(colours)}")
        log = read_benchmarl_eval_log(Path(row["folder"]))
        steps = [r["env_steps"] for r in log]
        for ax, name, scale in ((axes[0], "rms_pos_err", 100.0), (axes[1], "mean_max_normal", 1.0)):
            ax.plot(steps, [r[name] * scale for r in log], color=c, alpha=0.8,
                    label=row["algorithm"] if first else None)
    p = result["planner"]
    for ax, value, title in ((axes[0], p["rms_pos_err_cm"], "rms position error (cm)"),
                             (axes[1], p["mean_max_normal"], "mean max normal force (N)")):
        ax.axhline(value, color="k", ls="--", lw=1, label="planner")
        ax.set_xlabel("frames (env steps)")
        ax.set_title(title)
    axes[0].set_yscale("log")
    axes[0].axhline(1.0, color="grey", ls=":", lw=1)
    axes[0].legend()
    fig.suptitle(f"BenchMARL recipe, coop_push/{result['env_config']['task']} (evaluation episodes of each run)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0, help="evaluation seed list (as coop-push evaluate --seed)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--plot", type=Path)
    a = ap.parse_args(argv)
    result = evaluate(a.runs, a.episodes, a.seed)
    print(table(result))
    if a.json:
        a.json.write_text(json.dumps(result, indent=2))
    if a.plot:
        plot(result, a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
