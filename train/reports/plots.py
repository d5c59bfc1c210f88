"""The plots of a comparison (PNG): learning curves from each run's ``eval_log.csv`` (validation
seeds) with the baseline's level on the same validation seeds as a line; tracking error over time for
one evaluation episode, one run per method; normal-force profiles (per finger) for that episode; a bar
chart of the metrics (IQM with 95 % interval).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig

__all__ = ["comparison_plots"]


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
        fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
        for ax, (k, lab, s) in zip(axes, (("rms_pos_err", "rms position error (cm)", 100),
                                          ("mean_max_normal", "mean max normal force (N)", 1),
                                          ("return", "episode return", 1)), strict=True):
            levels = []
            for name, items in curves.items():
                for i, (c, base) in enumerate(items):
                    ax.plot(c["env_steps"], c[k] * s, color=colors.get(name, "k"), alpha=0.8,
                            label=name if i == 0 else None)
                    levels.append(base[k] * s)
            ax.axhline(float(np.mean(levels)), color="k", ls="--", label=f"{baseline}")
            ax.set_xlabel("environment steps")
            ax.xaxis.set_major_formatter(_steps_formatter())
            ax.set_ylabel(lab)
            if k == "rms_pos_err":
                ax.set_yscale("log")
            ax.grid(alpha=0.3)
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
