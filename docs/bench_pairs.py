"""Median [min, max] and paired ratios of interleaved ``coop-push bench --peers --json`` runs.

    python docs/bench_pairs.py --before docs/bench/2026-12-18-amd-peers-before-*.json \
        --after docs/bench/2026-12-18-amd-peers-after-*.json

The i-th file of ``--before`` is paired with the i-th of ``--after`` (files sorted by name), as
they were run one after the other; prints a Markdown table.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

#: (row label, where in the bench's JSON)
FIGURES = (
    ("parallel_env step (steps/s)", ("ours", "parallel_env", "per_s")),
    ("core B=4096 with resets (env-steps/s)", ("ours", "core", "per_s")),
    ("core B=4096 step calls only", ("ours", "core_step_only", "per_s")),
    ("vector env B=4096", ("ours", "vector_env", "per_s")),
    ("VMAS transport B=4096", ("peers", "vmas_transport", "per_s")),
    ("MPE2 simple_spread", ("peers", "mpe2_simple_spread", "per_s")),
    ("core / VMAS", ("ratios", "core_vs_vmas")),
    ("core step calls / VMAS", ("ratios", "core_step_only_vs_vmas")),
    ("vector env / VMAS", ("ratios", "vector_env_vs_vmas")),
    ("parallel_env / MPE2", ("ratios", "parallel_env_vs_mpe2")),
)


def _get(run: dict, path: tuple[str, ...]) -> float:
    for key in path:
        run = run[key]
    return float(run)


def _fmt(x: float) -> str:
    return f"{x / 1e6:.2f}M" if x >= 1e6 else f"{x / 1e3:.1f}k" if x >= 1e3 else f"{x:.2f}"


def spread(xs: list[float]) -> str:
    """``median [min, max]`` of ``xs``."""
    return f"{_fmt(statistics.median(xs))} [{_fmt(min(xs))}, {_fmt(max(xs))}]"


def table(before: list[dict], after: list[dict]) -> str:
    """The Markdown table: each figure before, after and paired after/before."""
    if len(before) != len(after) or not before:
        raise ValueError(f"--before and --after need as many runs, got {len(before)} and {len(after)}")
    lines = ["| figure | before: median [min, max] | after: median [min, max] | paired after/before |",
             "| --- | --- | --- | --- |"]
    for label, path in FIGURES:
        b, a = [_get(r, path) for r in before], [_get(r, path) for r in after]
        lines.append(f"| {label} | {spread(b)} | {spread(a)} | {spread([y / x for x, y in zip(b, a)])} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--before", nargs="+", type=Path, required=True)
    p.add_argument("--after", nargs="+", type=Path, required=True)
    a = p.parse_args()
    load = [[json.loads(f.read_text()) for f in sorted(files)] for files in (a.before, a.after)]
    print(table(*load))


if __name__ == "__main__":
    main()
