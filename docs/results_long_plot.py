"""Tracking against force of comparison reports: the plot and the table of ratios.

    python docs/results_long_plot.py --out docs/results/long-tradeoff.png \
        runs/results-long/circle-pressure/report runs/results-long/probes/shared-f0.5-mem/report

Each positional argument is a ``coop-push compare --analytic oracle`` output directory (its
``results.json``), optionally as ``LABEL=DIR``; the default label is the name of the directory above
the report. Writes the plot (``train.reports.plots.tradeoff_plot``) and prints a Markdown table:
per task and method the IQM RMS position error / the planner's and mean max normal force / the
oracle's, on the preset's friction and on held-out friction. With ``--per-run``, a table per
report of each learned run's ratios (from the report's ``episodes.csv``) and its held-out success.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from train.evaluation.statistics import iqm
from train.reports.plots import TRADEOFF_POINTS, tradeoff_plot


def report_dir(item: str) -> Path:
    """The directory of a ``[LABEL=]DIR`` argument."""
    label, sep, d = item.partition("=")
    return Path(d if sep else item)


def read_reports(items: list[str]) -> list[tuple[str, dict]]:
    """``(label, results.json)`` of each ``[LABEL=]DIR``."""
    out = []
    for item in items:
        label, sep, _ = item.partition("=")
        path = report_dir(item)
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


def per_run_table(report: str) -> str:
    """The Markdown table of each learned run of ``report`` (a ``[LABEL=]DIR`` comparison output
    directory): the IQM over its episodes of the RMS position error / the planner's and of the mean
    max normal force / the oracle's (on the preset's friction, the analytic IQMs over their own
    episodes) and its success rate on held-out friction where the report has that split."""
    path = report_dir(report) / "episodes.csv"
    if not path.is_file():
        raise ValueError(f"report {report!r}: expected a comparison output directory with episodes.csv")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))

    def column(key: str, split: str, **match: str) -> np.ndarray:
        return np.array([float(r[key]) for r in rows
                         if r["split"] == split and all(r[k] == v for k, v in match.items())])

    ref = {}
    for name, key in zip(TRADEOFF_POINTS, ("rms_pos_err", "mean_max_normal")):
        x = column(key, "id", method=name)
        if not x.size:
            raise ValueError(f"report {report!r} lacks the analytic policy {name!r} (compare with --analytic oracle)")
        ref[key] = iqm(x)
    lines = ["| method | run | rms pos err / planner's | mean max F_n / oracle's | held-out success |",
             "| --- | --- | --- | --- | --- |"]
    runs = {(r["method"], r["run"]): None for r in rows if r["method"] not in TRADEOFF_POINTS}
    for method, run in runs:
        err, force = (iqm(column(k, "id", method=method, run=run)) / ref[k] for k in ref)
        ood = column("success", "ood", method=method, run=run)
        lines.append(f"| {method} | {Path(run).name} | {err:.2f}x | {force:.2f}x | "
                     + (f"{ood.mean():.2f} |" if ood.size else " |"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("reports", nargs="+", help="comparison output directories, [LABEL=]DIR")
    p.add_argument("--out", required=True, help="the PNG to write")
    p.add_argument("--force-tolerance", type=float, default=0.1,
                   help="shade forces up to (1 + this) x the oracle's (default 0.1)")
    p.add_argument("--per-run", action="store_true",
                   help="also print each report's per-run ratios and held-out success (its episodes.csv)")
    args = p.parse_args(argv)
    try:
        points = tradeoff_plot(args.out, read_reports(args.reports), args.force_tolerance)
        per_run = [per_run_table(r) for r in args.reports] if args.per_run else []
    except ValueError as e:
        p.error(str(e))
    print(table(points))
    for report, t in zip(args.reports, per_run):
        print(f"\n{report}:\n\n{t}")


if __name__ == "__main__":
    main()
