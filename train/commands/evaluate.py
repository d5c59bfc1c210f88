"""``coop-push evaluate``: analytic policies and run directories on the fixed evaluation seeds, one
protocol for all (:mod:`train.evaluation.protocol`), on the ``id`` or held-out (``ood``) split or both
with the generalisation gap."""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from baselines.policy import POLICY_NAMES
from coop_env import EnvConfig
from coop_env.config import add_env_arguments, env_config_from_args
from train.commands.common import add_evaluation_arguments
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import METRICS, evaluate_policy_on_seeds
from train.evaluation.splits import split_options
from train.evaluation.statistics import aggregate, generalisation_gap
from train.learners.frameworks import policy_source
from train.reports.tables import format_gap_table, format_table
from train.runs.run_dir import evaluation_config, read_run

__all__ = ["add_arguments", "run", "policy_names", "env_config_for", "study_policies"]


def write_csv(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """The per-episode rows as a CSV file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", nargs="+", default=["baseline"],
                        help="baseline, pd-lp, oracle, qp, a training run directory or a BenchMARL "
                             "experiment folder (several allowed)")
    add_evaluation_arguments(parser)
    add_env_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--csv", default=None, metavar="FILE", help="write per-episode metrics")


def policy_names(policies: list[str]) -> list[str]:
    """Each policy's name in the tables: an analytic policy's own, a run directory's last path
    component with as many parent components as tell it apart from the others (``runs/a/s0`` and
    ``runs/b/s0``: ``a/s0``, ``b/s0``); ``ValueError`` for a policy given twice."""
    parts = [(p,) if p in POLICY_NAMES else Path(p).resolve().parts for p in policies]
    seen: dict[tuple[str, ...], str] = {}
    for p, key in zip(policies, parts, strict=True):
        if key in seen:
            raise ValueError(f"policy {p!r} is given twice (as {seen[key]!r} and {p!r})")
        seen[key] = p
    depth = [1] * len(policies)
    while True:
        names = ["/".join(key[-d:]) for key, d in zip(parts, depth, strict=True)]
        clash = [i for i, n in enumerate(names) if names.count(n) > 1]
        if not clash:
            return names
        for i in clash:
            depth[i] += 1


def env_config_for(policies: list[str], args: argparse.Namespace) -> EnvConfig:
    """The env config: the defaults changed by the env flags given; when a run directory is
    evaluated, that run's own config with only the flags given changed."""
    runs = [p for p in policies if p not in POLICY_NAMES]
    base = dict(read_run(runs[0]).meta["env_config"]) if runs else None
    return env_config_from_args(args, base=base)


def study_policies(policies: list[str],
                   args: argparse.Namespace) -> tuple[EnvConfig, list[tuple[str, str, Any, EnvConfig]]]:
    """The env config (:func:`env_config_for`) and, per policy, ``(name in the tables, method,
    policy source, its own env config)``: a run's label and its own config with the flags given
    (reward weights ignored), an analytic policy's name and ``cfg``; for the ``docs/`` studies."""
    cfg = env_config_for(policies, args)
    jobs = []
    for p, name in zip(policies, policy_names(policies), strict=True):
        if p in POLICY_NAMES:
            jobs.append((name, p, p, cfg))
        else:
            run_ = read_run(p)
            jobs.append((name, run_.label, policy_source(p, ignore_reward=True), evaluation_config(run_, cfg)))
    return cfg, jobs


def run(args: argparse.Namespace) -> int:
    splits = ("id", "ood") if args.split == "both" else (args.split,)
    try:
        cfg = env_config_for(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        by_split: dict[str, dict[str, Any]] = {sp: {} for sp in splits}
        rows = []
        names = policy_names(args.policy)
        own = [cfg if p in POLICY_NAMES else evaluation_config(read_run(p), cfg) for p in args.policy]
        for sp in splits:
            opts = split_options(sp, cfg, seeds)
            for p, name, p_cfg in zip(args.policy, names, own, strict=True):
                print(f"evaluating {name} on {len(seeds)} episodes ({sp} split) ...", file=sys.stderr,
                      flush=True)
                policy = policy_source(p, ignore_reward=args.allow_reward_difference)
                eps = evaluate_policy_on_seeds(policy, p_cfg, seeds, traces=False,
                                               options=opts)["episodes"]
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
        keys = METRICS
        print("per episode:")
        print("  ".join(["policy", "split", "seed"] + list(keys)))
        for r in rows:
            print("  ".join([str(r["policy"]), r["split"], str(r.get("seed", ""))]
                            + [f"{float(r[k]):.4g}" for k in keys]))
    return 0
