"""BenchMARL MAPPO against our SB3 PPO ``shared`` mode at the same environment-step budget.

Both train on the same task (BenchMARL: MLP actor and centralized critic on the global state, its yamls'
settings except, with ``--benchmarl-recipe matched`` (the default), the batch and epoch layout and the
learning rate set to ours, :data:`MATCHED`; ours: ``coop-push train --mode shared``, the package's
recipe), with the same torch thread count, and are then evaluated
by the same protocol, ``train.evaluation.protocol.evaluate_policy_on_seeds`` on the same fixed evaluation
seeds (deterministic actions): RMS position and orientation error, mean and peak of the largest
normal force per step, and each one's training wall clock.

Needs BenchMARL (see docs/ecosystem.md for the install). Usage::

    python docs/ecosystem_compare.py --timesteps 491520 --out runs/ecosystem-compare
    python docs/ecosystem_compare.py --timesteps 20000 --episodes 8      # a short check

Writes ``<out>/compare.json`` and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

SHOW = (("rms_pos_err", "RMS position error (cm)", 100.0), ("rms_theta_err", "RMS orientation error (rad)", 1.0),
        ("mean_max_normal", "mean max normal force (N)", 1.0), ("peak_normal", "peak normal force (N)", 1.0),
        ("return", "return", 1.0))


#: BenchMARL experiment fields laid out as our PPO recipe (train/config/settings.py defaults): batches of 256 envs
#: x 32 steps, 5 epochs of 4 minibatches, learning rate 3e-4 (BenchMARL's defaults: 10 envs x 600 steps,
#: 45 epochs of minibatches of 400, lr 5e-5, i.e. 34 times the gradient steps per environment step)
MATCHED = dict(on_policy_collected_frames_per_batch=8192, on_policy_n_envs_per_worker=256,
               on_policy_n_minibatch_iters=5, on_policy_minibatch_size=2048, lr=3e-4)


def _evaluate(policy: Any, task: str, episodes: int, seed: int) -> dict[str, Any]:
    from coop_env import make_config
    from train.config.seeds import evaluation_seeds
    from train.evaluation.protocol import evaluate_policy_on_seeds
    from train.evaluation.statistics import aggregate
    from train.learners.frameworks import policy_source

    if isinstance(policy, (str, Path)):  # a run directory
        policy = policy_source(policy)

    res = evaluate_policy_on_seeds(policy, make_config(task=task), evaluation_seeds(seed, episodes), traces=False)
    return aggregate(res["episodes"])


def run_sb3(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    run_dir = out / "sb3-shared"
    cmd = [sys.executable, "-m", "train.cli", "train", "--mode", "shared", "--task", args.task,
           "--seed", str(args.seed), "--timesteps", str(args.timesteps), "--eval-freq", "0",
           "--torch-threads", str(args.torch_threads), "--out", str(run_dir), "--no-progress", "--quiet"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    wall = time.perf_counter() - t0
    meta = json.loads((run_dir / "config.json").read_text())
    return {"command": " ".join(["coop-push", *cmd[3:]]), "frames": meta["timesteps_done"],
            "train_seconds": meta["train_wall_s"], "process_seconds": wall,
            "metrics": _evaluate(str(run_dir), args.task, args.episodes, 0)}


def run_benchmarl(args: argparse.Namespace, out: Path) -> dict[str, Any]:
    import torch

    from coop_env.benchmarl_task import BenchMARLPolicy, make_experiment

    torch.set_num_threads(args.torch_threads)
    folder = out / "benchmarl-mappo"
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    recipe = MATCHED if args.benchmarl_recipe == "matched" else {}
    exp = make_experiment("mappo", args.task, seed=args.seed, save_folder=str(folder),
                          max_n_frames=args.timesteps, evaluation=False, loggers=["csv"], render=False,
                          checkpoint_at_end=False, **recipe)
    exp.run()
    wall = time.perf_counter() - t0
    return {"frames": exp.total_frames, "train_seconds": exp.total_time, "process_seconds": wall,
            "folder": str(exp.folder_name),
            "metrics": _evaluate(BenchMARLPolicy(exp), args.task, args.episodes, 0)}


def _versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for d in ("coop-push", "benchmarl", "torchrl", "tensordict", "torch", "stable-baselines3", "gymnasium",
              "pettingzoo"):
        try:
            out[d] = version(d)
        except PackageNotFoundError:
            out[d] = None
    return out


def table(res: dict[str, Any]) -> str:
    rows = [r for r in ("sb3_shared", "benchmarl_mappo") if r in res]
    names = {"sb3_shared": "SB3 PPO shared (ours)", "benchmarl_mappo": "BenchMARL MAPPO"}
    lines = ["| metric (IQM over episodes) | " + " | ".join(names[r] for r in rows) + " |",
             "| --- |" + " --- |" * len(rows)]
    for key, label, scale in SHOW:
        lines.append(f"| {label} | " + " | ".join(f"{res[r]['metrics'][key]['iqm'] * scale:.3g}" for r in rows) + " |")
    lines.append("| environment steps trained | " + " | ".join(f"{res[r]['frames']}" for r in rows) + " |")
    lines.append("| training wall clock (s) | " + " | ".join(f"{res[r]['train_seconds']:.0f}" for r in rows) + " |")
    lines.append("| process wall clock incl. setup (s) | "
                 + " | ".join(f"{res[r]['process_seconds']:.0f}" for r in rows) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--timesteps", type=int, default=500_000, help="environment steps for each (default 500000)")
    p.add_argument("--task", default="circle")
    p.add_argument("--seed", type=int, default=0, help="training seed of both")
    p.add_argument("--episodes", type=int, default=32, help="evaluation episodes (fixed seeds)")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--out", default="runs/ecosystem-compare")
    p.add_argument("--only", choices=("sb3", "benchmarl"), default=None)
    p.add_argument("--benchmarl-recipe", choices=("matched", "default"), default="matched",
                   help="matched: BenchMARL's batch/epoch layout set to ours (MATCHED); default: BenchMARL's yamls")
    args = p.parse_args(argv)
    if args.timesteps < 1:
        p.error(f"--timesteps must be positive, got {args.timesteps}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res: dict[str, Any] = {"date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                           "command": "python docs/ecosystem_compare.py " + " ".join(argv or sys.argv[1:]),
                           "settings": vars(args), "versions": _versions()}
    if args.only in (None, "sb3"):
        res["sb3_shared"] = run_sb3(args, out)
    if args.only in (None, "benchmarl"):
        res["benchmarl_mappo"] = run_benchmarl(args, out)
    (out / "compare.json").write_text(json.dumps(res, indent=1))
    print(table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
