"""``coop-push train``: PPO (Stable-Baselines3) in shared, centralized or CTDE mode, optionally
residual on the paper's planner, with finger actions or (centralized) the object wrench.

Reads top to bottom: parse (:class:`train.config.TrainConfig`, env flags from
:mod:`coop_env.config`) -> build the training VecEnv (:class:`train.sb3_vec.CoopPushVecEnv` on one
batched core, wrapped in ``VecMonitor`` and ``VecNormalize``) -> ``LeanPPO`` (SB3 PPO) -> ``learn`` with
the evaluation and checkpoint callbacks -> checkpoint.

Budget: ``--timesteps`` counts *environment* steps (control periods of one simulated
environment), the same for every mode. SB3 counts slot steps, so in ``shared`` and ``ctde``
modes SB3's ``num_timesteps`` is ``N`` times larger (one sample per agent); both are stored.

The default recipe (``--recipe fast``, every setting documented in :class:`train.config.TrainConfig`)
is massively parallel PPO in the Brax / Isaac Gym / rl_games style on the one batched core: 128
environments x 32-step rollouts (4096 samples per update), 4 minibatches of 1024, 5 epochs,
learning rate 1e-3. ``--recipe legacy`` is the earlier MAPPO-style recipe (16 environments x 256
steps, 8 minibatches of 512, 10 epochs, learning rate 3e-4). The rest of the PPO core (gamma
0.99, gae_lambda 0.95, clip 0.2, vf_coef 0.5, max_grad_norm 0.5, ent_coef 0) is the PPO paper's
MuJoCo setting (Schulman et al. 2017, Table 3), which is also SB3's; observation and reward
normalisation (``VecNormalize``, clip 10) is rl-baselines3-zoo's ``normalize: true``. Why these
numbers: the learner (forward and backward passes of the two 128x128 networks) is the cost of
training on CPU, so the update work per sample (epochs, and minibatch size, since small
minibatches use the CPU less well) sets the throughput; but on this task fewer gradient steps
per sample also learn less per sample (single-seed pilots: with 2048-sample minibatches at
learning rate 3e-4 the error was still 16 times the planner's at 300k environment steps, where
the legacy recipe had nearly reached it; 64-wide networks trailed the legacy curve throughout).
The default
halves the passes and doubles the minibatch of the legacy recipe and raises the learning rate to
compensate; ``coop-push bench --train --recipes fast legacy --curves PNG`` shows both recipes'
learning curves against environment steps and wall clock. ``--overlap`` (``--recipe fast-overlap``)
collects the next rollout in a second process during each update (:mod:`train.overlap`).

SB3 overhead removed (profiled with cProfile; see ``coop-push bench --train``):
``LeanPPO`` collects rollouts like SB3's ``OnPolicyAlgorithm.collect_rollouts`` but
bootstraps the value of all time-limit truncated slots in one batched call instead of one
forward pass per slot, and skips the per-slot Python loops of the episode-info buffer on steps
where no episode ended; evaluation on the held-out validation seeds runs our evaluation protocol
once (no second pass through SB3's ``EvalCallback``) and its time is kept out of the training
wall clock (``train_wall_s`` in ``eval_log.csv``); Adam runs fused (one kernel for all parameters;
SB3's default loops over the parameter tensors, measured 4-10x slower per optimizer step);
torch runs ``torch_threads`` threads (1) and the simulator ``sim_threads`` (1).

Checkpoints (``--out DIR``): ``model.zip`` (SB3), ``vecnormalize.pkl`` (SB3's VecNormalize
pickle, for SB3 users), ``normalization.npz`` (the same statistics as plain arrays, what we load),
``config.json`` (env config ``cfg.to_dict()``, training config ``TrainConfig.to_dict()``,
versions, timesteps done), ``eval_log.csv`` (periodic evaluation on held-out seeds with the
metrics of docs/design.md), ``evaluations.npz`` (the ``EvalCallback`` layout: ``timesteps``,
``results``, ``ep_lengths``), ``tb/`` (TensorBoard). SIGINT/SIGTERM stop the training at the
next step and write the checkpoint; ``--resume DIR`` continues to the stored total
(``reset_num_timesteps=False``, same TensorBoard run). Resuming rebuilds PPO from ``config.json``
and loads weights with ``torch.load(weights_only=True)``; nothing is unpickled.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from coop_env import EnvConfig, make_config
from coop_env.config import add_env_arguments, env_config_from_args
from train.config.settings import (
    MODES,
    TRAIN_SEED_LIMIT,
    VALIDATION_SEED_BASE,
    TrainConfig,
    add_train_arguments,
    method_name,
    train_config_from_args,
    validation_seeds,
)
from train.runs.checkpoint import append_csv_row

__all__ = ["add_arguments", "run", "train", "run_dir_name", "MODES", "TRAIN_SEED_LIMIT",
           "VALIDATION_SEED_BASE", "validation_seeds"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_train_arguments(parser)
    add_env_arguments(parser)
    g = parser.add_argument_group("run")
    g.add_argument("--out", default=None,
                   help="run directory (default runs/MODE[-wrench][-residual]-TASK-PRESET-sSEED)")
    g.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the run in DIR to its stored total number of steps "
                        "(or to --timesteps)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    g.add_argument("--quiet", action="store_true", help="print less")


def run_dir_name(tc: TrainConfig, cfg: EnvConfig) -> str:
    """Default run directory: ``runs/METHOD-TASK-PRESET-sSEED`` (:func:`train.config.method_name`)."""
    return f"runs/{method_name(tc.mode, tc.action, tc.residual)}-{cfg.task}-{cfg.preset}-s{tc.seed}"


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


@contextlib.contextmanager
def training_threads(tc: TrainConfig) -> Iterator[None]:
    """Run the block with ``tc.torch_threads`` torch threads and ``tc.sim_threads`` simulator
    (numba) threads (at most the ``NUMBA_NUM_THREADS`` numba started with); both restored after."""
    import numba
    import torch

    old_torch, old_sim = torch.get_num_threads(), numba.get_num_threads()
    try:
        torch.set_num_threads(tc.torch_threads)
        numba.set_num_threads(min(tc.sim_threads, numba.config.NUMBA_NUM_THREADS))
        yield
    finally:
        torch.set_num_threads(old_torch)
        numba.set_num_threads(old_sim)


def _obs_norm_dict(vn) -> dict[str, Any]:
    return {"obs_mean": vn.obs_rms.mean.astype(np.float64), "obs_var": vn.obs_rms.var.astype(np.float64),
            "clip_obs": float(vn.clip_obs), "epsilon": float(vn.epsilon)}


def save_checkpoint(out: Path, model, venv, meta: dict[str, Any], slots_per_env: int) -> None:
    """Write model.zip, vecnormalize.pkl, normalization.npz and config.json as one whole
    checkpoint (:func:`train.checkpoint.commit`: a kill at any moment leaves the last complete
    one loadable)."""
    from train.runs.checkpoint import commit

    def write(d: Path) -> None:
        model.save(d / "model.zip")
        venv.save(str(d / "vecnormalize.pkl"))
        np.savez(d / "normalization.npz", obs_mean=venv.obs_rms.mean, obs_var=venv.obs_rms.var,
                 obs_count=np.float64(venv.obs_rms.count), ret_mean=venv.ret_rms.mean,
                 ret_var=venv.ret_rms.var, ret_count=np.float64(venv.ret_rms.count),
                 clip_obs=np.float64(venv.clip_obs), clip_reward=np.float64(venv.clip_reward),
                 epsilon=np.float64(venv.epsilon))

    meta.update(sb3_num_timesteps=int(model.num_timesteps),
                timesteps_done=int(model.num_timesteps) // slots_per_env)
    commit(out, write, meta, meta["timesteps_done"],
           top_level=("model.zip", "vecnormalize.pkl", "normalization.npz"))


def normalization_state(vn) -> dict[str, Any]:
    """The running statistics of a ``VecNormalize`` (observations and returns) as arrays."""
    return {"obs": (vn.obs_rms.mean.copy(), vn.obs_rms.var.copy(), float(vn.obs_rms.count)),
            "ret": (vn.ret_rms.mean.copy(), vn.ret_rms.var.copy(), float(vn.ret_rms.count))}


def set_normalization_state(vn, state: dict[str, Any]) -> None:
    """Load :func:`normalization_state`'s output into a ``VecNormalize``."""
    for rms, (mean, var, count) in ((vn.obs_rms, state["obs"]), (vn.ret_rms, state["ret"])):
        rms.mean, rms.var, rms.count = mean.copy(), var.copy(), count


def _load_normalization(venv, path: Path) -> None:
    with np.load(path, allow_pickle=False) as z:
        set_normalization_state(venv, {
            k: (z[f"{k}_mean"], z[f"{k}_var"], float(z[f"{k}_count"])) for k in ("obs", "ret")})


def build_training_venv(env_cfg: EnvConfig, tc: TrainConfig, seed: int):
    """The training VecEnv stack, ``(venv0, venv)``: the method's VecEnv on one batched core
    (:func:`train.wrench.vec_env_class`), wrapped in ``VecMonitor`` and ``VecNormalize``."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from train.learners.sb3.wrench import vec_env_class

    VecCls = vec_env_class(tc)  # finger actions, or the wrench of train/wrench.py
    venv0 = VecCls(tc.n_envs, config=env_cfg, mode=tc.mode, residual=tc.residual,
                   residual_scale=tc.residual_scale, seed=seed, stagger=tc.stagger)
    venv = VecNormalize(VecMonitor(venv0), norm_obs=tc.norm_obs, norm_reward=tc.norm_reward,
                        gamma=tc.gamma, clip_obs=tc.clip_obs)
    return venv0, venv


_CLASSES: dict[str, type] = {}


def _lean_ppo_class() -> type:
    """``LeanPPO``, built on first use (SB3 and torch are imported lazily)."""
    if "LeanPPO" in _CLASSES:
        return _CLASSES["LeanPPO"]
    import torch as th
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import obs_as_tensor

    class LeanPPO(PPO):
        """SB3 PPO whose rollout collection does per step what SB3's does, vectorised: one
        batched value bootstrap for all time-limit truncated slots (SB3: one forward pass each,
        and on the batched core all environments of a batch truncate at the same step), the
        episode-info buffer updated from the finished slots only. Box actions, no SDE."""

        def _setup_model(self) -> None:
            super()._setup_model()
            #: seconds spent collecting rollouts (callbacks included) and updating the networks
            self.phase_s = {"rollout": 0.0, "update": 0.0}
            #: with ``overlap``: the :class:`train.overlap.RolloutWorker` that collects rollouts
            self.rollout_worker = None

        def _excluded_save_params(self) -> list[str]:
            return [*super()._excluded_save_params(), "rollout_worker"]

        @contextlib.contextmanager
        def _timed(self, phase: str) -> Iterator[None]:
            t0 = time.perf_counter()
            try:
                yield
            finally:
                self.phase_s[phase] += time.perf_counter() - t0

        def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
            with self._timed("rollout"):
                return self._collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)

        def _collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
            if self.rollout_worker is not None:
                return self._receive_rollout(env, callback, rollout_buffer, n_rollout_steps)
            assert self._last_obs is not None, "No previous observation was provided"
            self.policy.set_training_mode(False)
            n_steps = 0
            rollout_buffer.reset()
            callback.on_rollout_start()
            low, high = self.action_space.low, self.action_space.high
            while n_steps < n_rollout_steps:
                with th.no_grad():
                    actions, values, log_probs = self.policy(obs_as_tensor(self._last_obs, self.device))
                actions = actions.cpu().numpy()
                new_obs, rewards, dones, infos = env.step(np.clip(actions, low, high))
                self.num_timesteps += env.num_envs
                callback.update_locals(locals())
                if not callback.on_step():
                    return False
                n_steps += 1
                if dones.any():
                    ids = np.flatnonzero(dones)
                    self._update_info_buffer([infos[i] for i in ids], dones[ids])
                    trunc = [i for i in ids if infos[i].get("TimeLimit.truncated", False)
                             and infos[i].get("terminal_observation") is not None]
                    if trunc:
                        term_obs = np.stack([infos[i]["terminal_observation"] for i in trunc])
                        rewards[trunc] += self._bootstrap(term_obs).astype(rewards.dtype)
                rollout_buffer.add(self._last_obs, actions, rewards, self._last_episode_starts,
                                   values, log_probs)
                self._last_obs = new_obs
                self._last_episode_starts = dones
            with th.no_grad():
                values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))
            rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
            callback.update_locals(locals())
            callback.on_rollout_end()
            return True

        def _bootstrap(self, terminal_obs: np.ndarray) -> np.ndarray:
            """``gamma * V(terminal observation)`` of time-limit truncated slots, one batched call."""
            with th.no_grad():
                v = self.policy.predict_values(obs_as_tensor(terminal_obs, self.device))
            return self.gamma * v.cpu().numpy().reshape(-1)

        def _receive_rollout(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
            """``overlap``: take the rollout the worker collected (with the weights before the
            last update), run the per-step callbacks, start the next rollout with the current
            weights, then fill the buffer with values from the current critic."""
            w = self.rollout_worker
            if not w.pending:
                w.request(self.policy, n_rollout_steps)
            d = w.receive()
            set_normalization_state(env, d["stats"])  # for evaluations and checkpoints
            rollout_buffer.reset()
            callback.on_rollout_start()
            by_step: dict[int, list[tuple[int, dict[str, Any]]]] = {}
            for t, i, info in d["ep_infos"]:
                by_step.setdefault(t, []).append((i, info))
            for n_steps in range(n_rollout_steps):
                self.num_timesteps += env.num_envs
                dones = d["dones"][n_steps]
                infos: list[dict[str, Any]] = [{} for _ in range(env.num_envs)]
                for i, info in by_step.get(n_steps, ()):
                    infos[i] = info
                callback.update_locals({"dones": dones, "infos": infos, "n_steps": n_steps})
                if not callback.on_step():
                    return False
                if dones.any():
                    ids = np.flatnonzero(dones)
                    self._update_info_buffer([infos[i] for i in ids], dones[ids])
            # the next rollout runs on the other core during this update (if learn() goes on)
            if self.num_timesteps < self._total_timesteps:
                w.request(self.policy, n_rollout_steps)
            obs, T = d["obs"], n_rollout_steps
            with th.no_grad():
                values = self.policy.predict_values(obs_as_tensor(obs.reshape(T * env.num_envs, -1),
                                                                  self.device)).cpu().numpy()
                last_values = self.policy.predict_values(obs_as_tensor(d["last_obs"], self.device))
                rewards = d["rewards"].copy()
            if len(d["trunc_t"]):
                rewards[d["trunc_t"], d["trunc_i"]] += self._bootstrap(d["trunc_obs"]).astype(rewards.dtype)
            rb = rollout_buffer
            rb.observations[:] = obs.reshape(rb.observations.shape)
            rb.actions[:] = d["actions"].reshape(rb.actions.shape)
            rb.rewards[:], rb.episode_starts[:] = rewards, d["episode_starts"]
            rb.values[:] = values.reshape(T, env.num_envs)
            rb.log_probs[:] = d["log_probs"]
            rb.pos, rb.full = rb.buffer_size, True
            self._last_obs, self._last_episode_starts = d["last_obs"], d["dones"][-1]
            rb.compute_returns_and_advantage(last_values=last_values, dones=d["dones"][-1])
            callback.update_locals(locals())
            callback.on_rollout_end()
            return True

        def train(self) -> None:
            with self._timed("update"):
                super().train()

    _CLASSES["LeanPPO"] = LeanPPO
    return LeanPPO


def train(env_cfg: EnvConfig, tc: TrainConfig | dict[str, Any], out: str | Path, resume: bool = False,
          progress_bar: bool = True, verbose: int = 1, name: str | None = None,
          callbacks: list | None = None,
          stop_when: Callable[[dict[str, Any]], bool] | None = None) -> dict[str, Any]:
    """Train (or resume, when ``resume``) a PPO run in ``out``; returns the final ``config.json``
    contents. ``tc``: a :class:`train.config.TrainConfig` (a dict is read with
    :meth:`TrainConfig.from_dict`); ``callbacks``: extra SB3 callbacks; ``stop_when(row)``: called
    with each ``eval_log.csv`` row, training stops (and checkpoints) when it returns True."""
    tc = TrainConfig.from_dict(tc) if isinstance(tc, dict) else tc
    tc.validate()
    with training_threads(tc):
        return _train(env_cfg, tc, out, resume, progress_bar, verbose, name, callbacks, stop_when)


def _train(env_cfg: EnvConfig, tc: TrainConfig, out: str | Path, resume: bool, progress_bar: bool,
           verbose: int, name: str | None, callbacks: list | None,
           stop_when: Callable[[dict[str, Any]], bool] | None) -> dict[str, Any]:
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList
    from stable_baselines3.common.utils import set_random_seed

    from train.evaluation.protocol import aggregate, evaluate_policy_on_seeds
    from train.learners.sb3.networks import ACTIVATIONS, CTDEPolicy
    from train.learners.sb3.wrench import make_trained_policy

    out = Path(out)
    mode = tc.mode
    meta: dict[str, Any]
    done_env_steps = 0
    if resume:
        with open(out / "config.json") as f:
            meta = json.load(f)
        done_env_steps = int(meta["timesteps_done"])
        meta["training"] = tc.to_dict()
    else:
        meta = {"name": name or out.name, "env_config": env_cfg.to_dict(), "training": tc.to_dict(),
                "versions": _versions(), "timesteps_done": 0, "sb3_num_timesteps": 0,
                "wall_clock_s": 0.0, "train_wall_s": 0.0, "interrupted": False,
                "started_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    seed = tc.seed
    # episodes after a resume come from a fresh stream (still in the training seed range)
    run_seed = seed if not resume else int(
        np.random.SeedSequence([seed, done_env_steps]).generate_state(1)[0]) % TRAIN_SEED_LIMIT
    set_random_seed(run_seed)
    venv0, venv = build_training_venv(env_cfg, tc, run_seed)
    spe = venv0.slots_per_env
    # SB3's Adam (eps 1e-5), fused: one kernel for all parameters instead of a loop over tensors
    policy_kwargs = dict(net_arch=dict(pi=list(tc.net_arch), vf=list(tc.net_arch)),
                         activation_fn=ACTIVATIONS[tc.activation], log_std_init=tc.log_std,
                         optimizer_kwargs=dict(eps=1e-5, fused=True))
    policy: Any = "MlpPolicy"
    if mode == "ctde":
        policy = CTDEPolicy
        policy_kwargs["actor_obs_dim"] = venv0.obs_dim
    model = _lean_ppo_class()(
        policy, venv, learning_rate=tc.learning_rate, n_steps=tc.n_steps,
        batch_size=tc.batch_size(spe), n_epochs=tc.n_epochs, gamma=tc.gamma,
        gae_lambda=tc.gae_lambda, clip_range=tc.clip_range, ent_coef=tc.ent_coef,
        vf_coef=tc.vf_coef, max_grad_norm=tc.max_grad_norm, policy_kwargs=policy_kwargs,
        tensorboard_log=str(out / "tb"), seed=run_seed, verbose=0, device="cpu")
    if resume:
        from train.runs.checkpoint import latest

        ckpt = latest(out)[1]  # the last complete checkpoint (model + statistics of one step)
        model.set_parameters(str(ckpt / "model.zip"), exact_match=True, device="cpu")
        model.num_timesteps = int(meta["sb3_num_timesteps"])
        _load_normalization(venv, ckpt / "normalization.npz")
    total_sb3 = tc.timesteps * spe
    remaining = total_sb3 - model.num_timesteps
    meta["interrupted"] = False
    out.mkdir(parents=True, exist_ok=True)
    if remaining <= 0:
        if verbose:
            print(f"{out}: already at {meta['timesteps_done']} of {tc.timesteps} steps")
        return meta

    if tc.overlap:
        from train.learners.sb3.overlap import RolloutWorker

        # started before the clock, like the env above; its own env has the same seed
        model.rollout_worker = RolloutWorker(env_cfg, tc, run_seed,
                                             init_stats=normalization_state(venv) if resume else None)
    eval_log = out / "eval_log.csv"
    val_seeds = validation_seeds(seed, tc.eval_episodes)
    t_start = time.time()
    wall0 = float(meta.get("wall_clock_s", 0.0))
    train0 = float(meta.get("train_wall_s", meta.get("wall_clock_s", 0.0)))
    eval_time = [0.0]  # seconds spent evaluating in this call (kept out of train_wall_s)

    def clocks() -> tuple[float, float]:
        now = time.time() - t_start
        return wall0 + now, train0 + now - eval_time[0]

    def evaluate_now(step: int) -> dict[str, Any]:
        t0 = time.time()
        wall, train_wall = clocks()
        pol = make_trained_policy(model.policy, tc, env_cfg, len(val_seeds),
                                  obs_norm=_obs_norm_dict(venv) if tc.norm_obs else None)
        model.policy.set_training_mode(False)
        eps = evaluate_policy_on_seeds(pol, env_cfg, val_seeds, traces=False)["episodes"]
        m = {k: v["mean"] for k, v in aggregate(eps, bootstrap=0).items()}
        row = {"env_steps": step, "sb3_timesteps": step * spe, "wall_clock_s": round(wall, 2),
               "train_wall_s": round(train_wall, 2), **m}
        append_csv_row(eval_log, row)
        _append_evaluations(out / "evaluations.npz", step * spe, [e["return"] for e in eps],
                            [e["length"] for e in eps])
        eval_time[0] += time.time() - t0
        return row

    class Control(BaseCallback):
        """Periodic evaluation (every ``eval_freq`` env steps) and checkpoints; stops on a
        signal or when ``stop_when`` says so."""

        def __init__(self, stop: _Stop):
            super().__init__()
            self.stop = stop
            self.next_ckpt = model.num_timesteps + tc.checkpoint_freq * spe
            self.next_eval = model.num_timesteps + tc.eval_freq * spe if tc.eval_freq else None
            self.done = False

        def _on_step(self) -> bool:
            if self.stop.requested or self.done:
                return False
            if self.next_eval is not None and self.num_timesteps >= self.next_eval:
                self.next_eval += tc.eval_freq * spe
                row = evaluate_now(self.num_timesteps // spe)
                for k in ("rms_pos_err", "rms_theta_err", "mean_max_normal", "success", "return"):
                    self.logger.record(f"eval/{k}", row[k])
                if stop_when is not None and stop_when(row):
                    self.done = True
            if self.num_timesteps >= self.next_ckpt:
                self.next_ckpt += tc.checkpoint_freq * spe
                meta["wall_clock_s"], meta["train_wall_s"] = clocks()
                save_checkpoint(out, model, venv, meta, spe)
            return not self.done

    with _Stop() as stop:
        control = Control(stop)
        cbs: list[BaseCallback] = [control, *(callbacks or [])]
        if verbose:
            print(f"training {meta['name']}: mode={mode} action={tc.action} residual={tc.residual} "
                  f"task={env_cfg.task} preset={env_cfg.preset} seed={seed} n_envs={tc.n_envs} "
                  f"n_steps={tc.n_steps} steps {model.num_timesteps // spe}->{tc.timesteps} -> {out}",
                  flush=True)
        try:
            model.learn(remaining, callback=CallbackList(cbs), tb_log_name="PPO",
                        reset_num_timesteps=not resume, progress_bar=progress_bar)
            # read before the worker stops: its start and stop are set-up, like the env's
            meta["wall_clock_s"], meta["train_wall_s"] = clocks()
        finally:
            if model.rollout_worker is not None:
                model.rollout_worker.close()
        meta["interrupted"] = bool(stop.requested)
        meta["signal"] = stop.signal
        meta["stopped_early"] = bool(control.done)
        phases = model.phase_s
        # where the training time went: rollouts (simulator + policy inference) and updates
        meta["rollout_wall_s"] = float(meta.get("rollout_wall_s", 0.0)) + phases["rollout"] - eval_time[0]
        meta["update_wall_s"] = float(meta.get("update_wall_s", 0.0)) + phases["update"]
        if model.rollout_worker is not None:  # overlap: the learner's rollout time is its wait
            meta["worker_rollout_s"] = (float(meta.get("worker_rollout_s", 0.0))
                                        + model.rollout_worker.collect_s)
        save_checkpoint(out, model, venv, meta, spe)
    if verbose:
        state = "interrupted" if meta["interrupted"] else "done"
        print(f"{state}: {model.num_timesteps // spe} environment steps "
              f"({meta['wall_clock_s']:.0f} s, {meta['train_wall_s']:.0f} s training); "
              f"checkpoint in {out}", flush=True)
    with open(out / "config.json") as f:
        return json.load(f)


def _append_evaluations(path: Path, timestep: int, returns: list[float], lengths: list[int]) -> None:
    """``evaluations.npz`` in SB3 ``EvalCallback``'s layout, one row per evaluation."""
    ts, res, lens = [], [], []
    if path.exists():
        with np.load(path, allow_pickle=False) as z:
            ts, res, lens = list(z["timesteps"]), list(z["results"]), list(z["ep_lengths"])
    ts.append(timestep)
    res.append(np.asarray(returns, float))
    lens.append(np.asarray(lengths, int))
    np.savez(path, timesteps=np.asarray(ts), results=np.asarray(res), ep_lengths=np.asarray(lens))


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
        tc = TrainConfig.from_dict(meta["training"])
        if getattr(args, "timesteps", None) is not None:
            tc.timesteps = int(args.timesteps)
        cfg = make_config(**meta["env_config"])
        res = train(cfg, tc, out, resume=True, progress_bar=not args.no_progress,
                    verbose=0 if args.quiet else 1)
    else:
        cfg = env_config_from_args(args)
        tc = train_config_from_args(args)
        out = Path(args.out or run_dir_name(tc, cfg))
        if (out / "config.json").exists():
            raise SystemExit(f"{out} already holds a run; use --resume {out} or another --out")
        res = train(cfg, tc, out, progress_bar=not args.no_progress,
                    verbose=0 if args.quiet else 1)
    if res.get("interrupted"):
        return 128 + int(res.get("signal") or signal.SIGINT)  # 130 SIGINT, 143 SIGTERM
    return 0
