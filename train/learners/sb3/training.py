"""PPO training with Stable-Baselines3 (``coop-push train``): shared, centralized or CTDE mode,
optionally residual on the paper's planner, with finger actions or (centralized) the object wrench.

Reads top to bottom: the settings (:class:`train.config.settings.TrainConfig`) -> the training
VecEnv stack (:func:`train.learners.sb3.venvs.build_training_venv`: one batched core in
``VecMonitor`` and ``VecNormalize``) -> :class:`train.learners.sb3.lean_ppo.LeanPPO` (``recurrent``: the
LSTM policy's :class:`train.learners.sb3.recurrent.RecurrentLeanPPO`) -> ``learn`` with the
evaluation and checkpoint callback -> the last checkpoint.

Budget: ``timesteps`` counts *environment* steps (control periods of one simulated environment),
the same for every mode. SB3 counts slot steps, so in ``shared`` and ``ctde`` modes SB3's
``num_timesteps`` is ``N`` times larger (one sample per agent); both are stored.

The default recipe (``--recipe fast``, every setting documented in ``TrainConfig``) is massively
parallel PPO in the Brax / Isaac Gym / rl_games style on the one batched core: 128 environments x
32-step rollouts (4096 samples per update), 4 minibatches of 1024, 5 epochs, learning rate 1e-3.
``--recipe legacy`` is the earlier MAPPO-style recipe (16 environments x 256 steps, 8 minibatches of
512, 10 epochs, learning rate 3e-4). The rest of the PPO core (gamma 0.99, gae_lambda 0.95, clip
0.2, vf_coef 0.5, max_grad_norm 0.5, ent_coef 0) is the PPO paper's MuJoCo setting (Schulman et
al. 2017, Table 3), which is also SB3's; observation and reward normalisation (``VecNormalize``,
clip 10) is rl-baselines3-zoo's ``normalize: true``. Why these numbers: the learner (forward and
backward passes of the two 128x128 networks) is the cost of training on CPU, so the update work
per sample (epochs, and minibatch size, since small minibatches use the CPU less well) sets the
throughput; but on this task fewer gradient steps per sample also learn less per sample
(single-seed pilots: with 2048-sample minibatches at learning rate 3e-4 the error was still 16
times the planner's at 300k environment steps, where the legacy recipe had nearly reached it;
64-wide networks trailed the legacy curve throughout). The default halves the passes and doubles
the minibatch of the legacy recipe and raises the learning rate to compensate; ``coop-push bench
--train --recipes fast legacy --curves PNG`` shows both recipes' learning curves against
environment steps and wall clock. ``--overlap`` (``--recipe fast-overlap``) collects the next
rollout in a second process during each update (:mod:`train.learners.sb3.overlap`).

Evaluation on the held-out validation seeds runs the evaluation protocol once
(:func:`train.evaluation.protocol.evaluate_policy_on_seeds`, no second pass through SB3's
``EvalCallback``) and its time is kept out of the training wall clock (``train_wall_s`` in
``eval_log.csv``); Adam runs fused (one kernel for all parameters; SB3's default loops over the
parameter tensors, measured 4-10x slower per optimizer step); torch runs ``torch_threads`` threads
(1) and the simulator ``sim_threads`` (1).

The run directory (:mod:`train.runs.run_dir`): ``config.json``, the checkpoint
(:mod:`train.learners.sb3.checkpoint`), ``eval_log.csv`` and ``evaluations.npz``, ``tb/``
(TensorBoard). SIGINT/SIGTERM stop the training at the next step and write the checkpoint;
resuming continues to the stored total (``reset_num_timesteps=False``, same TensorBoard run),
rebuilding PPO from ``config.json`` and loading the weights with ``torch.load(weights_only=True)``;
nothing is unpickled.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import sb3_contrib
import stable_baselines3
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.utils import LinearSchedule, set_random_seed

from coop_env import EnvConfig
from train.config.seeds import TRAIN_SEED_LIMIT, validation_seeds
from train.config.settings import TrainConfig
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.statistics import aggregate
from train.learners.process import StopOnSignal, training_threads
from train.learners.sb3.checkpoint import MODEL, load_normalization, save_checkpoint
from train.learners.sb3.lean_ppo import LeanPPO
from train.learners.sb3.networks import policy_class, policy_kwargs
from train.learners.sb3.overlap import RolloutWorker
from train.learners.sb3.recurrent import RecurrentLeanPPO
from train.learners.sb3.trained import make_trained_policy
from train.learners.sb3.venvs import build_training_venv, normalization_state, obs_norm
from train.runs.checkpoint import latest, read_meta
from train.runs.logs import EVAL_LOG, EVALUATIONS, append_csv_row, append_evaluations
from train.runs.run_dir import new_meta, versions

__all__ = ["train", "OnCheckpoint", "ForceWeightSchedule"]

#: called with (checkpoint directory, config.json contents) after every committed checkpoint
OnCheckpoint = Callable[[Path, dict[str, Any]], None]
#: the metrics each evaluation also logs to TensorBoard
_LOGGED = ("rms_pos_err", "rms_theta_err", "mean_max_normal", "success", "return")


def learning_rate(tc: TrainConfig) -> float | Callable[[float], float]:
    """The learning rate SB3 is given: ``tc.learning_rate``, or for ``lr_schedule="linear"`` the
    schedule of SB3's progress remaining (1 -> 0 over the run's ``timesteps``) from it to 0 (the
    last update, at progress 0, then has a learning rate of 0, as in SB3's own linear schedules)."""
    if tc.lr_schedule == "linear":
        return LinearSchedule(tc.learning_rate, 0.0, 1.0)
    return tc.learning_rate


def train(env_cfg: EnvConfig, tc: TrainConfig | dict[str, Any], out: str | Path, resume: bool = False,
          progress_bar: bool = True, verbose: int = 1, name: str | None = None,
          callbacks: list[BaseCallback] | None = None,
          stop_when: Callable[[dict[str, Any]], bool] | None = None,
          on_checkpoint: OnCheckpoint | None = None) -> dict[str, Any]:
    """Train (or resume, when ``resume``) a PPO run in ``out``; returns the final ``config.json``
    contents. ``tc``: a :class:`TrainConfig` (a dict is read with :meth:`TrainConfig.from_dict`);
    ``callbacks``: extra SB3 callbacks; ``stop_when(row)``: called with each ``eval_log.csv`` row,
    training stops (and checkpoints) when it returns True; ``on_checkpoint``: see
    :data:`OnCheckpoint`."""
    tc = TrainConfig.from_dict(tc) if isinstance(tc, dict) else tc
    tc.validate()
    with training_threads(tc.torch_threads, tc.sim_threads):
        return _Training(env_cfg, tc, Path(out), resume, name).run(
            progress_bar, verbose, callbacks or [], stop_when, on_checkpoint)


class _Training:
    """One call of :func:`train`: the run's metadata, model and clocks."""

    def __init__(self, env_cfg: EnvConfig, tc: TrainConfig, out: Path, resume: bool, name: str | None):
        self.env_cfg, self.tc, self.out = env_cfg, tc, out
        self.resume = resume
        if resume:
            self.meta = read_meta(out)
            self.meta["training"] = tc.to_dict()
        else:
            contrib = {"sb3_contrib": sb3_contrib.__version__} if tc.recurrent else {}
            self.meta = new_meta(name or out.name, env_cfg, tc, versions(
                stable_baselines3=stable_baselines3.__version__, **contrib, torch=torch.__version__),
                sb3_num_timesteps=0, train_wall_s=0.0)
        done_env_steps = int(self.meta["timesteps_done"])
        # episodes after a resume come from a fresh stream (still in the training seed range)
        self.run_seed = tc.seed if not resume else int(
            np.random.SeedSequence([tc.seed, done_env_steps]).generate_state(1)[0]) % TRAIN_SEED_LIMIT
        set_random_seed(self.run_seed)
        self.venv0, self.venv = build_training_venv(env_cfg, tc, self.run_seed)
        self.spe = spe = self.venv0.slots_per_env
        layout = self.venv0.layout
        # SB3's Adam (eps 1e-5), fused: one kernel for all parameters instead of a loop over tensors
        kw = {**policy_kwargs(tc, layout), "optimizer_kwargs": dict(eps=1e-5, fused=True)}
        algorithm = RecurrentLeanPPO if tc.recurrent else LeanPPO
        self.model = algorithm(
            policy_class(layout, tc.recurrent), self.venv, learning_rate=learning_rate(tc), n_steps=tc.n_steps,
            batch_size=tc.batch_size(spe), n_epochs=tc.n_epochs, gamma=tc.gamma,
            gae_lambda=tc.gae_lambda, clip_range=tc.clip_range, ent_coef=tc.ent_coef,
            vf_coef=tc.vf_coef, max_grad_norm=tc.max_grad_norm, policy_kwargs=kw,
            tensorboard_log=str(out / "tb"), seed=self.run_seed, verbose=0, device="cpu")
        self.model.fast_update = tc.fast_update
        if resume:
            ckpt = latest(out)[1]  # the last complete checkpoint (model + statistics of one step)
            self.model.set_parameters(str(ckpt / MODEL), exact_match=True, device="cpu")
            self.model.num_timesteps = int(self.meta["sb3_num_timesteps"])
            load_normalization(self.venv, ckpt)
        self.val_seeds = validation_seeds(tc.seed, tc.eval_episodes)
        self.eval_s = 0.0  # seconds spent evaluating in this call (kept out of train_wall_s)

    def clocks(self) -> tuple[float, float]:
        """``(wall_clock_s, train_wall_s)`` of the run so far."""
        now = time.time() - self.t_start
        return self.wall0 + now, self.train0 + now - self.eval_s

    def evaluate(self, step: int) -> dict[str, Any]:
        """Evaluate on the validation episodes; log the row to eval_log.csv and evaluations.npz."""
        t0 = time.time()
        wall, train_wall = self.clocks()
        tc, model = self.tc, self.model
        pol = make_trained_policy(model.policy, tc, self.env_cfg, len(self.val_seeds),
                                  obs_norm=obs_norm(self.venv) if tc.norm_obs else None)
        model.policy.set_training_mode(False)
        eps = evaluate_policy_on_seeds(pol, self.env_cfg, self.val_seeds, traces=False)["episodes"]
        m = {k: v["mean"] for k, v in aggregate(eps, bootstrap=0).items()}
        row = {"env_steps": step, "sb3_timesteps": step * self.spe, "wall_clock_s": round(wall, 2),
               "train_wall_s": round(train_wall, 2), **m}
        append_csv_row(self.out / EVAL_LOG, row)
        append_evaluations(self.out / EVALUATIONS, step * self.spe, [e["return"] for e in eps],
                           [e["length"] for e in eps])
        self.eval_s += time.time() - t0
        return row

    def checkpoint(self, on_checkpoint: OnCheckpoint | None) -> None:
        d = save_checkpoint(self.out, self.model, self.venv, self.meta, self.spe)
        if on_checkpoint is not None:
            on_checkpoint(d, self.meta)

    def run(self, progress_bar: bool, verbose: int, callbacks: list[BaseCallback],
            stop_when: Callable[[dict[str, Any]], bool] | None,
            on_checkpoint: OnCheckpoint | None) -> dict[str, Any]:
        tc, model, meta, out, spe = self.tc, self.model, self.meta, self.out, self.spe
        remaining = tc.timesteps * spe - model.num_timesteps
        meta["interrupted"] = False
        out.mkdir(parents=True, exist_ok=True)
        if remaining <= 0:
            if verbose:
                print(f"{out}: already at {meta['timesteps_done']} of {tc.timesteps} steps")
            return meta
        if tc.overlap:  # started before the clock, like the env; its own env has the same seed
            model.rollout_worker = RolloutWorker(self.env_cfg, tc, self.run_seed,
                                                 init_stats=normalization_state(self.venv) if self.resume else None)
        self.t_start = time.time()
        self.wall0 = float(meta.get("wall_clock_s", 0.0))
        self.train0 = float(meta.get("train_wall_s", meta.get("wall_clock_s", 0.0)))
        if tc.final_force_weight is not None:
            callbacks = [ForceWeightSchedule(self.venv0, tc.final_force_weight, tc.timesteps * spe), *callbacks]
        with StopOnSignal() as stop:
            control = _Control(self, stop, stop_when, on_checkpoint)
            if verbose:
                print(f"training {meta['name']}: mode={tc.mode} action={tc.action} residual={tc.residual} "
                      f"task={self.env_cfg.task} preset={self.env_cfg.preset} seed={tc.seed} "
                      f"n_envs={tc.n_envs} n_steps={tc.n_steps} steps {model.num_timesteps // spe}->"
                      f"{tc.timesteps} -> {out}", flush=True)
            try:
                model.learn(remaining, callback=CallbackList([control, *callbacks]), tb_log_name="PPO",
                            reset_num_timesteps=not self.resume, progress_bar=progress_bar)
                # read before the worker stops: its start and stop are set-up, like the env's
                meta["wall_clock_s"], meta["train_wall_s"] = self.clocks()
            finally:
                if model.rollout_worker is not None:
                    model.rollout_worker.close()
            meta["interrupted"] = bool(stop.requested)
            meta["signal"] = stop.signal
            meta["stopped_early"] = bool(control.done)
            # where the training time went: rollouts (simulator + policy inference) and updates
            phases = model.phase_s
            meta["rollout_wall_s"] = float(meta.get("rollout_wall_s", 0.0)) + phases["rollout"] - self.eval_s
            meta["update_wall_s"] = float(meta.get("update_wall_s", 0.0)) + phases["update"]
            if model.rollout_worker is not None:  # overlap: the learner's rollout time is its wait
                meta["worker_rollout_s"] = (float(meta.get("worker_rollout_s", 0.0))
                                            + model.rollout_worker.collect_s)
            self.checkpoint(on_checkpoint)
        if verbose:
            state = "interrupted" if meta["interrupted"] else "done"
            print(f"{state}: {model.num_timesteps // spe} environment steps "
                  f"({meta['wall_clock_s']:.0f} s, {meta['train_wall_s']:.0f} s training); "
                  f"checkpoint in {out}", flush=True)
        return read_meta(out)


class ForceWeightSchedule(BaseCallback):
    """``TrainConfig.final_force_weight``: at the start of each rollout, the training VecEnv's
    ``force_weight`` is the env's weight moved linearly towards ``final`` by the run's progress
    (``num_timesteps / total``, SB3's steps; a resumed run picks up where it stopped)."""

    def __init__(self, venv: Any, final: float, total: int):
        super().__init__()
        self.venv, self.total = venv, total
        self.schedule = LinearSchedule(float(venv.cfg.reward_weights["force"]), final, 1.0)

    def weight(self, num_timesteps: int) -> float:
        """The force weight at ``num_timesteps`` of ``total`` (SB3's linear schedule of the progress
        remaining, as the learning rate's)."""
        return self.schedule(1.0 - num_timesteps / self.total)

    def _on_rollout_start(self) -> None:
        self.venv.force_weight = self.weight(self.num_timesteps)
        self.logger.record("train/force_weight", self.venv.force_weight)

    def _on_step(self) -> bool:
        return True


class _Control(BaseCallback):
    """Periodic evaluation (every ``eval_freq`` env steps) and checkpoints; stops on a signal or
    when ``stop_when`` says so."""

    def __init__(self, run: _Training, stop: StopOnSignal, stop_when: Callable[[dict[str, Any]], bool] | None,
                 on_checkpoint: OnCheckpoint | None):
        super().__init__()
        self.training, self.stop, self.stop_when, self.on_checkpoint = run, stop, stop_when, on_checkpoint
        tc, spe, n = run.tc, run.spe, run.model.num_timesteps
        self.next_ckpt = n + tc.checkpoint_freq * spe
        self.next_eval = n + tc.eval_freq * spe if tc.eval_freq else None
        self.done = False

    def _on_step(self) -> bool:
        if self.stop.requested or self.done:
            return False
        run, tc, spe = self.training, self.training.tc, self.training.spe
        if self.next_eval is not None and self.num_timesteps >= self.next_eval:
            self.next_eval += tc.eval_freq * spe
            row = run.evaluate(self.num_timesteps // spe)
            for k in _LOGGED:
                self.logger.record(f"eval/{k}", row[k])
            if self.stop_when is not None and self.stop_when(row):
                self.done = True
        if self.num_timesteps >= self.next_ckpt:
            self.next_ckpt += tc.checkpoint_freq * spe
            run.meta["wall_clock_s"], run.meta["train_wall_s"] = run.clocks()
            run.checkpoint(self.on_checkpoint)
        return not self.done
