"""The files of an SB3 checkpoint: the weights and the normalisation statistics of one step.

``model.zip`` (SB3's save: weights and optimizer state), ``normalization.npz`` (the
``VecNormalize`` statistics as plain arrays: what loading and resuming read, with
``allow_pickle=False``) and ``vecnormalize.pkl`` (SB3's own pickle of them, for SB3 users, never
read here), committed as one whole checkpoint of the run directory (:func:`train.runs.checkpoint.commit`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from train.learners.sb3.venvs import set_normalization_state
from train.runs.checkpoint import commit

__all__ = ["MODEL", "NORMALIZATION", "VECNORMALIZE", "TOP_LEVEL", "save_checkpoint", "load_normalization",
           "read_obs_norm"]

MODEL = "model.zip"
NORMALIZATION = "normalization.npz"
VECNORMALIZE = "vecnormalize.pkl"
#: the checkpoint's files also linked into the run directory (for SB3 users)
TOP_LEVEL = (MODEL, VECNORMALIZE, NORMALIZATION)


def save_checkpoint(out: Path, model: BaseAlgorithm, venv: VecNormalize, meta: dict[str, Any],
                    slots_per_env: int) -> Path:
    """Write model.zip, vecnormalize.pkl, normalization.npz and config.json as one whole
    checkpoint (a kill at any moment leaves the last complete one loadable); returns its directory."""

    def write(d: Path) -> None:
        model.save(d / MODEL)
        venv.save(str(d / VECNORMALIZE))
        np.savez(d / NORMALIZATION, obs_mean=venv.obs_rms.mean, obs_var=venv.obs_rms.var,
                 obs_count=np.float64(venv.obs_rms.count), ret_mean=venv.ret_rms.mean,
                 ret_var=venv.ret_rms.var, ret_count=np.float64(venv.ret_rms.count),
                 clip_obs=np.float64(venv.clip_obs), clip_reward=np.float64(venv.clip_reward),
                 epsilon=np.float64(venv.epsilon))

    meta.update(sb3_num_timesteps=int(model.num_timesteps),
                timesteps_done=int(model.num_timesteps) // slots_per_env)
    return commit(out, write, meta, meta["timesteps_done"], top_level=TOP_LEVEL)


def load_normalization(venv: VecNormalize, ckpt: Path) -> None:
    """The statistics of checkpoint directory ``ckpt`` into ``venv`` (resuming)."""
    with np.load(Path(ckpt) / NORMALIZATION, allow_pickle=False) as z:
        set_normalization_state(venv, {
            k: (z[f"{k}_mean"], z[f"{k}_var"], float(z[f"{k}_count"])) for k in ("obs", "ret")})


def read_obs_norm(ckpt: Path) -> dict[str, Any]:
    """The observation normalisation of checkpoint directory ``ckpt`` as a trained policy applies
    it (:func:`train.learners.sb3.venvs.obs_norm`'s layout)."""
    with np.load(Path(ckpt) / NORMALIZATION, allow_pickle=False) as z:
        return {"obs_mean": z["obs_mean"], "obs_var": z["obs_var"], "clip_obs": float(z["clip_obs"]),
                "epsilon": float(z["epsilon"])}
