"""``coop-push sweep``: a grid of trainings as Ray Tune trials, then the comparison report.

Every run of the grid ``--methods x --presets x --seeds`` is one Tune trial. A trial trains in
the run directory ``OUT/PRESET/METHOD-sSEED``, with the layout of ``coop-push train`` (SB3
methods) or ``coop-push rllib`` (``rllib-*`` methods), from the same command-line flags those
commands take (``--train-args``, ``--rllib-args``). After the grid, ``coop-push compare`` is run
over each preset's runs into ``OUT/report-PRESET``. Methods:

- ``shared``, ``centralized``, ``ctde``: ``coop-push train --mode M``; ``M-residual`` adds
  ``--residual``;
- ``rllib-shared``, ``rllib-independent``: ``coop-push rllib --mode M``.

Fault tolerance (Ray Tune): a trial that fails, or whose node is lost, is retried up to
``--max-failures`` times (``FailureConfig(max_failures=...)``); a retry continues from the run's
last complete checkpoint (:mod:`train.checkpoint`) in its run directory, or, if that directory
is not there (another node without shared storage), from the last checkpoint reported to Tune
(``tune.report(..., checkpoint=Checkpoint.from_directory(...))``, kept under
``OUT/tune``). RLlib trials also restart lost env runners. ``--resume`` restores the Tune
experiment (``Tuner.restore``): finished trials are not run again, unfinished ones continue
from their checkpoints.

Ray: an embedded local Ray by default (one CPU per SB3 trial, so as many trials at a time as
cores), or the cluster at ``--address``. Tune's ``storage_path`` is ``OUT/tune``; on a real
cluster ``--out`` must be on storage every node sees (docs/scale-out.md).

Files: ``OUT/sweep.json`` (the grid and its arguments, for ``--resume``), ``OUT/results.json``
(per trial: status, steps, run directory, error), the run directories, ``OUT/report-PRESET/``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from train.config.settings import METHODS as SB3_METHODS
from train.evaluation.protocol import SPLITS
from train.learners.rllib.training import MODES as RLLIB_MODES

RLLIB_PREFIX = "rllib-"
#: every method name a sweep accepts: the SB3 methods of train.config, then RLlib's modes
METHODS = (*SB3_METHODS, *(RLLIB_PREFIX + m for m in RLLIB_MODES))
DEFAULT_METHODS = ("centralized", "shared", "ctde", "centralized-residual")
TOP_LEVEL_SB3 = ("model.zip", "vecnormalize.pkl", "normalization.npz")
SWEEP_FILE = "sweep.json"
EXPERIMENT = "sweep"

__all__ = ["add_arguments", "run", "plan", "sweep", "METHODS", "DEFAULT_METHODS", "method_argv"]


def method_argv(method: str) -> tuple[str, list[str]]:
    """``(framework, flags)`` of a method name, e.g. ``("sb3", ["--mode", "ctde", "--residual"])``."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method.startswith(RLLIB_PREFIX):
        return "rllib", ["--mode", method.removeprefix(RLLIB_PREFIX)]
    return "sb3", list(SB3_METHODS[method])


def _parse(add_arguments, argv: list[str], what: str) -> argparse.Namespace:
    """Parse ``argv`` with a command's own parser; argparse errors become ``ValueError``."""
    p = argparse.ArgumentParser(prog=what, exit_on_error=False)
    add_arguments(p)
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            return p.parse_args(argv)
    except (argparse.ArgumentError, SystemExit) as e:
        msg = err.getvalue().strip().splitlines()
        raise ValueError(f"{what} {shlex.join(argv)}: {msg[-1] if msg else e}") from None


def run_configs(framework: str, argv: list[str]) -> tuple[Any, dict[str, Any]]:
    """``(EnvConfig, training config dict)`` of one run from its command-line flags, exactly as
    ``coop-push train`` (``sb3``) or ``coop-push rllib`` parse them; ``ValueError`` if invalid."""
    if framework == "rllib":
        import train.learners.rllib.training as rllib
        args = _parse(rllib.add_arguments, argv, "coop-push rllib")
        tc = rllib.training_config_from_args(args)
        rllib._validate({**rllib.DEFAULTS, **tc})
        return rllib._env_config(args), tc
    import train.learners.sb3.training as ppo
    args = _parse(ppo.add_arguments, argv, "coop-push train")
    if hasattr(ppo, "env_config_from_args"):
        cfg = ppo.env_config_from_args(args)
    else:
        from coop_env.config import env_config_from_args

        cfg = env_config_from_args(args)
    if hasattr(ppo, "training_config_from_args"):
        tc = ppo.training_config_from_args(args)
        if hasattr(ppo, "_validate"):
            ppo._validate(tc)
    else:
        from train.config.settings import train_config_from_args

        tc = train_config_from_args(args)
    tc = tc.to_dict() if hasattr(tc, "to_dict") else dict(tc)
    return cfg, tc


def plan(methods: list[str], presets: list[str], seeds: list[int], out: str | Path,
         timesteps: int | None = None, train_args: list[str] = (), rllib_args: list[str] = (),
         env_args: list[str] = ()) -> list[dict[str, Any]]:
    """The trial specs of a grid, every one validated (``ValueError`` before any trial runs)."""
    from coop_env.presets import PRESETS

    if not methods or not presets or not seeds:
        raise ValueError("--methods, --presets and --seeds must each name at least one value")
    for m in methods:
        method_argv(m)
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
        for method in methods:
            for seed in seeds:
                fw, flags = method_argv(method)
                run_dir = out / preset / f"{method}-s{seed}"
                argv = [*flags, "--preset", preset, "--seed", str(seed), "--out", str(run_dir),
                        *env_args, *(rllib_args if fw == "rllib" else train_args)]
                if timesteps is not None:
                    argv += ["--timesteps", str(int(timesteps))]
                cfg, tc = run_configs(fw, argv)
                specs.append({"name": f"{preset}/{method}-s{seed}", "method": method,
                              "preset": preset, "seed": seed, "framework": fw, "argv": argv,
                              "run_dir": str(run_dir), "timesteps": int(tc["timesteps"]),
                              "cpus": 1 + (int(tc.get("num_env_runners", 0)) if fw == "rllib" else 0)})
    return specs


# ----------------------------------------------------------------------------- one trial
def _trial(config: dict[str, Any]) -> None:
    """Tune function trainable: train (or continue) one run in its run directory."""
    from ray import tune

    from train.runs.checkpoint import install, is_run_dir, latest

    spec = config["run"]
    run_dir = Path(spec["run_dir"])
    fw = spec["framework"]
    restored = tune.get_checkpoint()
    if restored is not None and not is_run_dir(run_dir):
        with restored.as_directory() as d:  # another node, no shared storage: Tune's copy
            install(d, run_dir, top_level=TOP_LEVEL_SB3 if fw == "sb3" else ())
    resume = is_run_dir(run_dir)
    cfg, tc = run_configs(fw, spec["argv"])
    t0 = time.time()

    def report(ckpt_dir: Path, meta: dict[str, Any], done: bool = False) -> None:
        tune.report({"env_steps": int(meta["timesteps_done"]), "finished": bool(done),
                     "wall_clock_s": float(meta.get("wall_clock_s", 0.0)),
                     "trial_wall_clock_s": time.time() - t0},
                    checkpoint=tune.Checkpoint.from_directory(str(ckpt_dir)))

    if fw == "rllib":
        import train.learners.rllib.training as rllib
        meta = rllib.train(cfg, tc, run_dir, resume=resume, verbose=0,
                           on_checkpoint=lambda d, m: report(d, m) if m["timesteps_done"] < tc["timesteps"] else None)
    else:
        from stable_baselines3.common.callbacks import BaseCallback

        import train.learners.sb3.training as ppo
        class Report(BaseCallback):
            """Reports each checkpoint that train.ppo commits to Tune."""

            def __init__(self) -> None:
                super().__init__()
                self.seen = (run_dir / "config.json").stat().st_mtime_ns if resume else None

            def _on_step(self) -> bool:
                p = run_dir / "config.json"
                if p.exists() and p.stat().st_mtime_ns != self.seen:
                    self.seen = p.stat().st_mtime_ns
                    m, d = latest(run_dir)
                    if "checkpoint" in m:
                        report(d, m)
                return True

        if resume:
            m = latest(run_dir)[0]
            m["training"]["timesteps"] = int(tc["timesteps"])
            tc = m["training"]
        meta = ppo.train(cfg, tc, run_dir, resume=resume, progress_bar=False, verbose=0,
                         callbacks=[Report()])
    m, d = latest(run_dir)
    report(d, {**meta, **m}, done=True)


def _trial_name(trial) -> str:
    spec = trial.config["run"]
    return f"{spec['preset']}-{spec['method']}-s{spec['seed']}"


def _resources(config: dict[str, Any]):
    from ray import tune

    return tune.PlacementGroupFactory([{"CPU": 1}] * int(config["run"]["cpus"]))


# ----------------------------------------------------------------------------- the sweep
def sweep(specs: list[dict[str, Any]], out: str | Path, args: dict[str, Any],
          address: str | None = None, resume: bool = False, max_failures: int = 3,
          verbose: int = 1) -> dict[str, Any]:
    """Run the trials of ``specs`` (:func:`plan`) with Ray Tune; returns the per-trial summary
    written to ``OUT/results.json``."""
    import ray
    from ray import tune

    from train.learners.rllib.training import connect
    from train.runs.checkpoint import is_run_dir, read_meta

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
    """``coop-push compare`` over each preset's finished runs, into ``OUT/report-PRESET``
    (``split``: that of ``coop-push compare --split``)."""
    from train.reports.compare import compare
    from train.runs.checkpoint import is_run_dir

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


# ----------------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS), metavar="METHOD",
                        help=f"methods of the grid, of {', '.join(METHODS)} (default "
                             f"{' '.join(DEFAULT_METHODS)})")
    parser.add_argument("--presets", nargs="+", default=["pressure", "paper"], metavar="PRESET",
                        help="friction presets of the grid (default pressure paper)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], metavar="SEED",
                        help="training seeds of the grid (default 0 1 2)")
    parser.add_argument("--timesteps", type=int, default=None,
                        help="environment steps per run (default: that of coop-push train / rllib)")
    parser.add_argument("--out", default=None, help="sweep directory (required unless --resume DIR)")
    parser.add_argument("--resume", nargs="?", const=True, default=None, metavar="DIR",
                        help="continue the sweep in DIR (or --out): finished trials are not run again")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join (HOST:PORT, ray://HOST:PORT or auto); default: "
                             "an embedded local Ray")
    parser.add_argument("--max-failures", type=int, default=3,
                        help="retries of a failed trial, from its last checkpoint (default 3)")
    parser.add_argument("--env-args", default="",
                        help="env flags for every run, e.g. \"--max-cycles 300 --force-weight 1.0\"")
    parser.add_argument("--train-args", default="", help="further coop-push train flags for SB3 runs")
    parser.add_argument("--rllib-args", default="", help="further coop-push rllib flags for RLlib runs")
    parser.add_argument("--analytic", nargs="*", default=["pd-lp", "qp", "oracle"],
                        help="analytic policies in the reports besides the baseline")
    parser.add_argument("--episodes", type=int, default=32, help="evaluation episodes of the reports")
    parser.add_argument("--split", choices=SPLITS, default="id",
                        help="evaluation split of the reports (coop-push compare --split)")
    parser.add_argument("--no-report", action="store_true", help="train only, no comparison reports")
    parser.add_argument("--quiet", action="store_true", help="print less")


def _resume_specs(d: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    from train.runs.checkpoint import is_run_dir

    f = d / SWEEP_FILE
    if not f.is_file():
        hint = (" (it is a run directory: resume it with coop-push train/rllib --resume)"
                if is_run_dir(d) else "")
        raise ValueError(f"--resume {d}: not a sweep directory (expected the {SWEEP_FILE} written "
                         f"by coop-push sweep --out {d}){hint}")
    data = json.loads(f.read_text())
    return data["args"], data["trials"]


def run(args: argparse.Namespace) -> int:
    try:
        if args.resume is not None:
            d = Path(args.out if args.resume is True else args.resume)
            if args.resume is True and args.out is None:
                raise ValueError("--resume needs the sweep directory (--resume DIR or --out DIR)")
            saved, specs = _resume_specs(d)
            out = d
            kw = {**saved, "report": saved.get("report", True) and not args.no_report}
        else:
            if args.out is None:
                raise ValueError("--out DIR is required")
            out = Path(args.out)
            if (out / SWEEP_FILE).exists():
                raise ValueError(f"{out} already holds a sweep; use --resume {out} or another --out")
            from train.runs.checkpoint import is_run_dir

            if is_run_dir(out):
                raise ValueError(f"--out {out} is a run directory, not a sweep directory")
            kw = {"methods": args.methods, "presets": args.presets, "seeds": args.seeds,
                  "timesteps": args.timesteps, "train_args": shlex.split(args.train_args),
                  "rllib_args": shlex.split(args.rllib_args), "env_args": shlex.split(args.env_args),
                  "analytic": list(args.analytic), "episodes": int(args.episodes),
                  "split": args.split, "report": not args.no_report}
            from train.evaluation.protocol import ANALYTIC

            bad = [a for a in kw["analytic"] if a not in ANALYTIC]
            if bad:
                raise ValueError(f"--analytic must be among {ANALYTIC}, got {bad}")
            specs = plan(kw["methods"], kw["presets"], kw["seeds"], out, kw["timesteps"],
                         kw["train_args"], kw["rllib_args"], kw["env_args"])
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("coop-push sweep needs ray[tune] (pip install coop-push[ray])") from None
        if not args.quiet:
            print(f"sweep: {len(specs)} trials -> {out}", file=sys.stderr, flush=True)
        summary = sweep(specs, out, kw, address=args.address, resume=args.resume is not None,
                        max_failures=args.max_failures, verbose=0 if args.quiet else 1)
    except ValueError as e:
        print(f"coop-push sweep: error: {e}", file=sys.stderr)
        return 2
    finally:
        from train.learners.rllib.training import _shutdown

        _shutdown()
    failed = [t for t in summary["trials"] if t["status"] != "finished"]
    print(f"sweep: {len(summary['trials']) - len(failed)}/{len(summary['trials'])} trials finished "
          f"in {summary['wall_clock_s']:.0f} s ({out / 'results.json'})", flush=True)
    for t in failed:
        print(f"  failed: {t['name']}: {t['error']}", file=sys.stderr)
    if kw.get("report", True):
        for p in report(specs, out, tuple(kw.get("analytic", ())), int(kw.get("episodes", 32)),
                        verbose=not args.quiet, split=kw.get("split", "id")):
            print(f"report: {p}")
    return 1 if failed else 0
