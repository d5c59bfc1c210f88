"""The measured figures of docs/scale-out.md, from one command (needs the ``ray`` extra)::

    python docs/scale_out_figures.py --out runs/scale-out            # the published budgets
    python docs/scale_out_figures.py --out /tmp/so --budget 20000 --throughput-steps 8192 \\
        --sweep-steps 20000                                          # a quick look

1. RLlib PPO throughput (``coop-push rllib --mode shared``) with 1 and 2 env runners, each
   ``--env-runners`` kind (``batched``: one batched core per runner; ``rllib``: RLlib's runner
   over separate PettingZoo envs) side by side in ``--rounds`` interleaved rounds: environment
   steps per second of whole iterations (sampling and learning), the first iteration (start-up)
   left out.
2. SB3 (``coop-push train --mode shared``) against RLlib (``coop-push rllib --mode shared``,
   one env runner) at the same budget of environment steps: tracking error and force
   (``coop-push evaluate`` on the same 32 evaluation episodes, IQM) and wall clock.
3. The grid of ``docs/results.sh`` (4 methods x ``--seeds``, preset ``pressure``) at
   ``--sweep-steps`` per run, trained the way ``docs/results.sh`` did before it used the sweep
   (``xargs -P 2 coop-push train``) and with ``coop-push sweep`` (embedded Ray, one trial per core).

Writes ``OUT/figures.json`` and prints a markdown table stamped with the command and the date.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import subprocess
import sys
import time
from pathlib import Path

from train.config.methods import METHODS as ALL_METHODS

METHODS = {m: list(ALL_METHODS[m].flags) for m in ("centralized", "shared", "ctde", "centralized-residual")}


def sh(args: list[str], log: Path) -> float:
    """Run ``coop-push ARGS`` (output to ``log``); returns the wall clock in seconds."""
    t0 = time.time()
    with open(log, "w") as f:
        subprocess.run([sys.executable, "-m", "train.cli", *args], check=True, stdout=f,
                       stderr=subprocess.STDOUT)
    return time.time() - t0


def throughput(run: Path) -> float:
    with open(run / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    rows = [r for r in rows[1:] or rows if float(r["env_steps_per_s"]) > 0]
    steps = sum(int(r["iteration_env_steps"]) for r in rows)
    secs = sum(int(r["iteration_env_steps"]) / float(r["env_steps_per_s"]) for r in rows)
    return steps / secs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/scale-out")
    ap.add_argument("--budget", type=int, default=200_000, help="env steps of the SB3 vs RLlib runs")
    ap.add_argument("--throughput-steps", type=int, default=20_480)
    ap.add_argument("--sweep-steps", type=int, default=100_000, help="env steps per grid run")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--skip", nargs="*", default=[], choices=["throughput", "budget", "sweep"])
    ap.add_argument("--env-runners", nargs="+", default=["batched", "rllib"], choices=["batched", "rllib"],
                    help="RLlib env runner kinds whose throughput is measured side by side")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the throughput runs")
    a = ap.parse_args()
    out = Path(a.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    fig: dict = {"command": "python docs/scale_out_figures.py " + shlex.join(sys.argv[1:]),
                 "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                 "nproc": os.cpu_count(), "load_average_at_start": os.getloadavg()[0]}
    if "throughput" not in a.skip:
        for r in range(a.rounds):  # interleaved: each round runs every runner kind and count once
            for k in (1, 2):
                for kind in a.env_runners:
                    name = f"{kind}_{k}_runners"
                    run = out / f"throughput-{name}-{r}"
                    wall = sh(["rllib", "--mode", "shared", "--timesteps", str(a.throughput_steps),
                               "--num-env-runners", str(k), "--env-runner", kind, "--out", str(run),
                               "--quiet"], out / f"throughput-{name}-{r}.log")
                    fig.setdefault(f"rllib_env_steps_per_s_{name}", []).append(round(throughput(run), 1))
                    fig.setdefault(f"rllib_wall_clock_s_{name}", []).append(round(wall, 1))
        for k in (1, 2):
            if {"batched", "rllib"} <= set(a.env_runners):
                fig[f"batched_over_rllib_{k}_runners"] = [round(b / r, 2) for b, r in zip(
                    fig[f"rllib_env_steps_per_s_batched_{k}_runners"], fig[f"rllib_env_steps_per_s_rllib_{k}_runners"])]
    if "budget" not in a.skip:
        runs = {"sb3-shared": ["train", "--mode", "shared", "--no-progress"],
                "rllib-shared": ["rllib", "--mode", "shared", "--num-env-runners", "1"]}
        for name, cmd in runs.items():
            sh([*cmd, "--timesteps", str(a.budget), "--out", str(out / name), "--quiet"], out / f"{name}.log")
        res = subprocess.run([sys.executable, "-m", "train.cli", "evaluate", "--policy",
                              *(str(out / n) for n in runs), "baseline", "--episodes", "32", "--json"],
                             check=True, capture_output=True, text=True)
        ev = json.loads(res.stdout)["results"]
        for name in (*runs, "baseline"):
            meta = json.loads((out / name / "config.json").read_text()) if name in runs else {}
            fig[f"budget_{name}"] = {
                "rms_pos_err_cm": round(100 * ev[name]["rms_pos_err"]["iqm"], 2),
                "mean_max_normal_N": round(ev[name]["mean_max_normal"]["iqm"], 2),
                "success": round(ev[name]["success"]["mean"], 2),
                "training_wall_clock_s": round(meta["wall_clock_s"], 1) if meta else None}
    if "sweep" not in a.skip:
        jobs = [[*flags, "--preset", "pressure", "--seed", str(s), "--timesteps", str(a.sweep_steps),
                 "--no-progress", "--quiet", "--out", str(out / "xargs" / f"{m}-s{s}")]
                for m, flags in METHODS.items() for s in a.seeds]
        lines = "\n".join(shlex.join(j) for j in jobs) + "\n"
        t0 = time.time()
        subprocess.run(["xargs", "-P", "2", "-L", "1", sys.executable, "-m", "train.cli", "train"],
                       input=lines, text=True, check=True, stdout=subprocess.DEVNULL)
        fig["grid_runs"] = len(jobs)
        fig["grid_xargs_wall_clock_s"] = round(time.time() - t0, 1)
        fig["grid_sweep_wall_clock_s"] = round(sh(
            ["sweep", "--methods", *METHODS, "--presets", "pressure", "--seeds", *map(str, a.seeds),
             "--timesteps", str(a.sweep_steps), "--out", str(out / "sweep"), "--no-report", "--quiet"],
            out / "sweep.log"), 1)
    (out / "figures.json").write_text(json.dumps(fig, indent=2))
    print(f"Measured {fig['date']} with `{fig['command']}` ({fig['nproc']} cores, load average "
          f"{fig['load_average_at_start']:.1f} at the start):\n")
    print("| figure | value |\n|---|---|")
    for k, v in fig.items():
        if k not in ("command", "date", "nproc", "load_average_at_start"):
            print(f"| {k} | {v} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
