"""The training VecEnv stack and its running statistics.

:func:`build_training_venv` is the stack a run trains on: the method's VecEnv on one batched core
(finger actions: :class:`train.learners.sb3.vec_env.CoopPushVecEnv`; the wrench:
:class:`train.learners.sb3.wrench.WrenchVecEnv`), in SB3's ``VecMonitor`` and ``VecNormalize``.
The normalisation statistics move between processes (the overlap worker) and into checkpoints as
plain arrays (:func:`normalization_state`, :func:`set_normalization_state`, :func:`obs_norm`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from coop_env import EnvConfig
from train.config.settings import TrainConfig
from train.learners.sb3.vec_env import CoopPushVecEnv
from train.learners.sb3.wrench import WrenchVecEnv

__all__ = ["vec_env_class", "build_training_venv", "normalization_state", "set_normalization_state",
           "obs_norm"]


def vec_env_class(tc: TrainConfig) -> type[CoopPushVecEnv]:
    """The training VecEnv class of a run (same constructor keywords)."""
    return WrenchVecEnv if tc.action == "wrench" else CoopPushVecEnv


def build_training_venv(env_cfg: EnvConfig, tc: TrainConfig, seed: int) -> tuple[CoopPushVecEnv, VecNormalize]:
    """The training VecEnv stack, ``(venv0, venv)``: the method's VecEnv on one batched core
    wrapped in ``VecMonitor`` and ``VecNormalize``."""
    venv0 = vec_env_class(tc)(tc.n_envs, config=env_cfg, mode=tc.mode, residual=tc.residual,
                              residual_scale=tc.residual_scale, seed=seed, stagger=tc.stagger,
                              critic_state=tc.critic_state, excess_weight=tc.excess_weight)
    venv0.pos_sq_weight = tc.pos_sq_weight
    venv = VecNormalize(VecMonitor(venv0), norm_obs=tc.norm_obs, norm_reward=tc.norm_reward,
                        gamma=tc.gamma, clip_obs=tc.clip_obs)
    return venv0, venv


def normalization_state(vn: VecNormalize) -> dict[str, Any]:
    """The running statistics of a ``VecNormalize`` (observations and returns) as arrays."""
    return {"obs": (vn.obs_rms.mean.copy(), vn.obs_rms.var.copy(), float(vn.obs_rms.count)),
            "ret": (vn.ret_rms.mean.copy(), vn.ret_rms.var.copy(), float(vn.ret_rms.count))}


def set_normalization_state(vn: VecNormalize, state: dict[str, Any]) -> None:
    """Load :func:`normalization_state`'s output into a ``VecNormalize``."""
    for rms, (mean, var, count) in ((vn.obs_rms, state["obs"]), (vn.ret_rms, state["ret"])):
        rms.mean, rms.var, rms.count = mean.copy(), var.copy(), count


def obs_norm(vn: VecNormalize) -> dict[str, Any]:
    """The observation normalisation of a ``VecNormalize`` as a trained policy applies it
    (:class:`train.learners.sb3.trained.TrainedPolicy`)."""
    return {"obs_mean": vn.obs_rms.mean.astype(np.float64), "obs_var": vn.obs_rms.var.astype(np.float64),
            "clip_obs": float(vn.clip_obs), "epsilon": float(vn.epsilon)}
