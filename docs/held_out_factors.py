"""Which part of the held-out friction each policy loses on: the ``ood`` split's overrides
(``train.evaluation.splits.ood_options``) applied one at a time on the same episodes, each other
draw as in training. Per policy and factor, the IQM over its episodes of the rms position error,
the mean max normal force and the final position and heading errors, and the success rate; a
factor with several intervals (``mu``: below and above the training range) is reported per
interval, on the episodes that drew it (even and odd episodes for ``mu``). ``id`` is the preset's
own draws, ``ood`` all overrides together (the ``ood`` split).

    python docs/held_out_factors.py --policy baseline oracle RUN_DIR... [--task T --preset P]
        [--episodes 32]

Policies and the configuration as for ``coop-push evaluate`` (a run's own config, each run with its
own memory channels; no reward enters these figures)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import numpy as np

from coop_env.config import EnvConfig
from coop_env.presets import PRESET_REGISTRY
from train.commands.common import add_study_arguments
from train.commands.evaluate import study_policies
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.splits import ood_options
from train.evaluation.statistics import iqm

#: override keys that go with another's (the pressure ramp holds the offset centre)
COMPANIONS = {"pressure_centre": ("pressure_coef",)}
#: per-episode columns: (metric, header, scale, format)
COLUMNS = (("rms_pos_err", "rms pos err (cm)", 100.0, ".3f"), ("mean_max_normal", "mean max F_n (N)", 1.0, ".2f"),
           ("final_pos_err", "final pos err (cm)", 100.0, ".3f"),
           ("final_theta_err", "final heading err (deg)", 180.0 / math.pi, ".2f"))


def held_out_factors(cfg: EnvConfig, seeds: list[int]) -> list[tuple[str, dict[str, np.ndarray] | None, np.ndarray]]:
    """The factors of ``cfg.preset``'s held-out split on episodes ``seeds``: ``(name, reset options,
    mask of the episodes it is reported on)``, ``id`` first and ``ood`` (all overrides) last."""
    full = ood_options(cfg, seeds)
    ranges = PRESET_REGISTRY[cfg.preset].held_out()
    every = np.ones(len(seeds), dtype=bool)
    out: list[tuple[str, dict[str, np.ndarray] | None, np.ndarray]] = [("id", None, every)]
    for key, intervals in ranges.items():
        opts = {k: full[k] for k in (key, *COMPANIONS.get(key, ()))}
        if key == "mu" and len(intervals) > 1:  # ood_options alternates mu's intervals by episode
            k = np.arange(len(seeds))
            out += [(f"{key} in [{lo:g}, {hi:g}]", opts, k % len(intervals) == j)
                    for j, (lo, hi) in enumerate(intervals)]
        elif key == "pressure_centre":
            out.append((f"{key} {intervals[0][0]:g}-{intervals[0][1]:g} radii", opts, every))
        else:
            out.append((f"{key} in " + " or ".join(f"[{lo:g}, {hi:g}]" for lo, hi in intervals), opts, every))
    out.append(("ood (all)", full, every))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(ap, split=False)
    args = ap.parse_args(argv)
    try:
        cfg, jobs = study_policies(args.policy, args)
        seeds = evaluation_seeds(args.seed, args.episodes)
        factors = held_out_factors(cfg, seeds)
        results: dict[tuple[str, str], dict[str, Any]] = {}
        for name, _, src, own in jobs:
            print(f"evaluating {name} ...", file=sys.stderr, flush=True)
            runs: dict[int, list[dict[str, Any]]] = {}
            for factor, opts, mask in factors:
                key = id(opts)
                if key not in runs:
                    runs[key] = evaluate_policy_on_seeds(src, own, seeds, traces=False, options=opts)["episodes"]
                results[(name, factor)] = {"episodes": [e for e, m in zip(runs[key], mask, strict=True) if m]}
    except ValueError as e:
        print(f"held_out_factors.py: error: {e}", file=sys.stderr)
        return 2

    heads = " | ".join(h for _, h, _, _ in COLUMNS)
    print(f"task={cfg.task} preset={cfg.preset} episodes={len(seeds)} (IQM over the factor's episodes; "
          "success: their share)")
    for factor, _, mask in factors:
        print(f"\n{factor} ({int(mask.sum())} episodes)")
        print(f"| policy | {heads} | success |")
        print("| --- " * (len(COLUMNS) + 2) + "|")
        for name, _, _, _ in jobs:
            eps = results[(name, factor)]["episodes"]
            cells = [f"{iqm(np.array([e[m] for e in eps]) * s):{f}}" for m, _, s, f in COLUMNS]
            print(f"| {name} | " + " | ".join(cells) + f" | {np.mean([e['success'] for e in eps]):.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
