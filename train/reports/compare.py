"""A comparison (``coop-push compare``): learned runs against the planner on the same evaluation seeds.

Runs (directories of ``coop-push train`` or ``coop-push rllib``, loaded through
:func:`train.learners.frameworks.load_policy`) are grouped into methods by their name in reports
(:attr:`train.runs.run_dir.Run.label`: the method's one name with its non-default settings, e.g.
``-fW`` for a force weight, ``-thetaW`` for a heading weight and ``-mem`` for memory channels); the runs
of a method are its training seeds. Every run and
every analytic policy is evaluated by :func:`train.evaluation.protocol.evaluate_policy_on_seeds` on
the same episodes (:func:`train.config.seeds.evaluation_seeds`; a run with other memory channels than
the first run's observes its own, :func:`train.runs.run_dir.evaluation_config`), and summarised with the
statistics of :mod:`train.evaluation.statistics` (IQM, stratified bootstrap, probability of improvement).

Files in the output directory: ``report.md`` (:func:`train.reports.tables.report_markdown`),
``results.json`` (aggregates), ``episodes.csv`` (per-episode metrics), ``marl_eval.json``
(:mod:`train.reports.marl_eval`) and the PNG plots (:mod:`train.reports.plots`).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.policy import POLICY_NAMES
from coop_env import EnvConfig, make_config
from train.config.seeds import evaluation_seeds, validation_seeds
from train.evaluation.protocol import HIGHER_IS_BETTER, METRICS, evaluate_policy_on_seeds
from train.evaluation.splits import SPLITS, ood_options, split_options
from train.evaluation.statistics import aggregate_matrix, generalisation_gap, probability_of_improvement
from train.learners.frameworks import policy_source
from train.reports.marl_eval import MARL_EVAL_ENV, marl_eval_layout, marl_eval_runs, marl_eval_task
from train.reports.plots import comparison_plots
from train.reports.tables import POI_METRICS, report_markdown
from train.runs.logs import read_eval_log
from train.runs.run_dir import Run, evaluation_config, read_run

__all__ = ["CompareSettings", "compare"]


@dataclass(frozen=True)
class CompareSettings:
    """What a comparison evaluates and how it reports.

    ``baseline``: the analytic policy the others are measured against; ``analytic``: further
    analytic policies; ``episodes`` and ``seed``: the evaluation seeds; ``n_boot``: bootstrap
    replicates; ``split``: ``id`` (the preset's friction), ``ood`` (held-out friction,
    :func:`train.evaluation.splits.ood_options`) or ``both`` (the ``id`` results plus an ``ood``
    section with the generalisation gap per method); ``allow_reward_difference``: accept runs trained
    with other reward weights (evaluated on the comparison's config, whose reward defines the
    ``return`` column); ``title`` and ``notes`` of the report.
    """

    baseline: str = "baseline"
    analytic: tuple[str, ...] = ()
    episodes: int = 32
    seed: int = 0
    n_boot: int = 2000
    split: str = "id"
    allow_reward_difference: bool = False
    title: str = "coop-push comparison"
    notes: str = ""

    def __post_init__(self) -> None:
        if self.split not in SPLITS:
            raise ValueError(f"split must be one of {SPLITS}, got {self.split!r}")
        for name in (self.baseline, *self.analytic):
            if name not in POLICY_NAMES:
                raise ValueError(f"baseline and analytic policies must be among {POLICY_NAMES}, got {name!r}")
        evaluation_seeds(self.seed, self.episodes)  # ValueError naming a bad seed or count
        if isinstance(self.n_boot, bool) or not isinstance(self.n_boot, int) or self.n_boot < 0:
            raise ValueError(f"n_boot must be an int >= 0, got {self.n_boot!r}")


def compare(run_dirs: list[str | Path], out: str | Path, settings: CompareSettings | None = None,
            config: EnvConfig | None = None, verbose: bool = True, **overrides: Any) -> dict[str, Any]:
    """Evaluate runs and analytic policies on the same seeds; write report.md, results.json,
    episodes.csv, marl_eval.json and PNG plots in ``out``; returns the results dictionary.
    ``settings`` (changed by ``overrides``, e.g. ``split="both"``): :class:`CompareSettings`;
    ``config``: the env configuration of the evaluation (default the first run's)."""
    s = dataclasses.replace(settings or CompareSettings(), **overrides)
    return _Comparison(run_dirs, s, config, verbose).write(Path(out))


def _scores(found: dict[str, list[tuple[str, list, dict]]]) -> dict[str, dict[str, np.ndarray]]:
    """name -> metric -> scores (runs, episodes)."""
    return {name: {k: np.array([[e[k] for e in eps] for _, eps, _ in items]) for k in METRICS}
            for name, items in found.items()}


class _Comparison:
    """The evaluations of one comparison, and the levels of the analytic policies on each run's
    validation episodes (the learning curves' baseline line and the marl-eval file's analytic
    entries)."""

    def __init__(self, run_dirs: list[str | Path], s: CompareSettings, config: EnvConfig | None,
                 verbose: bool):
        self.s = s
        self.runs: list[Run] = [read_run(r) for r in run_dirs]
        self.config = config or (self.runs[0].env_config if self.runs else make_config())
        self.seeds = evaluation_seeds(s.seed, s.episodes)
        self.log = (lambda m: print(m, file=sys.stderr, flush=True)) if verbose else (lambda m: None)
        self._levels: dict[tuple[str, int, int], dict[str, float]] = {}

    def evaluate_all(self, split: str, traces: bool = True):
        """name -> [(label, episodes, traces)] and run index -> episodes on ``split``."""
        s, seeds = self.s, self.seeds
        opts = split_options(split, self.config, seeds)
        found: dict[str, list[tuple[str, list, dict]]] = {}
        per_run: list[list[dict[str, Any]]] = []
        for name in (s.baseline, *[a for a in s.analytic if a != s.baseline]):
            self.log(f"[compare] evaluating {name} on {len(seeds)} episodes ({split} split)")
            res = evaluate_policy_on_seeds(name, self.config, seeds, traces=traces, options=opts)
            found[name] = [(name, res["episodes"], res["traces"])]
        for run in self.runs:
            self.log(f"[compare] evaluating {run.label} run {run.path} on {len(seeds)} episodes ({split} split)")
            policy = policy_source(run.path, ignore_reward=s.allow_reward_difference)  # refuses another env
            res = evaluate_policy_on_seeds(policy, evaluation_config(run, self.config), seeds, traces=traces,
                                           options=opts)
            found.setdefault(run.label, []).append((str(run.path), res["episodes"], res["traces"]))
            per_run.append(res["episodes"])
        return found, per_run

    def level(self, name: str, key: tuple[int, int]) -> dict[str, float]:
        """The mean metrics of analytic policy ``name`` on the validation episodes ``key`` =
        ``(training seed, episodes)``."""
        if (name, *key) not in self._levels:
            eps = evaluate_policy_on_seeds(name, self.config, validation_seeds(*key), traces=False)["episodes"]
            self._levels[(name, *key)] = {k: float(np.mean([e[k] for e in eps])) for k in METRICS}
        return self._levels[(name, *key)]

    def write(self, out: Path) -> dict[str, Any]:
        s, config, seeds = self.s, self.config, self.seeds
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.time()
        main_split = "ood" if s.split == "ood" else "id"
        methods, run_eps = self.evaluate_all(main_split)
        run_info = [{"run": str(r.path), "method": r.label, "seed": r.meta["training"]["seed"],
                     "timesteps_done": r.meta["timesteps_done"], "wall_clock_s": r.meta.get("wall_clock_s")}
                    for r in self.runs]
        scores = _scores(methods)
        agg = {name: aggregate_matrix(sc, s.n_boot) for name, sc in scores.items()}
        ood: dict[str, Any] | None = None
        if s.split == "both":
            ood_methods, ood_run_eps = self.evaluate_all("ood", traces=False)
            ood_agg = {name: aggregate_matrix(sc, s.n_boot) for name, sc in _scores(ood_methods).items()}
            ood = {"aggregates": ood_agg, "n_runs": {k: len(v) for k, v in ood_methods.items()},
                   "generalisation_gap": {n: generalisation_gap(agg[n], ood_agg[n]) for n in agg},
                   "options": {k: v.tolist() for k, v in ood_options(config, seeds).items()}}
        poi = {name: {k: probability_of_improvement(sc[k], scores[s.baseline][k], HIGHER_IS_BETTER[k],
                                                    n_boot=s.n_boot) for k in POI_METRICS}
               for name, sc in scores.items() if name != s.baseline}
        logs = [_columns(read_eval_log(r.path)) for r in self.runs]
        curves: dict[str, list[tuple[dict, dict]]] = {}
        for r, c in zip(self.runs, logs, strict=True):
            if c is not None:
                key = (int(r.meta["training"]["seed"]), int(r.meta["training"]["eval_episodes"]))
                curves.setdefault(r.label, []).append((c, self.level(s.baseline, key)))
        plots = comparison_plots(out, methods, agg, curves, s.baseline, config)
        learned = [(r.label, r.meta, c, eps) for r, c, eps in zip(self.runs, logs, run_eps, strict=True)]
        analytic_eps = {name: items[0][1] for name, items in methods.items() if name in POLICY_NAMES}
        layout = marl_eval_layout(marl_eval_task(config, main_split),
                                  marl_eval_runs(learned, analytic_eps, self.level))
        if ood is not None:  # the held-out episodes as a task of their own (same learning curves)
            learned = [(n, m, c, eps) for (n, m, c, _), eps in zip(learned, ood_run_eps, strict=True)]
            analytic_eps = {name: items[0][1] for name, items in ood_methods.items() if name in POLICY_NAMES}
            layout[MARL_EVAL_ENV].update(marl_eval_layout(marl_eval_task(config, "ood"), marl_eval_runs(
                learned, analytic_eps, self.level))[MARL_EVAL_ENV])
        with open(out / "marl_eval.json", "w") as f:
            json.dump(layout, f, indent=1)
        ragged = [t for t, algos in layout[MARL_EVAL_ENV].items()
                  if len({tuple(sorted(r)) for r in algos.values()}) > 1]
        if ragged:
            self.log(f"[compare] marl_eval.json: the methods of {ragged} have different training seeds; "
                     "marl-eval needs the same runs for every algorithm of a task")
        results = {"env_config": config.to_dict(), "seeds": seeds, "baseline": s.baseline,
                   "aggregates": agg, "probability_of_improvement": poi, "runs": run_info,
                   "n_runs": {k: len(v) for k, v in methods.items()}, "split": s.split,
                   "evaluation_wall_clock_s": time.time() - t0}
        if ood is not None:
            results["ood"] = ood
        with open(out / "results.json", "w") as f:
            json.dump(results, f, indent=2, default=float)
        _write_episodes(out / "episodes.csv", [(main_split, methods)]
                        + ([("ood", ood_methods)] if ood is not None else []))
        (out / "report.md").write_text(report_markdown(results, plots, s.title, s.notes))
        return results


def _columns(rows: list[dict[str, float]]) -> dict[str, np.ndarray] | None:
    """An eval log's rows as columns (``None`` without rows)."""
    return {k: np.array([r[k] for r in rows]) for k in rows[0]} if rows else None


def _write_episodes(path: Path, splits: list[tuple[str, dict[str, list[tuple[str, list, dict]]]]]) -> None:
    """``episodes.csv``: one row per (split, method, run, episode)."""
    with open(path, "w", newline="") as f:
        w = None
        for sp, found in splits:
            for name, items in found.items():
                for label, eps, _ in items:
                    for e in eps:
                        row = {"method": name, "run": label, "split": sp, **e}
                        if w is None:
                            w = csv.DictWriter(f, fieldnames=list(row))
                            w.writeheader()
                        w.writerow(row)
