"""``LeanPPO``: Stable-Baselines3's PPO with the per-step Python of its rollout collection vectorised.

SB3 overhead removed (profiled with cProfile; see ``coop-push bench --train``): the rollout
collection does per step what SB3's ``OnPolicyAlgorithm.collect_rollouts`` does, but bootstraps the
value of all time-limit truncated slots in one batched call instead of one forward pass per slot
(on the batched core all environments of a batch truncate at the same step), and skips the per-slot
Python loops of the episode-info buffer on steps where no episode ended. The update is SB3's
``PPO.train`` with its forward and backward passes written out
(:class:`train.learners.sb3.fast_update.MlpUpdate`: the same loss, minibatches and optimizer, the
numbers up to float32 rounding) for the MLP policies it supports, SB3's own otherwise.
With ``overlap`` a :class:`train.learners.sb3.overlap.RolloutWorker` collects the rollouts in a
second process instead (:meth:`LeanPPO._receive_rollout`). ``phase_s`` times the two phases.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.utils import explained_variance, obs_as_tensor

from train.learners.sb3.fast_update import MlpUpdate, supported
from train.learners.sb3.venvs import set_normalization_state

__all__ = ["LeanPPO", "PhaseClock"]


class PhaseClock:
    """``phase_s``: the seconds an SB3 algorithm spent collecting rollouts (callbacks included) and
    updating the networks, timed by ``with self._timed(phase):`` (``_start_phase_clock`` in ``_setup_model``)."""

    def _start_phase_clock(self) -> None:
        self.phase_s = {"rollout": 0.0, "update": 0.0}

    @contextlib.contextmanager
    def _timed(self, phase: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.phase_s[phase] += time.perf_counter() - t0


class LeanPPO(PhaseClock, PPO):
    """SB3 PPO whose rollout collection does per step what SB3's does, vectorised: one
    batched value bootstrap for all time-limit truncated slots (SB3: one forward pass each,
    and on the batched core all environments of a batch truncate at the same step), the
    episode-info buffer updated from the finished slots only. Box actions, no SDE. The update
    runs through :class:`MlpUpdate` when the policy is :func:`supported` and ``fast_update``."""

    #: update supported policies through :class:`MlpUpdate` (False: always SB3's ``PPO.train``)
    fast_update = True

    def _setup_model(self) -> None:
        super()._setup_model()
        self._start_phase_clock()
        #: with ``overlap``: the :class:`train.learners.sb3.overlap.RolloutWorker` that collects rollouts
        self.rollout_worker = None
        self._mlp_update: MlpUpdate | None = None

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "rollout_worker", "_mlp_update", "fast_update"]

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
            if self.fast_update and supported(self.policy):
                self._train_mlp()
            else:
                super().train()

    def _train_mlp(self) -> None:
        """``PPO.train`` through :class:`MlpUpdate`: the same schedules, updates and logged values."""
        if getattr(self, "_mlp_update", None) is None or self._mlp_update.policy is not self.policy:
            self._mlp_update = MlpUpdate(self.policy)
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        progress = self._current_progress_remaining
        clip_range = self.clip_range(progress)
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(progress)
        coefs = np.array([clip_range, np.nan if clip_range_vf is None else clip_range_vf, self.ent_coef,
                          self.vf_coef, float(self.normalize_advantage)])
        hist, epochs = self._mlp_update.run(self.rollout_buffer, self.n_epochs, self.batch_size, coefs,
                                            self.max_grad_norm, self.target_kl)
        self._n_updates += epochs
        rb = self.rollout_buffer
        record = self.logger.record
        for key in ("entropy_loss", "policy_gradient_loss", "value_loss", "approx_kl", "clip_fraction"):
            record(f"train/{key}", np.mean(hist[key]))
        record("train/loss", hist["loss"][-1])
        record("train/explained_variance", explained_variance(rb.values.flatten(), rb.returns.flatten()))
        record("train/std", th.exp(self.policy.log_std).mean().item())
        record("train/n_updates", self._n_updates, exclude="tensorboard")
        record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            record("train/clip_range_vf", clip_range_vf)
