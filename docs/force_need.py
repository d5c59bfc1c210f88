"""How much of each policy's force its own wrench needs (train.evaluation.force_need): per policy,
the IQM over the evaluation episodes of the mean max normal force it used, of the least max normal
force that applies the same wrench (the minimax distribution, eq. 36-37), and of the share of its
force that cancels among the fingers instead of moving the object; with several runs of a method,
also per method over the episodes of its runs pooled.

    python docs/force_need.py --policy baseline oracle RUN_DIR... [--task T --preset P] [--episodes 32]
        [--split id|ood]

Policies and the configuration as for ``coop-push evaluate`` (a run's own config, each run with its
own memory channels, on the same episodes); runs trained with other reward weights are taken as they
are (no reward enters these figures)."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from baselines.policy import POLICY_NAMES
from train.commands.common import add_study_arguments
from train.commands.evaluate import env_config_for, policy_names
from train.config.seeds import evaluation_seeds
from train.evaluation.force_need import force_need
from train.evaluation.splits import split_options
from train.evaluation.statistics import bootstrap_ci, iqm
from train.learners.frameworks import policy_source
from train.runs.run_dir import evaluation_config, read_run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(ap)
    args = ap.parse_args(argv)
    try:
        cfg = env_config_for(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        opts = split_options(args.split, cfg, seeds)
        names = policy_names(args.policy)
        rows, methods = [], []
        for p, name in zip(args.policy, names, strict=True):
            own = cfg if p in POLICY_NAMES else evaluation_config(read_run(p), cfg)
            print(f"evaluating {name} ...", file=sys.stderr, flush=True)
            eps = force_need(policy_source(p, ignore_reward=True), own, seeds, options=opts)
            rows.append((name, *(np.array([e[k] for e in eps]) for k in
                                 ("mean_max_normal", "mean_needed_normal", "excess"))))
            methods.append(p if p in POLICY_NAMES else read_run(p).label)
    except ValueError as e:
        print(f"force_need.py: error: {e}", file=sys.stderr)
        return 2

    def cell(x: np.ndarray, fmt: str) -> str:
        lo, hi = bootstrap_ci(x)
        return f"{iqm(x):{fmt}} [{lo:{fmt}}, {hi:{fmt}}]"

    print(f"task={cfg.task} preset={cfg.preset} split={args.split} episodes={len(seeds)} (IQM [95% bootstrap CI])")
    print("| policy | mean max F_n used (N) | needed for its wrench (N) | share that cancels |")
    print("| --- | --- | --- | --- |")
    for name, used, needed, excess in rows:
        print(f"| {name} | {cell(used, '.2f')} | {cell(needed, '.2f')} | {cell(excess, '.3f')} |")
    if len(set(methods)) < len(methods):
        print("\nper method (the episodes of its runs pooled):")
        print("| method | runs | mean max F_n used (N) | needed for its wrench (N) | share that cancels |")
        print("| --- | --- | --- | --- | --- |")
        for m in dict.fromkeys(methods):
            mine = [r for r, k in zip(rows, methods, strict=True) if k == m]
            used, needed, excess = (np.concatenate([r[i] for r in mine]) for i in (1, 2, 3))
            print(f"| {m} | {len(mine)} | {cell(used, '.2f')} | {cell(needed, '.2f')} | {cell(excess, '.3f')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
