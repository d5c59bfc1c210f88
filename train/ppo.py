"""``coop-push train``: PPO (Stable-Baselines3) in shared, centralized or CTDE mode, optionally
residual on the paper's planner.

Reads top to bottom: parse -> build the training VecEnv (:class:`train.sb3_vec.CoopPushVecEnv`
wrapped in ``VecMonitor`` and ``VecNormalize``) and a separate evaluation VecEnv seeded from a
disjoint range -> PPO -> ``learn`` with evaluation, checkpoint and stop callbacks -> checkpoint.

Budget: ``--timesteps`` counts *environment* steps (control periods of one simulated
environment), the same for every mode. SB3 counts slot steps, so in ``shared`` and ``ctde``
modes SB3's ``num_timesteps`` is ``N`` times larger (one sample per agent); both are stored.

Defaults and where they come from:

- PPO core (lr 3e-4, n_epochs 10, gamma 0.99, gae_lambda 0.95, clip 0.2, vf_coef 0.5,
  max_grad_norm 0.5, ent_coef 0): the PPO paper's MuJoCo settings (Schulman et al. 2017,
  Table 3), which are also SB3's and rl-baselines3-zoo's continuous-control defaults.
- Observation and reward normalisation (``VecNormalize``, clip 10): rl-baselines3-zoo's
  ``normalize: true`` for MuJoCo-like continuous control.
- 16 parallel environments, 256 steps each per rollout, 8 minibatches per epoch: the MAPPO
  recipe (Yu et al. 2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent
  Games": many parallel rollouts, few large minibatches, parameter sharing, 10 epochs on MPE).
  The minibatch size follows from the rollout size: ``16 * 256 * slots_per_env / 8``.
- Network: two hidden layers of 128 (tanh) for actor and critic (between SB3's 64x64 and the
  zoo's 256x256 for MuJoCo; MAPPO uses 64-wide recurrent or MLP nets). Gaussian policy with
  state-independent ``log_std`` initialised to -0.5 (std 0.6; -1.0 in residual mode, so early
  exploration does not swamp the planner's action). Residual action scale 0.5.
- Horizon: gamma 0.99 looks about 100 control steps (1 s) ahead; episodes are 500 steps.

Checkpoints (``--out DIR``): ``model.zip`` (SB3), ``vecnormalize.pkl`` (SB3's VecNormalize
pickle, for SB3 users), ``normalization.npz`` (the same statistics as plain arrays, what we load),
``config.json`` (env config ``cfg.to_dict()``, training config, versions, timesteps done),
``eval_log.csv`` (periodic evaluation on held-out seeds with the DESIGN.md metrics),
``evaluations.npz`` (SB3 ``EvalCallback``), ``tb/`` (TensorBoard). SIGINT/SIGTERM stop the
training at the next step and write the checkpoint; ``--resume DIR`` continues to the stored total
(``reset_num_timesteps=False``, same TensorBoard run). Resuming rebuilds PPO from ``config.json``
and loads weights with ``torch.load(weights_only=True)``; nothing is unpickled.
"""

from __future__ import annotations

import argparse
import csv
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig, make_config

MODES = ("shared", "centralized", "ctde")
#: training seeds must be below this; validation (EvalCallback) and test seeds live above it
TRAIN_SEED_LIMIT = 1_000_000
VALIDATION_SEED_BASE = 10_000_000_000

DEFAULTS: dict[str, Any] = {
    "timesteps": 500_000,
    "n_envs": 16,
    "n_steps": 256,
    "n_minibatches": 8,
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "net_arch": [128, 128],
    "activation": "tanh",
    "log_std_init": -0.5,
    "residual_log_std_init": -1.0,
    "residual_scale": 0.5,
    "norm_obs": True,
    "norm_reward": True,
    "eval_freq": 50_000,
    "eval_episodes": 16,
    "checkpoint_freq": 100_000,
}

__all__ = ["add_arguments", "run", "train", "env_config_from_args", "validation_seeds",
           "DEFAULTS", "MODES"]


def validation_seeds(seed: int, n: int) -> list[int]:
    """Held-out per-episode seeds for periodic evaluation during training (disjoint from the
    training seeds, which are below ``TRAIN_SEED_LIMIT``, and from :func:`train.evaluate.
    evaluation_seeds`)."""
    return [VALIDATION_SEED_BASE + 1000 * int(seed) + k for k in range(n)]


def add_env_arguments(parser: argparse.ArgumentParser, defaults_none: bool = False) -> None:
    """``--task --preset --f-max --max-cycles`` (shared by train, evaluate and demo)."""
    d = (lambda v: None) if defaults_none else (lambda v: v)
    parser.add_argument("--task", default=d("circle"), help="reference task (default circle)")
    parser.add_argument("--preset", default=d("pressure"),
                        help="friction randomisation preset (default pressure)")
    parser.add_argument("--f-max", type=float, default=d(30.0), help="finger force limit (N)")
    parser.add_argument("--max-cycles", type=int, default=d(500), help="episode length in steps")


def env_config_from_args(args: argparse.Namespace) -> EnvConfig:
    kw = {}
    for k in ("task", "preset", "f_max", "max_cycles"):
        v = getattr(args, k, None)
        if v is not None:
            kw[k] = v
    fw = getattr(args, "force_weight", None)
    if fw is not None:
        kw["reward_weights"] = {"force": fw}
    return make_config(**kw)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mode", choices=MODES, default="shared",
                        help="shared (per-agent, one policy), centralized, or ctde")
    parser.add_argument("--residual", action="store_true",
                        help="learn a correction added to the baseline planner's action")
    parser.add_argument("--timesteps", type=int, default=None,
                        help=f"environment steps to train (default {DEFAULTS['timesteps']})")
    parser.add_argument("--seed", type=int, default=0, help="training seed (0 <= S < 1e6)")
    parser.add_argument("--n-envs", type=int, default=DEFAULTS["n_envs"],
                        help="parallel simulated environments")
    add_env_arguments(parser)
    parser.add_argument("--force-weight", type=float, default=None,
                        help="reward weight of max_i F_in / f_max (env default 0.2)")
    parser.add_argument("--out", default=None, help="run directory (default runs/MODE-TASK-PRESET-sS)")
    parser.add_argument("--resume", default=None, metavar="DIR",
                        help="continue the run in DIR to its stored total number of steps")
    parser.add_argument("--n-steps", type=int, default=DEFAULTS["n_steps"])
    parser.add_argument("--n-minibatches", type=int, default=DEFAULTS["n_minibatches"])
    parser.add_argument("--n-epochs", type=int, default=DEFAULTS["n_epochs"])
    parser.add_argument("--lr", type=float, default=DEFAULTS["learning_rate"])
    parser.add_argument("--gamma", type=float, default=DEFAULTS["gamma"])
    parser.add_argument("--ent-coef", type=float, default=DEFAULTS["ent_coef"])
    parser.add_argument("--net-arch", default=",".join(map(str, DEFAULTS["net_arch"])),
                        help="hidden layer sizes, comma separated")
    parser.add_argument("--no-norm-reward", action="store_true", help="no reward normalisation")
    parser.add_argument("--eval-freq", type=int, default=DEFAULTS["eval_freq"],
                        help="evaluate every this many environment steps (0: never)")
    parser.add_argument("--eval-episodes", type=int, default=DEFAULTS["eval_episodes"])
    parser.add_argument("--checkpoint-freq", type=int, default=DEFAULTS["checkpoint_freq"],
                        help="write the checkpoint every this many environment steps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--quiet", action="store_true", help="print less")


def training_config_from_args(args: argparse.Namespace) -> dict[str, Any]:
    tc = dict(DEFAULTS)
    tc.update(mode=args.mode, residual=bool(args.residual), seed=int(args.seed),
              n_envs=int(args.n_envs), n_steps=int(args.n_steps),
              n_minibatches=int(args.n_minibatches), n_epochs=int(args.n_epochs),
              learning_rate=float(args.lr), gamma=float(args.gamma),
              ent_coef=float(args.ent_coef), norm_reward=not args.no_norm_reward,
              eval_freq=int(args.eval_freq), eval_episodes=int(args.eval_episodes),
              checkpoint_freq=int(args.checkpoint_freq),
              net_arch=[int(x) for x in str(args.net_arch).split(",") if x.strip()])
    tc["timesteps"] = DEFAULTS["timesteps"] if args.timesteps is None else int(args.timesteps)
    tc["log_std_init"] = tc["residual_log_std_init"] if tc["residual"] else DEFAULTS["log_std_init"]
    return tc


def _validate(tc: dict[str, Any]) -> None:
    if tc["mode"] not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {tc['mode']!r}")
    if not 0 <= tc["seed"] < TRAIN_SEED_LIMIT:
        raise ValueError(f"seed must be in [0, {TRAIN_SEED_LIMIT}), got {tc['seed']}")
    for k in ("timesteps", "n_envs", "n_steps", "n_minibatches", "n_epochs", "eval_episodes"):
        if tc[k] < 1:
            raise ValueError(f"{k} must be positive, got {tc[k]}")
    if not tc["net_arch"]:
        raise ValueError("net_arch must list at least one hidden layer size")


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    import coop_env

    return {"coop_push": coop_env.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "numpy": np.__version__,
            "python": sys.version.split()[0]}


class _Stop:
    """SIGINT/SIGTERM -> stop at the next step (a second signal raises as usual)."""

    def __init__(self) -> None:
        self.requested = False
        self.signal: int | None = None
        self._old: dict[int, Any] = {}

    def _handler(self, signum, frame) -> None:
        if self.requested:
            signal.signal(signum, self._old.get(signum, signal.SIG_DFL))
            raise KeyboardInterrupt
        self.requested, self.signal = True, signum
        print(f"\nsignal {signum}: stopping at the next step and writing the checkpoint",
              file=sys.stderr, flush=True)

    def __enter__(self) -> _Stop:
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handler)
            except ValueError:  # not the main thread
                pass
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def _obs_norm_dict(vn) -> dict[str, Any]:
    return {"obs_mean": vn.obs_rms.mean.astype(np.float64), "obs_var": vn.obs_rms.var.astype(np.float64),
            "clip_obs": float(vn.clip_obs), "epsilon": float(vn.epsilon)}


def save_checkpoint(out: Path, model, venv, meta: dict[str, Any], slots_per_env: int) -> None:
    """Write model.zip, vecnormalize.pkl, normalization.npz and config.json atomically-ish
    (each file written to a temporary name, then renamed)."""
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.tmp.zip")
    (out / "model.tmp.zip").replace(out / "model.zip")
    venv.save(str(out / "vecnormalize.tmp.pkl"))
    (out / "vecnormalize.tmp.pkl").replace(out / "vecnormalize.pkl")
    np.savez(out / "normalization.tmp.npz", obs_mean=venv.obs_rms.mean, obs_var=venv.obs_rms.var,
             obs_count=np.float64(venv.obs_rms.count), ret_mean=venv.ret_rms.mean,
             ret_var=venv.ret_rms.var, ret_count=np.float64(venv.ret_rms.count),
             clip_obs=np.float64(venv.clip_obs), clip_reward=np.float64(venv.clip_reward),
             epsilon=np.float64(venv.epsilon))
    (out / "normalization.tmp.npz").replace(out / "normalization.npz")
    meta = dict(meta)
    meta["sb3_num_timesteps"] = int(model.num_timesteps)
    meta["timesteps_done"] = int(model.num_timesteps) // slots_per_env
    meta["saved_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    with open(out / "config.tmp.json", "w") as f:
        json.dump(meta, f, indent=2)
    (out / "config.tmp.json").replace(out / "config.json")


def _load_normalization(venv, path: Path) -> None:
    with np.load(path, allow_pickle=False) as z:
        venv.obs_rms.mean, venv.obs_rms.var = z["obs_mean"].copy(), z["obs_var"].copy()
        venv.obs_rms.count = float(z["obs_count"])
        venv.ret_rms.mean, venv.ret_rms.var = z["ret_mean"].copy(), z["ret_var"].copy()
        venv.ret_rms.count = float(z["ret_count"])


def train(env_cfg: EnvConfig, tc: dict[str, Any], out: str | Path, resume: bool = False,
          progress_bar: bool = True, verbose: int = 1, name: str | None = None,
          callbacks: list | None = None) -> dict[str, Any]:
    """Train (or resume, when ``resume``) a PPO run in ``out``; returns the final ``config.json``
    contents. ``tc`` is the training config (see :data:`DEFAULTS` and
    :func:`training_config_from_args`); ``callbacks``: extra SB3 callbacks."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CallbackList,
        EvalCallback,
    )
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from .evaluate import aggregate, evaluate_policy_on_seeds
    from .policies import ACTIVATIONS, CTDEPolicy, TrainedPolicy
    from .sb3_vec import CoopPushVecEnv

    _validate(tc)
    out = Path(out)
    torch.set_num_threads(1)  # measured faster than 2 threads for these small MLPs on 2 cores
    mode = tc["mode"]
    meta: dict[str, Any]
    done_env_steps = 0
    if resume:
        with open(out / "config.json") as f:
            meta = json.load(f)
        done_env_steps = int(meta["timesteps_done"])
    else:
        meta = {"name": name or out.name, "env_config": env_cfg.to_dict(), "training": tc,
                "versions": _versions(), "timesteps_done": 0, "sb3_num_timesteps": 0,
                "wall_clock_s": 0.0, "interrupted": False,
                "started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    seed = int(tc["seed"])
    # episodes after a resume come from a fresh stream (still in the training seed range)
    run_seed = seed if not resume else int(
        np.random.SeedSequence([seed, done_env_steps]).generate_state(1)[0]) % TRAIN_SEED_LIMIT
    set_random_seed(run_seed)
    scale = tc["residual_scale"]
    venv0 = CoopPushVecEnv(tc["n_envs"], config=env_cfg, mode=mode, residual=tc["residual"],
                           residual_scale=scale, seed=run_seed)
    spe = venv0.slots_per_env
    venv = VecNormalize(VecMonitor(venv0), norm_obs=tc["norm_obs"], norm_reward=tc["norm_reward"],
                        gamma=tc["gamma"], clip_obs=10.0)
    eval_venv = None
    if tc["eval_freq"] > 0:
        eval_core = CoopPushVecEnv(tc["eval_episodes"], config=env_cfg, mode=mode,
                                   residual=tc["residual"], residual_scale=scale,
                                   seed=VALIDATION_SEED_BASE + seed, fixed_seed=True)
        eval_venv = VecNormalize(VecMonitor(eval_core), training=False, norm_obs=tc["norm_obs"],
                                 norm_reward=False, clip_obs=10.0)
    rollout = tc["n_envs"] * spe * tc["n_steps"]
    batch_size = max(1, rollout // tc["n_minibatches"])
    policy_kwargs = dict(net_arch=dict(pi=tc["net_arch"], vf=tc["net_arch"]),
                         activation_fn=ACTIVATIONS[tc["activation"]],
                         log_std_init=tc["log_std_init"])
    policy: Any = "MlpPolicy"
    if mode == "ctde":
        policy = CTDEPolicy
        policy_kwargs["actor_obs_dim"] = venv0.obs_dim
    model = PPO(policy, venv, learning_rate=tc["learning_rate"], n_steps=tc["n_steps"],
                batch_size=batch_size, n_epochs=tc["n_epochs"], gamma=tc["gamma"],
                gae_lambda=tc["gae_lambda"], clip_range=tc["clip_range"], ent_coef=tc["ent_coef"],
                vf_coef=tc["vf_coef"], max_grad_norm=tc["max_grad_norm"],
                policy_kwargs=policy_kwargs, tensorboard_log=str(out / "tb"), seed=run_seed,
                verbose=0, device="cpu")
    if resume:
        model.set_parameters(str(out / "model.zip"), exact_match=True, device="cpu")
        model.num_timesteps = int(meta["sb3_num_timesteps"])
        _load_normalization(venv, out / "normalization.npz")
    total_env_steps = int(tc["timesteps"])
    total_sb3 = total_env_steps * spe
    remaining = total_sb3 - model.num_timesteps
    meta["interrupted"] = False
    out.mkdir(parents=True, exist_ok=True)
    if remaining <= 0:
        if verbose:
            print(f"{out}: already at {meta['timesteps_done']} of {total_env_steps} steps")
        return meta

    eval_log = out / "eval_log.csv"
    val_seeds = validation_seeds(seed, tc["eval_episodes"])

    def metrics_eval() -> dict[str, float]:
        pol = TrainedPolicy(model.policy, mode, env_cfg, len(val_seeds),
                            obs_norm=_obs_norm_dict(venv) if tc["norm_obs"] else None,
                            residual=tc["residual"], residual_scale=scale)
        model.policy.set_training_mode(False)
        eps = evaluate_policy_on_seeds(pol, env_cfg, val_seeds)["episodes"]
        return {k: v["mean"] for k, v in aggregate(eps, bootstrap=0).items()}

    t_start = time.time()
    wall0 = float(meta.get("wall_clock_s", 0.0))

    class Metrics(BaseCallback):
        """After each EvalCallback evaluation: DESIGN.md metrics on the validation seeds."""

        def _on_step(self) -> bool:
            m = metrics_eval()
            ev = self.parent
            row = {"env_steps": self.num_timesteps // spe, "sb3_timesteps": self.num_timesteps,
                   "wall_clock_s": round(wall0 + time.time() - t_start, 2),
                   "eval_return_sb3": float(ev.last_mean_reward), **m}
            new = not eval_log.exists()
            with open(eval_log, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(row))
                if new:
                    w.writeheader()
                w.writerow(row)
            for k in ("rms_pos_err", "rms_theta_err", "mean_max_normal", "success", "return"):
                self.logger.record(f"eval/{k}", m[k])
            return True

    class Control(BaseCallback):
        """Stops on a signal and writes periodic checkpoints."""

        def __init__(self, stop: _Stop):
            super().__init__()
            self.stop = stop
            self.next_ckpt = model.num_timesteps + tc["checkpoint_freq"] * spe

        def _on_step(self) -> bool:
            if self.stop.requested:
                return False
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += tc["checkpoint_freq"] * spe
                meta["wall_clock_s"] = wall0 + time.time() - t_start
                save_checkpoint(out, model, venv, meta, spe)
            return True

    with _Stop() as stop:
        cbs: list[BaseCallback] = [Control(stop), *(callbacks or [])]
        if eval_venv is not None:
            cbs.append(EvalCallback(
                eval_venv, n_eval_episodes=tc["eval_episodes"] * spe,
                eval_freq=max(1, tc["eval_freq"] // tc["n_envs"]), log_path=str(out),
                deterministic=True, verbose=0, callback_after_eval=Metrics()))
        if verbose:
            print(f"training {meta['name']}: mode={mode} residual={tc['residual']} "
                  f"task={env_cfg.task} preset={env_cfg.preset} seed={seed} "
                  f"steps {model.num_timesteps // spe}->{total_env_steps} -> {out}", flush=True)
        model.learn(remaining, callback=CallbackList(cbs), tb_log_name="PPO",
                    reset_num_timesteps=not resume, progress_bar=progress_bar)
        meta["interrupted"] = bool(stop.requested)
        meta["signal"] = stop.signal
        meta["wall_clock_s"] = wall0 + time.time() - t_start
        save_checkpoint(out, model, venv, meta, spe)
    if verbose:
        state = "interrupted" if meta["interrupted"] else "done"
        print(f"{state}: {model.num_timesteps // spe} environment steps "
              f"({meta['wall_clock_s']:.0f} s); checkpoint in {out}", flush=True)
    with open(out / "config.json") as f:
        return json.load(f)


def run(args: argparse.Namespace) -> int:
    try:
        return _run(args)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"coop-push train: error: {e}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    if args.resume:
        if not (Path(args.resume) / "config.json").exists():
            raise FileNotFoundError(f"--resume {args.resume}: no config.json of a run there")
        out = Path(args.resume)
        with open(out / "config.json") as f:
            meta = json.load(f)
        tc = meta["training"]
        if args.timesteps is not None:
            tc["timesteps"] = int(args.timesteps)
            meta["training"] = tc
            with open(out / "config.json", "w") as f:
                json.dump(meta, f, indent=2)
        cfg = make_config(**meta["env_config"])
        res = train(cfg, tc, out, resume=True, progress_bar=not args.no_progress,
                    verbose=0 if args.quiet else 1)
    else:
        cfg = env_config_from_args(args)
        tc = training_config_from_args(args)
        out = Path(args.out or (f"runs/{tc['mode']}{'-residual' if tc['residual'] else ''}-"
                                f"{cfg.task}-{cfg.preset}-s{tc['seed']}"))
        if (out / "config.json").exists():
            raise SystemExit(f"{out} already holds a run; use --resume {out} or another --out")
        res = train(cfg, tc, out, progress_bar=not args.no_progress,
                    verbose=0 if args.quiet else 1)
    if res.get("interrupted"):
        return 128 + int(res.get("signal") or signal.SIGINT)  # 130 SIGINT, 143 SIGTERM
    return 0
