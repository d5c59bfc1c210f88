"""Tracking against force of comparison reports: the plot and the table of ratios.

    python docs/results_long_plot.py --out docs/results/long-tradeoff.png \
        runs/results-long/circle-pressure/report runs/results-long/probes/shared-f0.5-mem/report

Each positional argument is a ``coop-push compare --analytic oracle`` output directory (its
``results.json``), optionally as ``LABEL=DIR``; the default label is the name of the directory above
the report. Writes the plot (``train.reports.plots.tradeoff_plot``) and prints a Markdown table:
per task and method the IQM RMS position error / the planner's and mean max normal force / the
oracle's, on the preset's friction and on held-out friction.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from train.reports.plots import TRADEOFF_POINTS, tradeoff_plot


def read_reports(items: list[str]) -> list[tuple[str, dict]]:
    """``(label, results.json)`` of each ``[LABEL=]DIR``."""
    out = []
    for item in items:
        label, sep, d = item.partition("=")
        path = Path(d if sep else item)
        if not (path / "results.json").is_file():
            raise ValueError(f"report {item!r}: expected a comparison output directory with results.json")
        out.append((label if sep else path.parent.name, json.loads((path / "results.json").read_text())))
    return out


def table(points: dict[str, dict[str, dict]]) -> str:
    """The Markdown table of :func:`train.reports.plots.tradeoff_points`' ratios."""
    lines = ["| task | method | rms pos err / planner's | mean max F_n / oracle's "
             "| held-out: err / planner's | held-out: F_n / oracle's |", "| --- | --- | --- | --- | --- | --- |"]
    for task, by_name in points.items():
        for name, s in by_name.items():
            if name in TRADEOFF_POINTS:
                continue
            ood = s.get("ood")
            lines.append(f"| `{task}` | {name} | {s['id']['err_ratio']:.2f}x | {s['id']['force_ratio']:.2f}x | "
                         + (f"{ood['err_ratio']:.2f}x | {ood['force_ratio']:.2f}x |" if ood else " | |"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+", help="comparison output directories, [LABEL=]DIR")
    p.add_argument("--out", required=True, help="the PNG to write")
    p.add_argument("--force-tolerance", type=float, default=0.1,
                   help="shade forces up to (1 + this) x the oracle's (default 0.1)")
    args = p.parse_args(argv)
    try:
        points = tradeoff_plot(args.out, read_reports(args.reports), args.force_tolerance)
    except ValueError as e:
        p.error(str(e))
    print(table(points))


if __name__ == "__main__":
    main()
