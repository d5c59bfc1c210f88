"""The plots of a comparison (PNG): learning curves from each run's ``eval_log.csv`` (validation
seeds), against environment steps and against the wall clock since the run's start (evaluations
included), with the baseline's level on the same validation seeds as a line; tracking error over time for
one evaluation episode, one run per method; normal-force profiles (per finger) for that episode; a bar
chart of the metrics (IQM with 95 % interval).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig

__all__ = ["comparison_plots", "TRADEOFF_POINTS", "force_error_axes", "tradeoff_points", "tradeoff_plot"]


def comparison_plots(out: Path, methods: dict[str, list[tuple[str, list, dict]]], agg: dict[str, Any],
                     curves: dict[str, list[tuple[dict, dict]]], baseline: str, cfg: EnvConfig) -> dict[str, str]:
    """Write the comparison's PNG plots into ``out``; returns ``{plot: file name}``. ``methods``:
    name -> ``[(run label, episodes, traces)]``, ``agg``: name -> aggregates, ``curves``: name ->
    ``[(eval_log columns, the baseline's level on that run's validation episodes)]``."""
    import matplotlib  # matplotlib: only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(methods)
    colors = {n: plt.get_cmap("tab10")(i % 10) for i, n in enumerate(names)}
    files = {}
    if curves:
        fig, grid = plt.subplots(2, 3, figsize=(14, 7.2))
        for row, (x_key, x_label, x_scale) in zip(grid, (("env_steps", "environment steps", 1),
                                                          ("wall_clock_s", "wall clock since the run's start (min)",
                                                           1 / 60)), strict=True):
            for ax, (k, lab, s) in zip(row, (("rms_pos_err", "rms position error (cm)", 100),
                                             ("mean_max_normal", "mean max normal force (N)", 1),
                                             ("return", "episode return", 1)), strict=True):
                levels = []
                for name, items in curves.items():
                    for i, (c, base) in enumerate(items):
                        ax.plot(np.asarray(c[x_key]) * x_scale, c[k] * s, color=colors.get(name, "k"), alpha=0.8,
                                label=name if i == 0 else None)
                        levels.append(base[k] * s)
                ax.axhline(float(np.mean(levels)), color="k", ls="--", label=f"{baseline}")
                ax.set_xlabel(x_label)
                if x_key == "env_steps":
                    ax.xaxis.set_major_formatter(_steps_formatter())
                ax.set_ylabel(lab)
                if k == "rms_pos_err":
                    ax.set_yscale("log")
                ax.grid(alpha=0.3)
        axes = grid[0]
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "learning_curves.png", dpi=110)
        plt.close(fig)
        files["learning_curves"] = "learning_curves.png"
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.8))
    for name in names:
        tr = methods[name][0][2]
        t = tr["time"][:, 0]
        style = dict(color="k", ls="--", lw=2, zorder=5) if name == baseline else \
            dict(color=colors[name], lw=1.2)
        axes[0].plot(t, tr["pos_err"][:, 0] * 100, label=name, **style)
        axes[1].plot(t, tr["theta_err"][:, 0], label=name, **style)
    axes[0].set_ylabel("position error (cm)")
    axes[0].set_yscale("log")
    axes[1].set_ylabel("|orientation error| (rad)")
    axes[1].set_yscale("log")
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "tracking.png", dpi=110)
    plt.close(fig)
    files["tracking"] = "tracking.png"
    n = len(names)
    ncol = min(n, 3)
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.0 * nrow), squeeze=False,
                             sharey=True, sharex=True)
    for ax, name in zip(axes.ravel(), names, strict=False):
        tr = methods[name][0][2]
        t = tr["time"][:, 0]
        for i in range(tr["normal_forces"].shape[2]):
            ax.plot(t, tr["normal_forces"][:, 0, i], lw=1, label=f"finger {i}")
        ax.set_title(name, fontsize=9)
        ax.set_xlim(0, cfg.max_cycles * cfg.control_dt)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("normal force (N)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "forces.png", dpi=110)
    plt.close(fig)
    files["forces"] = "forces.png"
    shown = (("rms_pos_err", "rms pos err (cm)", 100), ("rms_theta_err", "rms theta err (rad)", 1),
             ("mean_max_normal", "mean max F_n (N)", 1), ("peak_normal", "peak F_n (N)", 1),
             ("success", "success rate", 1))
    fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 3.6))
    x = np.arange(n)
    for ax, (k, lab, s) in zip(axes, shown, strict=True):
        v = np.array([agg[m][k]["iqm"] for m in names]) * s
        lo = np.array([agg[m][k]["ci_low"] for m in names]) * s
        hi = np.array([agg[m][k]["ci_high"] for m in names]) * s
        ax.bar(x, v, color=[colors[m] for m in names],
               yerr=np.vstack([np.maximum(v - lo, 0), np.maximum(hi - v, 0)]), capsize=3)
        ax.set_xticks(x, names, rotation=45, ha="right", fontsize=8)
        ax.set_title(lab, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out / "metrics.png", dpi=110)
    plt.close(fig)
    files["bars"] = "metrics.png"
    return files


def _steps_formatter():
    from matplotlib.ticker import FuncFormatter  # matplotlib: only for plots

    return FuncFormatter(lambda x, _: f"{x / 1e6:.1f}M" if abs(x) >= 1e6 else f"{x / 1e3:.0f}k")


#: the analytic points of :func:`tradeoff_plot`: the planner (the error bound) and the oracle (the force bound)
TRADEOFF_POINTS = ("baseline", "oracle")


def force_error_axes(ax: Any, oracle_force: float, planner_err_cm: float, force_tolerance: float, title: str) -> None:
    """The axes of a tracking-against-force plot: forces up to ``(1 + force_tolerance)`` x the
    oracle's shaded, the planner's error dotted, log error axis, ``title``, grid and legend."""
    ax.axvspan(0, (1 + force_tolerance) * oracle_force, color="g", alpha=0.06)
    ax.axhline(planner_err_cm, color="k", ls=":", lw=0.8)
    ax.set_xlabel("mean max normal force (N)")
    ax.set_ylabel("RMS position error (cm)")
    ax.set_yscale("log")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def tradeoff_points(reports: list[tuple[str, dict[str, Any]]]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per cell, the points of :func:`tradeoff_plot` from comparison reports (``(label,
    results.json)``; a learned method is shown as ``label: method``, the analytic ones once per
    cell from its first report): ``cell -> name -> {split: {"force", "err", "err_ratio",
    "force_ratio"}}``, a cell being ``TASK/PRESET`` (``TASK`` for a report without a preset), with
    IQMs (force in N, error in cm), ``split`` ``id`` and, where the report has it, ``ood``; the
    ratios are to the planner's error and the oracle's force on that split."""
    if not reports:
        raise ValueError("reports must name at least one comparison report, got none")
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for label, res in reports:
        if not isinstance(res, dict) or "aggregates" not in res or "env_config" not in res:
            raise ValueError(f"report {label!r} must be a comparison's results.json (with 'aggregates' "
                             "and 'env_config')")
        missing = [p for p in TRADEOFF_POINTS if p not in res["aggregates"]]
        if missing:
            raise ValueError(f"report {label!r} lacks the analytic policies {missing} (compare with "
                             "--analytic oracle)")
        splits = {"id": res["aggregates"]}
        if "ood" in res:
            splits["ood"] = res["ood"]["aggregates"]
        cfg = res["env_config"]
        task = out.setdefault(cfg["task"] + (f"/{cfg['preset']}" if cfg.get("preset") else ""), {})
        for name in res["aggregates"]:
            key = name if name in TRADEOFF_POINTS else f"{label}: {name}"
            if name in TRADEOFF_POINTS and name in task:
                continue
            task[key] = {}
            for split, agg in splits.items():
                err, force = 100 * agg[name]["rms_pos_err"]["iqm"], agg[name]["mean_max_normal"]["iqm"]
                task[key][split] = {"err": err, "force": force,
                                    "err_ratio": err / (100 * agg["baseline"]["rms_pos_err"]["iqm"]),
                                    "force_ratio": force / agg["oracle"]["mean_max_normal"]["iqm"]}
    return out


def tradeoff_plot(path: str | Path, reports: list[tuple[str, dict[str, Any]]],
                  force_tolerance: float = 0.1) -> dict[str, dict[str, dict[str, Any]]]:
    """Tracking against force (RMS position error over mean max normal force, the paper's objective,
    eq. 2), one panel per task and preset (three to a row), of the comparison ``reports``
    (:func:`tradeoff_points`): filled markers the preset's friction, hollow the held-out friction,
    joined by a dotted line; shaded the forces within ``force_tolerance`` of the oracle's, dotted
    the planner's error. Returns the points."""
    if not isinstance(force_tolerance, (int, float)) or not 0 <= force_tolerance < 1:
        raise ValueError(f"force_tolerance must be a number in [0, 1), got {force_tolerance!r}")
    points = tradeoff_points(reports)
    import matplotlib  # matplotlib: only for plots

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = min(3, len(points))
    rows = -(-len(points) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 4.6 * rows), squeeze=False)
    for ax in axes.flat[len(points):]:
        ax.set_visible(False)
    for ax, (task, by_name) in zip(axes.flat, points.items()):
        cmap = plt.get_cmap("tab10" if len(by_name) <= 10 else "tab20")  # one color per method of a panel
        for i, (name, splits) in enumerate(by_name.items()):
            color = "k" if name in TRADEOFF_POINTS else cmap(i % cmap.N)
            marker = {"baseline": "s", "oracle": "*"}.get(name, "o")
            ax.plot(splits["id"]["force"], splits["id"]["err"], marker, color=color, ms=8, label=name)
            if "ood" in splits:
                ax.plot(splits["ood"]["force"], splits["ood"]["err"], marker, color=color, ms=8, mfc="none")
                ax.plot([splits["id"]["force"], splits["ood"]["force"]],
                        [splits["id"]["err"], splits["ood"]["err"]], ":", color=color, lw=0.8)
        force_error_axes(ax, by_name["oracle"]["id"]["force"], by_name["baseline"]["id"]["err"], force_tolerance,
                         f"{task} (filled: training friction, hollow: held-out;\nshaded: within "
                         f"{100 * force_tolerance:.0f} % of the oracle's force)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return points
