"""``coop-push rllib``: RLlib PPO (new API stack) on ``coop_env.parallel_env``, locally or on a
Ray cluster.

Reads top to bottom: parse -> connect to Ray (:func:`connect`: an embedded local Ray by default,
an existing cluster with ``--address``) -> build the ``PPOConfig`` (:func:`ppo_config`) on the
PettingZoo env through RLlib's ``ParallelPettingZooEnv`` wrapper -> ``algo.train()`` until
``--timesteps`` environment steps -> checkpoint.

Modes: ``shared`` maps every finger to one RLModule (parameter sharing; the observation carries
the one-hot finger index), ``independent`` gives each finger its own module (independent PPO).
Budget: ``--timesteps`` counts environment steps (RLlib's ``num_env_steps_sampled_lifetime``),
as ``coop-push train`` does.

Hyperparameters follow ``coop-push train`` where RLlib has the same knob (lr 3e-4, gamma 0.99,
GAE lambda 0.95, clip 0.2, 10 epochs, value-loss weight 0.5, gradient clip 0.5, no entropy
bonus, separate actor and critic MLPs of two tanh layers of 128). The train batch is 4096
environment steps per iteration (the SB3 rollout of 16 envs x 256 steps), in minibatches of
512. No observation filter: the observations are already scaled (``coop_env.parallel``).

Seeding: RLlib seeds an env runner's envs with ``seed + worker_index`` plus the vector index,
so the streams of neighbouring runners overlap. Here every env instance seeds itself on its
first reset from ``SeedSequence([seed, worker_index, vector_index])`` (:func:`env_seed`) and
ignores the seed RLlib passes; RLlib's own ``seed`` (numpy/torch on each runner) is set to the
same ``--seed``. Runs with the same ``--seed`` and ``--num-env-runners`` sample the same
episodes.

Run directory (``--out DIR``): ``config.json`` (env config ``cfg.to_dict()``, training config
with ``"framework": "rllib"``, versions, steps done) and ``checkpoints/<step>-<id>/rllib/`` (the
RLlib checkpoint of ``algo.save_to_path``), committed as a whole by
:func:`train.checkpoint.commit`; ``progress.csv`` (one row per iteration). SIGINT/SIGTERM stop
after the current iteration and write the checkpoint; ``--resume DIR`` rebuilds the algorithm
from ``config.json`` and restores the checkpoint (``algo.restore_from_path``). RLlib
checkpoints are pickles: load only trusted ones.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig, make_config
from coop_env.layout import agent_names
from train.runs.checkpoint import append_csv_row

MODES = ("shared", "independent")
#: subdirectory of a checkpoint directory holding RLlib's own checkpoint
RLLIB_DIR = "rllib"
ENV_NAME = "coop_push_parallel"
#: seconds a connection to --address may take before it is refused
CONNECT_TIMEOUT_S = 5.0

DEFAULTS: dict[str, Any] = {
    "framework": "rllib",
    "algorithm": "PPO",
    "timesteps": 500_000,
    "num_env_runners": 1,
    "num_envs_per_env_runner": 1,
    "train_batch_size": 4096,
    "minibatch_size": 512,
    "num_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.99,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
    "net_arch": [128, 128],
    "activation": "tanh",
    "checkpoint_freq": 100_000,
}

__all__ = ["add_arguments", "run", "train", "connect", "ppo_config", "env_seed",
           "load_rllib_policy", "RLlibPolicy", "MODES", "DEFAULTS", "module_ids"]


# ----------------------------------------------------------------------------- env and seeding
def env_seed(seed: int, worker_index: int, vector_index: int) -> int:
    """Seed of the env ``vector_index`` of env runner ``worker_index`` (0: the local runner) of a
    run seeded ``seed``: distinct streams per runner and env, below the validation and test seed
    ranges (< 2**32 < 1e10)."""
    ss = np.random.SeedSequence([int(seed), int(worker_index), int(vector_index)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


_INSTANCES: dict[int, int] = {}


def _make_env(ctx: Any):
    """RLlib env creator: ``ParallelPettingZooEnv`` around ``coop_env.parallel_env`` that seeds
    itself (module docstring)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    import coop_env

    worker = int(getattr(ctx, "worker_index", 0) or 0)
    n = _INSTANCES.get(worker, 0)
    _INSTANCES[worker] = n + 1
    vector = n % max(1, int(ctx.get("num_envs", 1)))

    class SeededParallelPettingZooEnv(ParallelPettingZooEnv):
        def __init__(self) -> None:
            super().__init__(coop_env.parallel_env(config=make_config(**ctx["env_config"])))
            # a fixed order (the wrapper fills agents from a set)
            self.agents = list(self.par_env.possible_agents)
            self.possible_agents = list(self.par_env.possible_agents)
            self.seed_ = env_seed(ctx["seed"], worker, vector)
            self._seeded = False

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            first, self._seeded = not self._seeded, True
            return super().reset(seed=self.seed_ if first else None, options=options)

    return SeededParallelPettingZooEnv()


def module_ids(mode: str, n_fingers: int) -> list[str]:
    """RLModule ids: ``["shared"]`` or one per finger (``finger_i``)."""
    if mode == "shared":
        return ["shared"]
    if mode == "independent":
        return agent_names(n_fingers)
    raise ValueError(f"mode must be one of {MODES}, got {mode!r}")


def _map_shared(agent_id, episode=None, **kw) -> str:
    return "shared"


def _map_independent(agent_id, episode=None, **kw) -> str:
    return str(agent_id)


def ppo_config(env_cfg: EnvConfig, tc: dict[str, Any]):
    """The RLlib ``PPOConfig`` of a run (new API stack, multi-agent)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, _make_env)
    mids = module_ids(tc["mode"], env_cfg.n_fingers)
    mapping = _map_shared if tc["mode"] == "shared" else _map_independent
    model = DefaultModelConfig(fcnet_hiddens=list(tc["net_arch"]),
                               fcnet_activation=tc["activation"], vf_share_layers=False)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"env_config": env_cfg.to_dict(), "seed": int(tc["seed"]),
                                           "num_envs": int(tc["num_envs_per_env_runner"])},
                     disable_env_checking=True)
        .env_runners(num_env_runners=int(tc["num_env_runners"]),
                     num_envs_per_env_runner=int(tc["num_envs_per_env_runner"]),
                     num_cpus_per_env_runner=1, rollout_fragment_length="auto",
                     # RLlib drops samples that take longer (60 s by default) on a busy machine
                     sample_timeout_s=3600.0,
                     # RLlib 2.60 converts every finished episode of a sample again at each
                     # step: quadratic in the number of (early, short) episodes per batch
                     episodes_to_numpy=False)
        .learners(num_learners=0)
        .multi_agent(policies=set(mids), policy_mapping_fn=mapping)
        .rl_module(rl_module_spec=MultiRLModuleSpec(
            rl_module_specs={m: RLModuleSpec(model_config=model) for m in mids}))
        .training(lr=tc["learning_rate"], gamma=tc["gamma"], lambda_=tc["gae_lambda"],
                  clip_param=tc["clip_range"], entropy_coeff=tc["ent_coef"],
                  vf_loss_coeff=tc["vf_coef"], grad_clip=tc["max_grad_norm"],
                  num_epochs=tc["num_epochs"], train_batch_size_per_learner=tc["train_batch_size"],
                  minibatch_size=tc["minibatch_size"], vf_clip_param=float("inf"))
        .fault_tolerance(restart_failed_env_runners=True, max_num_env_runner_restarts=100)
        .debugging(seed=int(tc["seed"]), log_level="ERROR")
        .reporting(min_sample_timesteps_per_iteration=0)
    )


# ----------------------------------------------------------------------------- Ray connection
def check_address(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """``ValueError`` naming ``address`` unless a TCP connection to it opens within ``timeout``
    seconds (``ray.init`` itself retries for a long time on a wrong address)."""
    a = address.removeprefix("ray://")
    host, sep, port = a.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"--address must be HOST:PORT (or ray://HOST:PORT, or auto), got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as e:
        raise ValueError(f"--address {address}: no Ray cluster reachable there within {timeout:g} s "
                         f"({e.strerror or e})") from None
    if os.environ.get("RAY_USE_TLS", "0") not in ("0", ""):
        return
    import grpc  # a Ray dependency; the GCS (and the Ray client server) speak gRPC

    channel = grpc.insecure_channel(f"{host}:{port}")
    try:
        grpc.channel_ready_future(channel).result(timeout=timeout)
    except grpc.FutureTimeoutError:
        raise ValueError(f"--address {address}: something listens there but it is not a Ray "
                         f"cluster (no gRPC answer within {timeout:g} s)") from None
    finally:
        channel.close()


def _is_loopback(address: str) -> bool:
    host = address.removeprefix("ray://").rpartition(":")[0]
    return host in ("127.0.0.1", "localhost", "::1", "[::1]")


def connect(address: str | None = None, num_cpus: int | None = None, quiet: bool = True) -> None:
    """Start an embedded local Ray (``address`` None; bound to 127.0.0.1, no dashboard) or join
    the cluster at ``address`` (``HOST:PORT``, ``ray://HOST:PORT`` or ``auto``). A wrong or
    unreachable address fails within seconds with ``ValueError`` naming it."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage reports leave the machine
    if address is None or _is_loopback(address):
        # Ray rewrites loopback addresses to the host's outward IP (services.
        # resolve_ip_for_localhost) unless its cluster mode is off: keep 127.0.0.1 so that the
        # embedded Ray binds to it, and a cluster bound to 127.0.0.1 is reachable
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    if address is not None and address != "auto":
        check_address(address)
        # bounded connection attempts: Ray's defaults retry for minutes on a wrong address
        os.environ.setdefault("RAY_gcs_rpc_server_connect_timeout_s", str(int(CONNECT_TIMEOUT_S)))
        os.environ.setdefault("RAY_py_gcs_connect_timeout_s", str(int(CONNECT_TIMEOUT_S)))
        os.environ.setdefault("RAY_gcs_server_port_wait_time_s", "2")
    import ray
    from ray._private import ray_constants

    if ray.is_initialized():
        return
    if address is None or _is_loopback(address):
        ray_constants.ENABLE_RAY_CLUSTER = False  # (see above) if ray was imported before
    kw: dict[str, Any] = dict(log_to_driver=not quiet, configure_logging=True,
                              logging_level="ERROR")
    if address is None:
        # "local": a new Ray of our own, never a cluster that happens to run on this machine
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False,
                 _node_ip_address="127.0.0.1", **kw)
        return
    t0 = time.time()
    try:
        ray.init(address=address, **kw)
    except (ConnectionError, RuntimeError, TimeoutError, ValueError) as e:
        raise ValueError(f"--address {address}: could not join a Ray cluster there within "
                         f"{time.time() - t0:.0f} s ({str(e).splitlines()[0] if str(e) else e!r})") from None


# ----------------------------------------------------------------------------- training
def _versions() -> dict[str, str]:
    import gymnasium
    import ray
    import torch

    import coop_env

    return {"coop_push": coop_env.__version__, "ray": ray.__version__, "torch": torch.__version__,
            "gymnasium": gymnasium.__version__, "numpy": np.__version__,
            "python": sys.version.split()[0]}


def _validate(tc: dict[str, Any]) -> None:
    from train.config.settings import TRAIN_SEED_LIMIT

    if tc["mode"] not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {tc['mode']!r}")
    if not 0 <= int(tc["seed"]) < TRAIN_SEED_LIMIT:
        raise ValueError(f"seed must be in [0, {TRAIN_SEED_LIMIT}), got {tc['seed']}")
    for k in ("timesteps", "train_batch_size", "minibatch_size", "num_epochs",
              "num_envs_per_env_runner", "checkpoint_freq"):
        if int(tc[k]) < 1:
            raise ValueError(f"{k} must be positive, got {tc[k]}")
    if int(tc["num_env_runners"]) < 0:
        raise ValueError(f"num_env_runners must be >= 0, got {tc['num_env_runners']}")
    if not tc["net_arch"]:
        raise ValueError("net_arch must list at least one hidden layer size")


def save(out: Path, algo, meta: dict[str, Any]):
    """Commit ``algo``'s checkpoint and ``meta`` as one whole checkpoint of ``out``."""
    from train.runs.checkpoint import commit

    return commit(out, lambda d: algo.save_to_path(str((d / RLLIB_DIR).resolve())), meta,
                  int(meta["timesteps_done"]))


def train(env_cfg: EnvConfig, tc: dict[str, Any], out: str | Path, resume: bool = False,
          verbose: int = 1, name: str | None = None, on_checkpoint=None) -> dict[str, Any]:
    """Train (or resume) an RLlib PPO run in ``out`` on the connected Ray (:func:`connect`;
    started locally if not); returns the final ``config.json`` contents. ``on_checkpoint(dir,
    meta)`` is called after every committed checkpoint (Ray Tune reporting)."""
    import ray

    from train.learners.sb3.training import _Stop
    from train.runs.checkpoint import latest

    tc = {**DEFAULTS, **tc}
    _validate(tc)
    out = Path(out).resolve()
    if not ray.is_initialized():
        connect(None)
    if resume:
        meta, ckpt = latest(out)
        tc = {**DEFAULTS, **meta["training"], "timesteps": int(tc["timesteps"])}
        meta["training"] = tc
    else:
        meta = {"name": name or out.name, "env_config": env_cfg.to_dict(), "training": tc,
                "versions": _versions(), "timesteps_done": 0, "iterations": 0,
                "wall_clock_s": 0.0, "interrupted": False,
                "started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    done0 = int(meta["timesteps_done"])
    total = int(tc["timesteps"])
    out.mkdir(parents=True, exist_ok=True)
    if done0 >= total:
        if verbose:
            print(f"{out}: already at {done0} of {total} steps")
        return meta
    algo = ppo_config(env_cfg, tc).build_algo()
    try:
        if resume:
            algo.restore_from_path(str((ckpt / RLLIB_DIR).resolve()))
        t0, wall0 = time.time(), float(meta.get("wall_clock_s", 0.0))
        next_ckpt = done0 + int(tc["checkpoint_freq"])
        progress = out / "progress.csv"
        if verbose:
            print(f"training {meta['name']}: rllib mode={tc['mode']} task={env_cfg.task} "
                  f"preset={env_cfg.preset} seed={tc['seed']} runners={tc['num_env_runners']} "
                  f"steps {done0}->{total} -> {out}", flush=True)
        with _Stop() as stop:
            done, idle = done0, 0
            while done < total and not stop.requested:
                it0 = time.time()
                res = algo.train()
                n = _iter_steps(res)  # this iteration's env steps (all runners)
                done += n
                idle = 0 if n else idle + 1
                if idle >= 10:
                    raise RuntimeError(f"{out}: 10 iterations in a row sampled nothing (env runners "
                                       "lost and not restarted?)")
                meta["iterations"] = int(meta.get("iterations", 0)) + 1
                meta["timesteps_done"] = done
                meta["wall_clock_s"] = wall0 + time.time() - t0
                _progress_row(progress, res, done, meta, time.time() - it0)
                if done >= next_ckpt and done < total and not stop.requested:
                    next_ckpt += int(tc["checkpoint_freq"])
                    d = save(out, algo, meta)
                    if on_checkpoint is not None:
                        on_checkpoint(d, meta)
            meta["interrupted"] = bool(stop.requested)
            meta["signal"] = stop.signal
            meta["wall_clock_s"] = wall0 + time.time() - t0
            d = save(out, algo, meta)
            if on_checkpoint is not None:
                on_checkpoint(d, meta)
    finally:
        algo.stop()
    if verbose:
        state = "interrupted" if meta["interrupted"] else "done"
        print(f"{state}: {meta['timesteps_done']} environment steps ({meta['wall_clock_s']:.0f} s); "
              f"checkpoint in {out}", flush=True)
    return latest(out)[0]


def _iter_steps(res: dict[str, Any]) -> int:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED

    return int(res.get(ENV_RUNNER_RESULTS, {}).get(NUM_ENV_STEPS_SAMPLED, 0) or 0)


def _progress_row(path: Path, res: dict[str, Any], done: int, meta: dict[str, Any],
                  dt: float) -> None:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, EPISODE_RETURN_MEAN

    er = res.get(ENV_RUNNER_RESULTS, {})
    steps = _iter_steps(res)
    row = {"iteration": meta["iterations"], "env_steps": done, "iteration_env_steps": steps,
           "env_steps_per_s": round(steps / dt, 1) if dt > 0 else float("nan"),
           "wall_clock_s": round(meta["wall_clock_s"], 2),
           "episode_return_mean": er.get(EPISODE_RETURN_MEAN, float("nan")),
           "num_healthy_env_runners": res.get("num_healthy_workers",
                                              res.get("num_healthy_env_runners", ""))}
    append_csv_row(path, row)


# ----------------------------------------------------------------------------- loading
class RLlibPolicy:
    """A trained RLlib run as a batched policy (``act_batch(obs, state) -> (B, N, 2)``):
    deterministic actions (the Gaussian mean of each finger's module, clipped to [-1, 1])."""

    def __init__(self, modules: dict[str, Any], mode: str, config: EnvConfig, num_envs: int = 1,
                 name: str = "rllib"):
        self.modules = modules
        self.mode = mode
        self.config = config
        self.num_envs = int(num_envs)
        self.n_agents = config.n_fingers
        self.agents = agent_names(self.n_agents)
        self.name = name

    def reset(self, env_ids: Any = None) -> None:
        pass

    def _mean(self, module, x: np.ndarray) -> np.ndarray:
        import torch
        from ray.rllib.core import Columns

        with torch.no_grad():
            out = module.forward_inference({Columns.OBS: torch.as_tensor(x, dtype=torch.float32)})
            dist = module.get_inference_action_dist_cls().from_logits(out[Columns.ACTION_DIST_INPUTS])
            return dist.to_deterministic().sample().cpu().numpy()

    def act_batch(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        B, N, D = obs.shape
        if self.mode == "shared":
            a = self._mean(self.modules["shared"], obs.reshape(B * N, D)).reshape(B, N, 2)
        else:
            a = np.stack([self._mean(self.modules[ag], obs[:, i]) for i, ag in
                          enumerate(self.agents)], axis=1)
        return np.clip(a, -1.0, 1.0).astype(float)

    def act(self, observations: dict[str, np.ndarray], state: np.ndarray) -> dict[str, np.ndarray]:
        obs = np.stack([observations[a] for a in self.agents])[None]
        acts = self.act_batch(obs, np.asarray(state)[None])[0]
        return {a: acts[i] for i, a in enumerate(self.agents)}


def load_rllib_policy(meta: dict[str, Any], ckpt: Path, config: EnvConfig, num_envs: int = 1,
                      name: str = "rllib") -> RLlibPolicy:
    """The RLModules of an RLlib checkpoint directory (``RLModule.from_checkpoint``, which
    unpickles: trusted checkpoints only) as a batched policy."""
    try:
        from ray.rllib.core.rl_module.rl_module import RLModule
    except ImportError as e:
        raise ValueError(f"{ckpt} is an RLlib run; loading it needs ray[rllib] "
                         "(pip install coop-push[ray])") from e
    import logging

    mode = meta["training"]["mode"]
    root = Path(ckpt) / RLLIB_DIR / "learner_group" / "learner" / "rl_module"
    print(f"warning: {name} is an RLlib checkpoint; loading it unpickles its files, which can run "
          "arbitrary code: evaluate only checkpoints you trust", file=sys.stderr, flush=True)
    mods = {}
    quiet = logging.getLogger("ray.rllib")
    level = quiet.level
    quiet.setLevel(logging.ERROR)  # RLlib's own deprecation notices on loading
    try:
        for mid in module_ids(mode, config.n_fingers):
            m = RLModule.from_checkpoint(str((root / mid).resolve()))
            m.eval()
            mods[mid] = m
    finally:
        quiet.setLevel(level)
    return RLlibPolicy(mods, mode, config, num_envs, name=name)


# ----------------------------------------------------------------------------- command line
def _env_config(args: argparse.Namespace) -> EnvConfig:
    from coop_env.config import env_config_from_args

    return env_config_from_args(args)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mode", choices=MODES, default="shared",
                        help="shared (one module for every finger) or independent (one per finger)")
    parser.add_argument("--timesteps", type=int, default=None,
                        help=f"environment steps to train (default {DEFAULTS['timesteps']})")
    parser.add_argument("--seed", type=int, default=0, help="training seed (0 <= S < 1e6)")
    parser.add_argument("--out", default=None, help="run directory (default runs/rllib-MODE-TASK-PRESET-sS)")
    parser.add_argument("--resume", default=None, metavar="DIR",
                        help="continue the RLlib run in DIR to its stored (or the given) total steps")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join (HOST:PORT, ray://HOST:PORT or auto); default: "
                             "an embedded local Ray on 127.0.0.1")
    parser.add_argument("--num-env-runners", type=int, default=DEFAULTS["num_env_runners"],
                        help="remote env runners (one CPU each; 0: sample in the driver)")
    parser.add_argument("--num-envs-per-env-runner", type=int,
                        default=DEFAULTS["num_envs_per_env_runner"])
    from coop_env.config import add_env_arguments

    add_env_arguments(parser)  # the env flags of coop-push train
    parser.add_argument("--train-batch-size", type=int, default=DEFAULTS["train_batch_size"],
                        help="environment steps per PPO iteration")
    parser.add_argument("--minibatch-size", type=int, default=DEFAULTS["minibatch_size"])
    parser.add_argument("--num-epochs", type=int, default=DEFAULTS["num_epochs"])
    parser.add_argument("--lr", type=float, default=DEFAULTS["learning_rate"])
    parser.add_argument("--net-arch", default=",".join(map(str, DEFAULTS["net_arch"])),
                        help="hidden layer sizes, comma separated")
    parser.add_argument("--checkpoint-freq", type=int, default=DEFAULTS["checkpoint_freq"],
                        help="write the checkpoint every this many environment steps")
    parser.add_argument("--quiet", action="store_true", help="print less")


def training_config_from_args(args: argparse.Namespace) -> dict[str, Any]:
    tc = dict(DEFAULTS)
    tc.update(mode=args.mode, seed=int(args.seed), num_env_runners=int(args.num_env_runners),
              num_envs_per_env_runner=int(args.num_envs_per_env_runner),
              train_batch_size=int(args.train_batch_size), minibatch_size=int(args.minibatch_size),
              num_epochs=int(args.num_epochs), learning_rate=float(args.lr),
              checkpoint_freq=int(args.checkpoint_freq),
              net_arch=[int(x) for x in str(args.net_arch).split(",") if x.strip()])
    if args.timesteps is not None:
        tc["timesteps"] = int(args.timesteps)
    return tc


def resume_dir(path: str | Path, framework: str | None = None) -> dict[str, Any]:
    """The ``config.json`` of the run directory ``path`` to resume; ``ValueError`` saying what
    was expected otherwise (``framework``: ``rllib`` or ``sb3`` runs only)."""
    from train.runs.checkpoint import is_run_dir, read_meta

    if not Path(path).is_dir() or not is_run_dir(path):
        raise ValueError(f"--resume {path}: not a run directory (expected a directory with the "
                         "config.json of a coop-push train or coop-push rllib run)")
    meta = read_meta(path)
    fw = meta["training"].get("framework", "sb3")
    if framework is not None and fw != framework:
        raise ValueError(f"--resume {path}: a {fw} run, expected a {framework} run "
                         f"(resume it with coop-push {'rllib' if fw == 'rllib' else 'train'})")
    return meta


def run(args: argparse.Namespace) -> int:
    try:
        if args.resume:
            meta = resume_dir(args.resume, "rllib")
            out = Path(args.resume)
            cfg = make_config(**meta["env_config"])
            tc = dict(meta["training"])
            if args.timesteps is not None:
                tc["timesteps"] = int(args.timesteps)
            resume = True
        else:
            cfg = _env_config(args)
            tc = training_config_from_args(args)
            _validate(tc)
            out = Path(args.out or f"runs/rllib-{tc['mode']}-{cfg.task}-{cfg.preset}-s{tc['seed']}")
            if (out / "config.json").exists():
                raise ValueError(f"{out} already holds a run; use --resume {out} or another --out")
            resume = False
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ValueError("coop-push rllib needs ray[rllib] (pip install coop-push[ray])") from None
        connect(args.address, quiet=args.quiet)
        res = train(cfg, tc, out, resume=resume, verbose=0 if args.quiet else 1)
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"coop-push rllib: error: {e}", file=sys.stderr)
        return 2
    finally:
        _shutdown()
    if res.get("interrupted"):
        return 128 + int(res.get("signal") or signal.SIGINT)
    return 0


def _shutdown() -> None:
    try:
        import ray
    except ImportError:
        return
    if ray.is_initialized():
        ray.shutdown()
