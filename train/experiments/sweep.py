"""A grid of trainings as Ray Tune trials (``coop-push sweep``), then the comparison reports.

Every run of the grid ``methods x presets x seeds`` is one Tune trial. A trial trains in the run
directory ``OUT/PRESET/METHOD-sSEED`` (:func:`train.config.methods.run_name`) with the learner of
the method's framework (:data:`train.learners.frameworks.LEARNERS`: ``coop-push train`` for the SB3
methods, ``coop-push rllib`` for the ``rllib-*`` ones), from the command-line flags that command takes
(``train_args``, ``rllib_args``; parsed by its own parser, :func:`train.config.flags.add_training_arguments`).
After the grid, a comparison (:func:`train.reports.compare.compare`) is written over each preset's
runs into ``OUT/report-PRESET``.

Fault tolerance (Ray Tune): a trial that fails, or whose node is lost, is retried up to
``max_failures`` times (``FailureConfig(max_failures=...)``); a retry continues from the run's last
complete checkpoint (:mod:`train.runs.checkpoint`) in its run directory, or, if that directory is not
there (another node without shared storage), from the last checkpoint reported to Tune
(``tune.report(..., checkpoint=Checkpoint.from_directory(...))``, kept under ``OUT/tune``). RLlib
trials also restart lost env runners. Resuming restores the Tune experiment (``Tuner.restore``):
finished trials are not run again, unfinished ones continue from their checkpoints.

Ray: an embedded local Ray by default (one CPU per SB3 trial, so as many trials at a time as cores),
or the cluster at ``address``. Tune's ``storage_path`` is ``OUT/tune``; on a real cluster the output
directory must be on storage every node sees (docs/scale-out.md).

Files: ``OUT/sweep.json`` (the grid and its arguments, for resuming), ``OUT/results.json`` (per
trial: status, steps, run directory, error), the run directories, ``OUT/report-PRESET/``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import shlex
import time
from pathlib import Path
from typing import Any

from coop_env import EnvConfig
from coop_env.presets import PRESETS
from train.config.flags import add_training_arguments, configs_from_args
from train.config.methods import FRAMEWORKS, method, run_name
from train.config.settings import PPOSettings
from train.learners.frameworks import LEARNERS
from train.learners.rllib.cluster import connect
from train.reports.compare import compare
from train.runs.checkpoint import install, is_run_dir, latest, read_meta
from train.runs.run_dir import read_run

__all__ = ["plan", "sweep", "report", "run_configs", "DEFAULT_METHODS", "SWEEP_FILE"]

DEFAULT_METHODS = ("centralized", "shared", "ctde", "centralized-residual")
SWEEP_FILE = "sweep.json"
EXPERIMENT = "sweep"


def _parse(framework: str, argv: list[str]) -> argparse.Namespace:
    """Parse ``argv`` with the parser of the command that trains ``framework``; argparse errors
    become ``ValueError``."""
    what = f"coop-push {FRAMEWORKS[framework].command}"
    p = argparse.ArgumentParser(prog=what, exit_on_error=False)
    add_training_arguments(p, framework)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return p.parse_args(argv)
    except (argparse.ArgumentError, SystemExit) as e:
        msg = err.getvalue().strip().splitlines()
        raise ValueError(f"{what} {shlex.join(argv)}: {msg[-1] if msg else e}") from None


def run_configs(framework: str, argv: list[str]) -> tuple[EnvConfig, PPOSettings]:
    """``(EnvConfig, settings)`` of one run from its command-line flags, exactly as the command that
    trains ``framework`` (``coop-push train``, ``coop-push rllib``) parses them; ``ValueError`` if
    invalid."""
    return configs_from_args(_parse(framework, argv), framework)


def plan(methods: list[str], presets: list[str], seeds: list[int], out: str | Path,
         timesteps: int | None = None, train_args: list[str] = (), rllib_args: list[str] = (),
         env_args: list[str] = ()) -> list[dict[str, Any]]:
    """The trial specs of a grid, every one validated (``ValueError`` before any trial runs)."""
    if not methods or not presets or not seeds:
        raise ValueError("--methods, --presets and --seeds must each name at least one value")
    for m in methods:
        method(m)
    for p in presets:
        if p not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {p!r}")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ValueError(f"seeds must be non-negative ints, got {s!r}")
    for flag, vals in (("--methods", methods), ("--presets", presets), ("--seeds", seeds)):
        if len(set(vals)) != len(vals):
            raise ValueError(f"{flag} must not repeat values, got {list(vals)}")
    out = Path(out).resolve()
    specs = []
    for preset in presets:
        for name in methods:
            m = method(name)
            for seed in seeds:
                run_dir = out / preset / run_name(m, seed)
                argv = [*m.flags, "--preset", preset, "--seed", str(seed), "--out", str(run_dir),
                        *env_args, *(rllib_args if m.framework == "rllib" else train_args)]
                if timesteps is not None:
                    argv += ["--timesteps", str(int(timesteps))]
                _, tc = run_configs(m.framework, argv)
                specs.append({"name": f"{preset}/{run_name(m, seed)}", "method": name,
                              "preset": preset, "seed": seed, "framework": m.framework, "argv": argv,
                              "run_dir": str(run_dir), "timesteps": tc.timesteps,
                              "cpus": 1 + getattr(tc, "num_env_runners", 0)})
    return specs


# ----------------------------------------------------------------------------- one trial
def _trial(config: dict[str, Any]) -> None:
    """Tune function trainable: train (or continue) one run in its run directory."""
    from ray import tune  # ray: optional (.[ray])

    spec = config["run"]
    run_dir = Path(spec["run_dir"])
    learner = LEARNERS[spec["framework"]]
    restored = tune.get_checkpoint()
    if restored is not None and not is_run_dir(run_dir):
        with restored.as_directory() as d:  # another node, no shared storage: Tune's copy
            install(d, run_dir, top_level=learner.top_level)
    resume = is_run_dir(run_dir)
    cfg, tc = run_configs(spec["framework"], spec["argv"])
    if resume:  # the run's own settings, to the asked budget
        tc = dataclasses.replace(read_run(run_dir).settings, timesteps=tc.timesteps)
    t0 = time.time()

    def report(ckpt_dir: Path, meta: dict[str, Any], done: bool = False) -> None:
        tune.report({"env_steps": int(meta["timesteps_done"]), "finished": bool(done),
                     "wall_clock_s": float(meta.get("wall_clock_s", 0.0)),
                     "trial_wall_clock_s": time.time() - t0},
                    checkpoint=tune.Checkpoint.from_directory(str(ckpt_dir)))

    def on_checkpoint(d: Path, m: dict[str, Any]) -> None:
        if m["timesteps_done"] < tc.timesteps:  # the finished run is reported below
            report(d, m)

    meta = learner.train(cfg, tc, run_dir, resume=resume, verbose=0, on_checkpoint=on_checkpoint)
    m, d = latest(run_dir)
    report(d, {**meta, **m}, done=True)


def _trial_name(trial) -> str:
    spec = trial.config["run"]
    return f"{spec['preset']}-{spec['method']}-s{spec['seed']}"


def _resources(config: dict[str, Any]):
    from ray import tune  # ray: optional (.[ray])

    return tune.PlacementGroupFactory([{"CPU": 1}] * int(config["run"]["cpus"]))


# ----------------------------------------------------------------------------- the sweep
def sweep(specs: list[dict[str, Any]], out: str | Path, args: dict[str, Any],
          address: str | None = None, resume: bool = False, max_failures: int = 3,
          verbose: int = 1) -> dict[str, Any]:
    """Run the trials of ``specs`` (:func:`plan`) with Ray Tune; returns the per-trial summary
    written to ``OUT/results.json``."""
    import ray  # ray: optional (.[ray])
    from ray import tune

    out = Path(out).resolve()
    connect(address, quiet=verbose < 2)  # a bad address fails before anything is written
    out.mkdir(parents=True, exist_ok=True)
    if not resume:
        (out / SWEEP_FILE).write_text(json.dumps({"args": args, "trials": specs}, indent=2))
    storage = out / "tune"
    trainable = tune.with_resources(_trial, _resources)
    t0 = time.time()
    exp = storage / EXPERIMENT
    if resume and tune.Tuner.can_restore(str(exp)):
        tuner = tune.Tuner.restore(str(exp), trainable, resume_unfinished=True, resume_errored=True,
                                   param_space={"run": tune.grid_search(specs)})
    else:
        tuner = tune.Tuner(
            trainable, param_space={"run": tune.grid_search(specs)},
            tune_config=tune.TuneConfig(reuse_actors=False, trial_name_creator=_trial_name,
                                        trial_dirname_creator=_trial_name),
            run_config=tune.RunConfig(
                name=EXPERIMENT, storage_path=str(storage), verbose=verbose,
                failure_config=tune.FailureConfig(max_failures=int(max_failures)),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=1)))
    grid = tuner.fit()
    wall = time.time() - t0
    trials = []
    by_dir = {}
    for r in grid:
        spec = r.config["run"]
        by_dir[spec["run_dir"]] = r
    for spec in specs:
        r = by_dir.get(spec["run_dir"])
        meta = read_meta(spec["run_dir"]) if is_run_dir(spec["run_dir"]) else {}
        done = int(meta.get("timesteps_done", 0))
        ok = bool(meta) and done >= spec["timesteps"] and not meta.get("interrupted")
        trials.append({"name": spec["name"], "method": spec["method"], "run_dir": spec["run_dir"],
                       "status": "finished" if ok else "failed", "env_steps": done,
                       "wall_clock_s": meta.get("wall_clock_s"),
                       "error": None if r is None or r.error is None else repr(r.error)[:500]})
    summary = {"trials": trials, "wall_clock_s": wall,
               "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "ray_nodes": len([n for n in ray.nodes() if n.get("Alive")])}
    (out / "results.json").write_text(json.dumps(summary, indent=2))
    return summary


def report(specs: list[dict[str, Any]], out: str | Path, analytic: tuple[str, ...] = (),
           episodes: int = 32, verbose: bool = True, split: str = "id") -> list[Path]:
    """A comparison over each preset's finished runs, into ``OUT/report-PRESET`` (``split``: that of
    ``coop-push compare --split``)."""
    out = Path(out)
    written = []
    for preset in dict.fromkeys(s["preset"] for s in specs):
        runs = [s["run_dir"] for s in specs if s["preset"] == preset and is_run_dir(s["run_dir"])]
        if not runs:
            continue
        compare(runs, out / f"report-{preset}", analytic=analytic, episodes=episodes,
                verbose=verbose, title=f"coop-push sweep: preset {preset}", split=split)
        written.append(out / f"report-{preset}" / "report.md")
    return written
