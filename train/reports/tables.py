"""The tables of evaluations and comparisons: text for the terminal, markdown for reports.

:func:`format_table` and :func:`format_gap_table` show aggregates per policy (``coop-push evaluate``,
``coop-push demo``); :func:`results_table`, :func:`poi_table` and :func:`report_markdown` make a
comparison's ``report.md`` (``coop-push compare``).
"""

from __future__ import annotations

from typing import Any

from train.evaluation.splits import describe_held_out

__all__ = ["POI_METRICS", "format_table", "format_gap_table", "results_table", "poi_table", "report_markdown"]

#: the metrics whose probability of improvement over the baseline a comparison reports
POI_METRICS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal", "return")

def _render(head: list[str], rows: list[list[str]], markdown: bool) -> str:
    """A markdown table, or aligned text columns."""
    if markdown:
        return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                         + ["| " + " | ".join(r) + " |" for r in rows])
    w = [max(len(str(r[i])) for r in [head] + rows) for i in range(len(head))]
    return "\n".join("  ".join(str(c).ljust(w[i]) for i, c in enumerate(r)) for r in [head] + rows)


_SHOW = (("rms_pos_err", "rms pos err (cm)", 100.0), ("rms_theta_err", "rms theta err (rad)", 1.0),
         ("mean_max_normal", "mean max F_n (N)", 1.0), ("peak_normal", "peak F_n (N)", 1.0),
         ("final_pos_err", "final pos err (cm)", 100.0), ("success", "success", 1.0),
         ("return", "return", 1.0))


def format_table(results: dict[str, dict[str, dict[str, float]]], markdown: bool = True) -> str:
    """A table, one row per method: IQM [95 % CI] of each metric (success: mean)."""
    head = ["method"] + [h for _, h, _ in _SHOW]
    rows = []
    for name, agg in results.items():
        row = [name]
        for m, _, s in _SHOW:
            a = agg[m]
            if m == "success":
                row.append(f"{a['mean']:.2f}")
            else:
                prec = 1 if m == "return" else 2 if s != 1.0 or m.endswith("normal") else 3
                row.append(f"{a['iqm'] * s:.{prec}f} [{a['ci_low'] * s:.{prec}f}, "
                           f"{a['ci_high'] * s:.{prec}f}]")
        rows.append(row)
    return _render(head, rows, markdown)


_GAP_SHOW = (("rms_pos_err", "rms pos err (cm)", 100.0, 2), ("rms_theta_err", "rms theta err (rad)", 1.0, 3),
             ("mean_max_normal", "mean max F_n (N)", 1.0, 2), ("success", "success", 1.0, 2),
             ("return", "return", 1.0, 1))


def format_gap_table(gaps: dict[str, dict[str, dict[str, float]]], markdown: bool = True) -> str:
    """One row per method: ``id -> ood (gap)`` of the main metrics
    (:func:`train.evaluation.statistics.generalisation_gap`)."""
    head = ["method"] + [h for _, h, _, _ in _GAP_SHOW]
    rows = [[name] + [f"{g[m]['id'] * s:.{p}f} -> {g[m]['ood'] * s:.{p}f} ({g[m]['gap'] * s:+.{p}f})"
                      for m, _, s, p in _GAP_SHOW] for name, g in gaps.items()]
    return _render(head, rows, markdown)


def results_table(results: dict[str, Any]) -> str:
    """Markdown table of IQM [95 % CI] per method (success: mean over runs and episodes)."""
    agg = results["aggregates"]
    table = format_table(agg, markdown=True).splitlines()
    n = results["n_runs"]
    head = table[0].replace("| method |", "| method | runs |", 1)
    sep = table[1] + "---|"
    rows = [r.replace(f"| {name} |", f"| {name} | {n[name]} |", 1) for r, name in
            zip(table[2:], agg, strict=True)]
    return "\n".join([head, sep, *rows])


def poi_table(results: dict[str, Any]) -> str:
    """Markdown table of the probability of improvement over the baseline per method (``""``
    without learned methods)."""
    poi = results["probability_of_improvement"]
    if not poi:
        return ""
    head = "| method | " + " | ".join(f"P(better {m})" for m in POI_METRICS) + " |"
    lines = [head, "|" + "---|" * (len(POI_METRICS) + 1)]
    for name, d in poi.items():
        lines.append(f"| {name} | " + " | ".join(
            f"{d[m][0]:.2f} [{d[m][1]:.2f}, {d[m][2]:.2f}]" for m in POI_METRICS) + " |")
    return "\n".join(lines)


def report_markdown(results: dict[str, Any], plots: dict[str, str], title: str,
                    notes: str = "") -> str:
    """``report.md`` of a comparison: the set-up, the tables, the runs and the plots."""
    cfg = results["env_config"]
    lines = [f"# {title}", "",
             f"Task `{cfg['task']}`, preset `{cfg['preset']}`, f_max {cfg['f_max']} N, "
             f"{cfg['max_cycles']} steps of {cfg['control_dt']} s; {len(results['seeds'])} "
             f"evaluation episodes (seeds {results['seeds'][0]}...{results['seeds'][-1]}), "
             "deterministic actions, the same episodes for every method.", ""]
    if notes:
        lines += [notes, ""]
    lines += ["## Results", "",
              "IQM over (training runs x evaluation episodes) with 95 % stratified bootstrap "
              "intervals; success is the mean rate (final error < 1 cm and < 0.05 rad).", "",
              results_table(results), ""]
    pt = poi_table(results)
    if pt:
        lines += [f"Probability of improvement over `{results['baseline']}` (rliable's "
                  "definition; lower is better for errors and forces, higher for return; "
                  "0.5 = no difference):", "", pt, ""]
    if "ood" in results:
        o = results["ood"]
        lines += ["## Held-out friction (OOD split)", "",
                  "The same episodes with their hidden friction replaced by values outside every "
                  f"training draw (`train/evaluation/splits.py`, `ood_options`: the held-out ranges of preset "
                  f"`{cfg['preset']}`, {describe_held_out(cfg['preset'])}).", "",
                  results_table({"aggregates": o["aggregates"], "n_runs": o["n_runs"]}), "",
                  "Generalisation gap per method, `id -> ood (ood - id)` (IQM; success: mean):", "",
                  format_gap_table(o["generalisation_gap"]), ""]
    elif results.get("split") == "ood":
        lines += ["All results above are on the held-out friction split (`--split ood`).", ""]
    if results["runs"]:
        lines += ["## Runs", "", "| run | method | seed | env steps | wall clock (s) |",
                  "|---|---|---|---|---|"]
        for r in results["runs"]:
            w = r["wall_clock_s"]
            lines.append(f"| `{r['run']}` | {r['method']} | {r['seed']} | {r['timesteps_done']} | "
                         f"{'' if w is None else f'{w:.0f}'} |")
        lines.append("")
    lines += ["`marl_eval.json` beside this report holds the same runs in marl-eval's layout "
              "(metrics higher-is-better; errors and forces negated as `neg_*`).", "", "## Plots", ""]
    for key, cap in (("learning_curves", "Learning curves (validation seeds; dashed: baseline)"),
                     ("tracking", "Tracking error over time, evaluation episode 0"),
                     ("forces", "Normal forces per finger, evaluation episode 0"),
                     ("bars", "Metrics: IQM with 95 % intervals")):
        if key in plots:
            lines += [f"![{cap}]({plots[key]})", "", f"*{cap}.*", ""]
    return "\n".join(lines)
