"""``coop-push compare``: learned runs against the baseline on the same evaluation seeds.

Runs (directories written by :mod:`train.ppo`) are grouped into methods by their training
config (``mode`` and ``residual``); the runs of a method are its training seeds. Every run and
every analytic policy is evaluated by :func:`train.evaluate.evaluate_policy_on_seeds` on the same
episodes (:func:`train.evaluate.evaluation_seeds`).

Statistics (after rliable, Agarwal et al. 2021, "Deep RL at the edge of the statistical
precipice"; implemented here with numpy, rliable itself fails to import with pandas 3):

- scores of a method form a matrix ``(runs, episodes)``; the evaluation episodes play the role of
  rliable's tasks (the same episodes for every method);
- interquartile mean (IQM) over all entries of the matrix;
- 95 % stratified bootstrap interval: each replicate resamples, for every episode column, the
  runs with replacement (rliable's stratified bootstrap) and resamples the episode columns with
  replacement too, so the interval covers both training-seed and evaluation-episode variability
  (for a single deterministic policy it reduces to the episode bootstrap);
- probability of improvement ``P(X better than Y)``: for each episode the fraction of run pairs
  (one run of X, one of Y) where X is better (ties count 1/2), averaged over episodes (rliable's
  ``probability_of_improvement``); "better" is lower for errors and forces, higher for success
  and return; interval from the same bootstrap.

Files: ``report.md``, ``results.json`` (aggregates), ``episodes.csv`` (per-episode metrics) and
``marl_eval.json``, the layout of marl-eval (Gorsane et al. 2022, the standardised cooperative-MARL
protocol; :func:`marl_eval_layout`): env ``coop-push``, task ``TASK-PRESET``, one entry per method and
training seed, the learning curve as ``step_k`` entries and the evaluation episodes as
``absolute_metrics``, every metric higher-is-better (errors and forces negated, ``neg_*``).

Plots (PNG): learning curves from each run's ``eval_log.csv`` (validation seeds) with the
baseline's level on the same validation seeds as a line; tracking error over time for one
evaluation episode, one run per method; normal-force profiles (per finger) for that episode;
a bar chart of the metrics (IQM with 95 % interval).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig, make_config
from train.evaluation.protocol import (
    ANALYTIC,
    HIGHER_IS_BETTER,
    METRICS,
    SPLITS,
    evaluate_policy_on_seeds,
    evaluation_seeds,
    generalisation_gap,
    iqm,
    ood_options,
    split_options,
)

__all__ = ["stratified_bootstrap", "probability_of_improvement", "method_name", "compare",
           "add_arguments", "run", "aggregate_matrix", "marl_eval_layout", "marl_eval_runs",
           "marl_eval_task", "MARL_EVAL_METRICS"]

POI_METRICS = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "peak_normal", "return")


def method_name(meta: dict[str, Any]) -> str:
    """``ppo-MODE[+wrench][+residual][+forceW]`` for SB3 runs, ``rllib-MODE[...]`` for RLlib runs (the
    force suffix for a non-default force weight)."""
    from coop_env.config import DEFAULT_REWARD_WEIGHTS

    tc = meta["training"]
    learner = "rllib" if tc.get("framework") == "rllib" else "ppo"
    name = (f"{learner}-{tc['mode']}" + ("+wrench" if tc.get("action") == "wrench" else "")
            + ("+residual" if tc.get("residual") else ""))
    fw = (meta["env_config"].get("reward_weights") or {}).get("force",
                                                              DEFAULT_REWARD_WEIGHTS["force"])
    if fw != DEFAULT_REWARD_WEIGHTS["force"]:
        name += f"+force{fw:g}"
    return name


def _resample(rng: np.random.Generator, n_runs: int, n_eps: int) -> tuple[np.ndarray, np.ndarray]:
    """One replicate: run indices per episode column (n_runs, n_eps) and episode columns (n_eps,)."""
    cols = rng.integers(0, n_eps, size=n_eps)
    runs = rng.integers(0, n_runs, size=(n_runs, n_eps))
    return runs, cols


def stratified_bootstrap(scores: np.ndarray, stat=lambda x: float(iqm(x.ravel())),
                         n_boot: int = 2000, alpha: float = 0.05,
                         seed: int = 0) -> tuple[float, float, float]:
    """``(statistic, low, high)`` of ``stat`` on a ``(runs, episodes)`` score matrix with the
    stratified (runs within each episode) and episode bootstrap of the module docstring."""
    s = np.asarray(scores, float)
    if s.ndim != 2:
        raise ValueError(f"scores must be (runs, episodes), got shape {s.shape}")
    point = stat(s)
    if n_boot < 1 or s.size < 2:
        return point, point, point
    rng = np.random.default_rng(seed)
    R, E = s.shape
    reps = np.empty(n_boot)
    for b in range(n_boot):
        runs, cols = _resample(rng, R, E)
        reps[b] = stat(s[runs, np.arange(E)[None, :]][:, cols])
    return point, float(np.quantile(reps, alpha / 2)), float(np.quantile(reps, 1 - alpha / 2))


def _poi(x: np.ndarray, y: np.ndarray, higher_better: bool) -> float:
    """rliable's probability of improvement of X over Y for (runs, episodes) matrices."""
    if not higher_better:
        x, y = -x, -y
    gt = (x[:, None, :] > y[None, :, :]).mean(axis=(0, 1))
    eq = (x[:, None, :] == y[None, :, :]).mean(axis=(0, 1))
    return float((gt + 0.5 * eq).mean())


def probability_of_improvement(x: np.ndarray, y: np.ndarray, higher_better: bool,
                               n_boot: int = 2000, alpha: float = 0.05,
                               seed: int = 0) -> tuple[float, float, float]:
    """``P(X better than Y)`` with a 95 % bootstrap interval (module docstring); ``x`` and ``y``
    are ``(runs, episodes)`` on the same episodes."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.shape[1] != y.shape[1]:
        raise ValueError("x and y must be scored on the same episodes")
    point = _poi(x, y, higher_better)
    if n_boot < 1:
        return point, point, point
    rng = np.random.default_rng(seed)
    E = x.shape[1]
    reps = np.empty(n_boot)
    ar = np.arange(E)[None, :]
    for b in range(n_boot):
        cols = rng.integers(0, E, size=E)
        rx = rng.integers(0, x.shape[0], size=(x.shape[0], E))
        ry = rng.integers(0, y.shape[0], size=(y.shape[0], E))
        reps[b] = _poi(x[rx, ar][:, cols], y[ry, ar][:, cols], higher_better)
    return point, float(np.quantile(reps, alpha / 2)), float(np.quantile(reps, 1 - alpha / 2))


def aggregate_matrix(scores: dict[str, np.ndarray], n_boot: int = 2000) -> dict[str, dict]:
    """Per metric: ``iqm``, ``ci_low``, ``ci_high`` (stratified bootstrap) and ``mean``."""
    out = {}
    for m, s in scores.items():
        stat = (lambda x: float(x.mean())) if m == "success" else (lambda x: float(iqm(x.ravel())))
        p, lo, hi = stratified_bootstrap(s, stat=stat, n_boot=n_boot)
        out[m] = {"iqm": p, "ci_low": lo, "ci_high": hi, "mean": float(np.mean(s))}
    return out


def _load_eval_log(run: Path) -> dict[str, np.ndarray] | None:
    p = run / "eval_log.csv"
    if not p.is_file():
        return None
    with open(p) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    # a resumed run may repeat steps: keep the last row per step
    by_step = {int(r["env_steps"]): r for r in rows}
    steps = sorted(by_step)
    return {k: np.array([float(by_step[s][k]) for s in steps]) for k in rows[0]}


#: our metric -> (its marl-eval name, sign making it higher-is-better)
MARL_EVAL_METRICS: dict[str, tuple[str, float]] = {
    "return": ("return", 1.0), "success": ("success_rate", 1.0),
    "rms_pos_err": ("neg_rms_pos_err_m", -1.0), "rms_theta_err": ("neg_rms_theta_err_rad", -1.0),
    "mean_max_normal": ("neg_mean_max_normal_n", -1.0), "peak_normal": ("neg_peak_normal_n", -1.0),
    "final_pos_err": ("neg_final_pos_err_m", -1.0), "final_theta_err": ("neg_final_theta_err_rad", -1.0),
}
MARL_EVAL_ENV = "coop-push"


def marl_eval_task(config: EnvConfig, split: str = "id") -> str:
    """The marl-eval task name of a configuration: ``TASK-PRESET`` (e.g. ``circle-pressure``),
    ``TASK-PRESET-ood`` for the held-out friction split."""
    return f"{config.task}-{config.preset}" + ("-ood" if split == "ood" else "")


def _marl_metrics(values: dict[str, Any]) -> dict[str, list[float]]:
    """``{metric: value or list}`` in our names -> marl-eval names, signs applied, as lists."""
    out = {}
    for m, (name, sign) in MARL_EVAL_METRICS.items():
        v = values[m]
        out[name] = [sign * float(x) for x in (v if isinstance(v, (list, tuple, np.ndarray)) else [v])]
    return out


def marl_eval_runs(learned: list[tuple[str, dict, dict | None, list[dict]]],
                   analytic: dict[str, list[dict]], level: Any) -> list[dict[str, Any]]:
    """The runs of the marl-eval file: ``learned`` = ``(method, config.json, eval_log columns or
    None, test episodes)`` per run, ``analytic`` = test episodes per analytic policy, ``level(name,
    (seed, eval_episodes))`` = an analytic policy's mean metrics on a run's validation seeds.

    marl-eval needs the same runs and logging steps for every algorithm of a task: every run keeps
    the first ``K`` evaluations of its ``eval_log.csv`` (``K`` = the fewest of any run; ``step_count``
    = environment steps, metric = the validation mean, ``elapsed_time`` = wall clock); an analytic
    policy (no training) appears once per training seed (``seed_S``) with its level on that seed's
    validation episodes at the same step counts; without any evaluation log a single ``step_0`` holds
    the test episodes. ``absolute_metrics``: the per-episode values on the evaluation seeds."""
    counts = [len(c["env_steps"]) for _, _, c, _ in learned if c is not None]
    K = min(counts) if counts and len(counts) == len(learned) else 0
    out, grid = [], {}
    for name, meta, c, eps in learned:
        tc = meta["training"]
        run = f"seed_{tc['seed']}"
        per_ep = {m: [e[m] for e in eps] for m in METRICS}
        if K:
            steps = [(int(c["env_steps"][k]), float(c["wall_clock_s"][k]),
                      {m: float(c[m][k]) for m in METRICS}) for k in range(K)]
        else:
            steps = [(int(meta.get("timesteps_done", 0)), float(meta.get("wall_clock_s") or 0.0), per_ep)]
        grid.setdefault(run, ((int(tc["seed"]), int(tc.get("eval_episodes", 16))), steps))
        out.append({"algorithm": name, "run": run, "steps": steps, "absolute": per_ep})
    for name, eps in analytic.items():
        per_ep = {m: [e[m] for e in eps] for m in METRICS}
        if not grid:
            out.append({"algorithm": name, "run": "seed_0", "steps": [(0, 0.0, per_ep)],
                        "absolute": per_ep})
        for run, (key, steps) in grid.items():
            lv = level(name, key) if K else per_ep
            out.append({"algorithm": name, "run": run, "absolute": per_ep,
                        "steps": [(n, 0.0, lv) for n, _, _ in steps]})
    return out


def marl_eval_layout(task: str, runs: list[dict[str, Any]], env: str = MARL_EVAL_ENV) -> dict[str, Any]:
    """The marl-eval JSON layout (Gorsane et al. 2022; ``marl_eval.utils.data_processing_utils``):
    ``{env: {task: {algorithm: {run: {"step_k": {"step_count": n, "elapsed_time": s, metric: [..]},
    "absolute_metrics": {metric: [..]}}}}}}``, metrics higher-is-better (:data:`MARL_EVAL_METRICS`:
    errors and forces negated, named ``neg_*`` with their unit). ``runs``: :func:`marl_eval_runs`."""
    algos: dict[str, dict[str, Any]] = {}
    for r in runs:
        entry = {f"step_{k}": {"step_count": n, "elapsed_time": t, **_marl_metrics(vals)}
                 for k, (n, t, vals) in enumerate(r["steps"])}
        entry["absolute_metrics"] = _marl_metrics(r["absolute"])
        algos.setdefault(r["algorithm"], {})[r["run"]] = entry
    return {env: {task: algos}}


def compare(run_dirs: list[str | Path], out: str | Path, baseline: str = "baseline",
            analytic: tuple[str, ...] = (), episodes: int = 32, seed: int = 0,
            config: EnvConfig | None = None, n_boot: int = 2000, verbose: bool = True,
            title: str = "coop-push comparison", notes: str = "",
            allow_reward_difference: bool = False, split: str = "id") -> dict[str, Any]:
    """Evaluate runs and analytic policies on the same seeds; write report.md, results.json,
    episodes.csv, marl_eval.json and PNG plots in ``out``; returns the results dictionary.
    ``allow_reward_difference``: accept runs trained with other reward weights (evaluated on
    ``config``, whose reward defines the ``return`` column). ``split``: ``id`` (the preset's
    friction), ``ood`` (held-out friction, :func:`train.evaluate.ood_options`) or ``both`` (the
    ``id`` results plus an ``ood`` section with the generalisation gap per method)."""
    if split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS}, got {split!r}")
    from train.config.settings import validation_seeds
    from train.learners.sb3.networks import load_policy, read_run_config

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [Path(r) for r in run_dirs]
    metas = {r: read_run_config(r) for r in runs}
    if config is None:
        config = make_config(**metas[runs[0]]["env_config"]) if runs else make_config()
    seeds = evaluation_seeds(seed, episodes)
    log = (lambda s: print(s, file=sys.stderr, flush=True)) if verbose else (lambda s: None)
    t0 = time.time()

    def evaluate_all(sp: str, traces: bool = True):
        """name -> [(label, episodes, traces)] and run -> episodes on split ``sp``."""
        opts = split_options(sp, config, seeds)
        found: dict[str, list[tuple[str, list, dict]]] = {}
        per_run: dict[Path, list[dict[str, Any]]] = {}
        for name in (baseline, *[a for a in analytic if a != baseline]):
            log(f"[compare] evaluating {name} on {len(seeds)} episodes ({sp} split)")
            res = evaluate_policy_on_seeds(name, config, seeds, traces=traces, options=opts)
            found[name] = [(name, res["episodes"], res["traces"])]
        for r in runs:
            m = method_name(metas[r])
            log(f"[compare] evaluating {m} run {r} on {len(seeds)} episodes ({sp} split)")

            def factory(cfg, n, core, r=r):  # refuses a different env config
                return load_policy(r, cfg, n, core=core, ignore_reward=allow_reward_difference)

            res = evaluate_policy_on_seeds(factory, config, seeds, traces=traces, options=opts)
            found.setdefault(m, []).append((str(r), res["episodes"], res["traces"]))
            per_run[r] = res["episodes"]
        return found, per_run

    main_split = "ood" if split == "ood" else "id"
    methods, run_eps = evaluate_all(main_split)
    run_info = []
    for r in runs:
        m = method_name(metas[r])
        tc = metas[r]["training"]
        run_info.append({"run": str(r), "method": m, "seed": tc["seed"],
                         "timesteps_done": metas[r]["timesteps_done"],
                         "wall_clock_s": metas[r].get("wall_clock_s")})
    def score(found):
        return {name: {k: np.array([[e[k] for e in eps] for _, eps, _ in items]) for k in METRICS}
                for name, items in found.items()}

    scores = score(methods)
    agg = {name: aggregate_matrix(s, n_boot) for name, s in scores.items()}
    ood: dict[str, Any] | None = None
    if split == "both":
        ood_methods, ood_run_eps = evaluate_all("ood", traces=False)
        ood_agg = {name: aggregate_matrix(s, n_boot) for name, s in score(ood_methods).items()}
        ood = {"aggregates": ood_agg, "n_runs": {k: len(v) for k, v in ood_methods.items()},
               "generalisation_gap": {n: generalisation_gap(agg[n], ood_agg[n]) for n in agg},
               "options": {k: v.tolist() for k, v in ood_options(config, seeds).items()}}
    poi = {}
    for name, s in scores.items():
        if name == baseline:
            continue
        poi[name] = {k: probability_of_improvement(s[k], scores[baseline][k], HIGHER_IS_BETTER[k],
                                                   n_boot=n_boot) for k in POI_METRICS}
    # analytic levels on each run's validation seeds: the learning curves' baseline line and the
    # analytic entries of the marl-eval file
    val_level: dict[tuple[str, int, int], dict[str, float]] = {}

    def level(name: str, key: tuple[int, int]) -> dict[str, float]:
        if (name, *key) not in val_level:
            eps = evaluate_policy_on_seeds(name, config, validation_seeds(*key),
                                           traces=False)["episodes"]
            val_level[(name, *key)] = {k: float(np.mean([e[k] for e in eps])) for k in METRICS}
        return val_level[(name, *key)]

    curves = {}
    logs = {r: _load_eval_log(r) for r in runs}
    for r, c in logs.items():
        if c is None:
            continue
        tc = metas[r]["training"]
        key = (int(tc["seed"]), int(tc["eval_episodes"]))
        curves.setdefault(method_name(metas[r]), []).append((c, level(baseline, key)))
    plots = _plots(out, methods, agg, curves, baseline, config)
    learned = [(method_name(metas[r]), metas[r], logs[r], run_eps[r]) for r in runs]
    analytic_eps = {name: items[0][1] for name, items in methods.items() if name in ANALYTIC}
    layout = marl_eval_layout(marl_eval_task(config, main_split),
                              marl_eval_runs(learned, analytic_eps, level))
    if ood is not None:  # the held-out episodes as a task of their own (same learning curves)
        learned = [(n, m, c, ood_run_eps[r]) for r, (n, m, c, _) in zip(runs, learned, strict=True)]
        analytic_eps = {name: items[0][1] for name, items in ood_methods.items() if name in ANALYTIC}
        layout[MARL_EVAL_ENV].update(marl_eval_layout(marl_eval_task(config, "ood"), marl_eval_runs(
            learned, analytic_eps, level))[MARL_EVAL_ENV])
    with open(out / "marl_eval.json", "w") as f:
        json.dump(layout, f, indent=1)
    ragged = [t for t, algos in layout[MARL_EVAL_ENV].items()
              if len({tuple(sorted(r)) for r in algos.values()}) > 1]
    if ragged:
        log(f"[compare] marl_eval.json: the methods of {ragged} have different training seeds; "
            "marl-eval needs the same runs for every algorithm of a task")
    results = {"env_config": config.to_dict(), "seeds": seeds, "baseline": baseline,
               "aggregates": agg, "probability_of_improvement": poi, "runs": run_info,
               "n_runs": {k: len(v) for k, v in methods.items()}, "split": split,
               "evaluation_wall_clock_s": time.time() - t0}
    if ood is not None:
        results["ood"] = ood
    with open(out / "results.json", "w") as f:
        json.dump(results, f, indent=2, default=float)
    with open(out / "episodes.csv", "w", newline="") as f:
        w = None
        splits = [(main_split, methods)] + ([("ood", ood_methods)] if ood is not None else [])
        for sp, found in splits:
            for name, items in found.items():
                for label, eps, _ in items:
                    for e in eps:
                        row = {"method": name, "run": label, "split": sp, **e}
                        if w is None:
                            w = csv.DictWriter(f, fieldnames=list(row))
                            w.writeheader()
                        w.writerow(row)
    md = report_markdown(results, plots, title, notes)
    (out / "report.md").write_text(md)
    return results


def results_table(results: dict[str, Any]) -> str:
    """Markdown table of IQM [95 % CI] per method (success: mean over runs and episodes)."""
    from train.evaluation.protocol import format_table

    agg = results["aggregates"]
    table = format_table(agg, markdown=True).splitlines()
    n = results["n_runs"]
    head = table[0].replace("| method |", "| method | runs |", 1)
    sep = table[1] + "---|"
    rows = [r.replace(f"| {name} |", f"| {name} | {n[name]} |", 1) for r, name in
            zip(table[2:], agg, strict=True)]
    return "\n".join([head, sep, *rows])


def poi_table(results: dict[str, Any]) -> str:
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
        from train.evaluation.protocol import format_gap_table

        o = results["ood"]
        lines += ["## Held-out friction (OOD split)", "",
                  "The same episodes with their hidden friction replaced by values outside every "
                  "training draw (`train/evaluate.py`, `ood_options`: table friction mu in [0.15, 0.3] "
                  "or [0.7, 0.9], centre of pressure offset 0.25-0.35 of the body radius, on `paper` "
                  "force/torque scales in [0.3, 0.45] or [1.6, 1.8], on `hard` finger-friction and mass "
                  "scales in [0.65, 0.75] or [1.25, 1.35]).", "",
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


def _plots(out: Path, methods, agg, curves, baseline: str, cfg: EnvConfig) -> dict[str, str]:
    import matplotlib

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
    from matplotlib.ticker import FuncFormatter

    return FuncFormatter(lambda x, _: f"{x / 1e6:.1f}M" if abs(x) >= 1e6 else f"{x / 1e3:.0f}k")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="*", help="training run directories")
    parser.add_argument("--baseline", default="baseline", choices=ANALYTIC)
    parser.add_argument("--analytic", nargs="*", default=[], choices=ANALYTIC,
                        help="further analytic policies to include (e.g. pd-lp oracle qp)")
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed list index")
    parser.add_argument("--out", required=True, help="output directory")
    parser.add_argument("--bootstrap", type=int, default=2000, help="bootstrap replicates")
    parser.add_argument("--split", choices=SPLITS, default="id",
                        help="id: the preset's friction; ood: held-out friction; both: id plus an "
                             "ood section with the generalisation gap")
    parser.add_argument("--allow-reward-difference", action="store_true",
                        help="accept runs trained with other reward weights (same dynamics); "
                             "the first run's config defines the evaluation")


def run(args: argparse.Namespace) -> int:
    try:
        res = compare(args.runs, args.out, baseline=args.baseline, analytic=tuple(args.analytic),
                      episodes=args.episodes, seed=args.seed, n_boot=args.bootstrap,
                      allow_reward_difference=args.allow_reward_difference, split=args.split)
    except ValueError as e:
        print(f"coop-push compare: error: {e}", file=sys.stderr)
        return 2
    print(results_table(res))
    print(f"\nreport: {Path(args.out) / 'report.md'}")
    return 0
