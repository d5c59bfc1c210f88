"""An RLlib run directory loaded back as a batched policy.

The RLModules of the run's last whole checkpoint (``RLModule.from_checkpoint``, which unpickles:
trusted checkpoints only, a warning says so on every load) act with deterministic actions (the
Gaussian mean of each finger's module, clipped to [-1, 1]) through the interface of
``baselines.policy``: ``reset(env_ids)``, ``act_batch(obs, state)``, ``act(observations, state)``.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from coop_env import EnvConfig
from coop_env.layout import agent_names
from train.config.settings import RLlibConfig
from train.learners.rllib.algorithm import module_ids
from train.learners.rllib.training import RLLIB_DIR
from train.runs.run_dir import Run, check_env_config

__all__ = ["RLlibPolicy", "load_policy"]


class RLlibPolicy:
    """A trained RLlib run as a batched policy (``act_batch(obs, state) -> (B, N, 2)``)."""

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

    def _mean(self, module: Any, x: np.ndarray) -> np.ndarray:
        from ray.rllib.core import Columns  # ray: optional (.[ray])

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


def load_policy(run: Run, config: EnvConfig | None = None, num_envs: int = 1, core: Any = None,
                base_policy: Any = None, ignore_reward: bool = False) -> RLlibPolicy:
    """The RLModules of the RLlib run ``run`` as a batched policy for ``num_envs`` envs of
    ``config`` (``None``: the run's own; see :func:`train.runs.run_dir.check_env_config`).
    ``core`` and ``base_policy`` are not used (no RLlib method is residual)."""
    try:
        from ray.rllib.core.rl_module.rl_module import RLModule  # ray: optional (.[ray])
    except ImportError as e:
        raise ValueError(f"{run.path} is an RLlib run; loading it needs ray[rllib] "
                         "(pip install coop-push[ray])") from e
    config = check_env_config(run, config, ignore_reward)
    mode = RLlibConfig.from_dict(run.meta["training"]).mode
    root = Path(run.checkpoint) / RLLIB_DIR / "learner_group" / "learner" / "rl_module"
    print(f"warning: {run.name} is an RLlib checkpoint; loading it unpickles its files, which can run "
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
    return RLlibPolicy(mods, mode, config, num_envs, name=run.name)
