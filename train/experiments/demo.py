"""The main job (``coop-push demo``): baseline and ablations, brief PPO, one report.

With no arguments, on 2 CPU cores in a few minutes (the wall clock is printed and written into
the report):

1. evaluates the paper's planner (``baseline``) and its ablations (``pd-lp``: no neural
   adaptation; ``qp``: minimum-sum-of-squares instead of the minimax LP; ``oracle``: true friction,
   an upper bound) on the fixed evaluation seeds;
2. trains PPO briefly (the default recipe of :class:`train.config.settings.TrainConfig`) in the
   centralized and shared (per-agent, one policy for all fingers) modes, and a shared-mode
   residual policy on top of the planner;
3. evaluates everything on the same seeds and writes ``runs/demo/report.md`` with the table
   (IQM with 95 % bootstrap intervals, probability of improvement over the baseline) and plots,
   prints the table and says where the report is.

Default task and preset: ``circle`` with preset ``pressure`` and ``f_max`` 30 N. Circles of
random radius, speed, centre and direction need continuous dynamic pushing (the paper's task is
a single fixed trajectory, easy to overfit), and the ``pressure`` preset randomises the unknown
support pressure distribution and coefficient (U[0.3, 0.7]), which is the uncertainty the
paper's adaptive controller is built for; ``f_max`` 30 N bounds the action space so that
normalised actions are meaningful, and lies well above the baseline's typical peak forces, so the
comparison is about tracking and force use, not saturation.

``--budget tiny`` trains a few thousand steps (for tests, seconds); ``--budget small`` about a
tenth of the default; ``--timesteps`` overrides the per-run budget.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

from baselines.policy import POLICY_NAMES
from coop_env import EnvConfig
from train.config.methods import method
from train.config.settings import TrainConfig
from train.learners.sb3.training import train
from train.reports.compare import compare
from train.reports.tables import format_table

__all__ = ["BUDGETS", "DEMO_RUNS", "demo_train_config", "demo"]

BUDGETS = {
    # per-run environment steps, evaluation episodes, TrainConfig changes, bootstrap replicates
    "tiny": {"timesteps": 2048, "episodes": 4, "train": {"n_envs": 4, "n_steps": 64,
                                                         "n_minibatches": 2, "n_epochs": 2},
             "bootstrap": 200},
    "small": {"timesteps": 100_000, "episodes": 16, "train": {}, "bootstrap": 1000},
    "default": {"timesteps": 1_000_000, "episodes": 32, "train": {}, "bootstrap": 2000},
}
#: (method, share of the budget) of the PPO runs
DEMO_RUNS = (("centralized", 1.0), ("shared", 1.0), ("shared-residual", 0.5))


def demo_train_config(budget: str, method_name: str, seed: int, timesteps: int, episodes: int) -> TrainConfig:
    """The :class:`TrainConfig` of one demo run of ``method_name``: the default recipe with the
    budget's changes, evaluated five times on ``min(episodes, 16)`` validation episodes,
    checkpointed at the end."""
    b = BUDGETS[budget]
    m = method(method_name)
    tc = TrainConfig.recipe("fast", mode=m.mode, action=m.action, residual=m.residual, seed=seed, **b["train"])
    n = max(timesteps, tc.n_envs * tc.n_steps)
    return dataclasses.replace(tc, timesteps=n, eval_freq=max(n // 5, tc.n_envs),
                               eval_episodes=min(episodes, 16), checkpoint_freq=n)


def _clear_previous(run_dir: Path) -> None:
    """Remove a previous demo run in ``run_dir`` (only if it is one: name starts with demo-)."""
    cfg = run_dir / "config.json"
    if not run_dir.exists():
        return
    try:
        with open(cfg) as f:
            name = json.load(f).get("name", "")
    except (OSError, ValueError):
        name = ""
    if not str(name).startswith("demo-"):
        raise SystemExit(f"{run_dir} exists and is not a demo run; choose another --out")
    shutil.rmtree(run_dir)


def demo(out: str | Path, cfg: EnvConfig, budget: str = "default", timesteps: int | None = None,
         episodes: int | None = None, seed: int = 0, progress_bar: bool = True) -> dict[str, Any]:
    """Run the main job in ``out`` (module docstring): ``budget`` of :data:`BUDGETS`, with
    ``timesteps`` per PPO run and ``episodes`` evaluation episodes when given; returns the
    comparison's results (and prints the table and where the report is)."""
    t0 = time.time()
    b = dict(BUDGETS[budget])
    steps = int(timesteps or b["timesteps"])
    episodes = int(episodes or b["episodes"])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    total = len(DEMO_RUNS) + 1
    print(f"coop-push demo: task={cfg.task} preset={cfg.preset} f_max={cfg.f_max} "
          f"budget={budget} ({steps} env steps per PPO run, {episodes} evaluation episodes)",
          flush=True)
    runs = []
    for i, (name, share) in enumerate(DEMO_RUNS, start=1):
        tc = demo_train_config(budget, name, int(seed), int(steps * share), episodes)
        print(f"[{i}/{total}] training PPO {name} for {tc.timesteps} environment steps ...",
              flush=True)
        run_dir = out / "runs" / name
        _clear_previous(run_dir)
        train(cfg, tc, run_dir, progress_bar=progress_bar, verbose=1, name=f"demo-{name}")
        runs.append(run_dir)
    print(f"[{total}/{total}] evaluating the baseline, its ablations {POLICY_NAMES[1:]} and the PPO "
          f"runs on the same {episodes} seeds; writing the report ...", flush=True)
    notes = (f"Produced by `coop-push demo --budget {budget}` in "
             "{wall} on this machine. PPO runs are brief (one training seed each), so their "
             "numbers show what a short run reaches, not what PPO can reach; see "
             "`docs/results.md` for the longer multi-seed run.")
    res = compare(runs, out, config=cfg, verbose=True, analytic=POLICY_NAMES, episodes=episodes,
                  seed=int(seed), n_boot=b["bootstrap"], title="coop-push demo",
                  notes=notes.replace("{wall}", "WALL"))
    wall = time.time() - t0
    md = (out / "report.md").read_text().replace("WALL", f"{wall / 60:.1f} min")
    (out / "report.md").write_text(md)
    print()
    print(format_table(res["aggregates"], markdown=False))
    print()
    print(f"IQM [95% bootstrap CI] over {episodes} evaluation episodes; "
          f"wall clock {wall / 60:.1f} min")
    print(f"report: {out / 'report.md'}")
    return res
