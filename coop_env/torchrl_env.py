"""A batched TorchRL environment over :class:`coop_env.CoopPushCore` (needs ``torch`` and ``torchrl``,
imported here only).

``CoopPushTorchRLEnv(num_envs=B, **config)`` is a TorchRL ``EnvBase`` with ``batch_size = (B,)``, laid
out the way TorchRL's multi-agent envs (VMAS, PettingZoo) are, with one agent group of fingers:

- ``("fingers", "observation")`` (B, N, 18 + N): each finger's observation (as the PettingZoo views);
- ``"state"`` (B, 16 + 2N): the global state for centralized critics (``CoopPushCore.state``);
- ``("fingers", "action")`` (B, N, 2) in the action space of ``parallel_env`` (normalised [-1, 1]
  unless ``action_mode="force"``);
- ``("fingers", "reward")`` (B, N, 1): the shared team reward (eq. 43) repeated for every finger;
- ``"done"``, ``"terminated"``, ``"truncated"`` (B, 1): one episode end for the whole team;
- ``("fingers", "info")``: ``normal_force``, ``tangential_force`` (B, N) of each finger, and
  ``"info"``: ``pos_err`` (m), ``theta_err`` (rad), ``max_normal`` (N), ``friction_power`` (W) (B,),
  the metrics of ``coop_env.layout.INFO_KEYS`` after every step (zeros after a reset);
- ``("episode", <metric>)`` (B,): the evaluation metrics of the episode so far
  (:data:`coop_env.metrics.METRICS`: ``rms_pos_err``, ``rms_theta_err``, ``mean_max_normal``,
  ``peak_normal``, ``final_pos_err``, ``final_theta_err``, ``success``, ``return``), its
  ``length`` (steps) and ``terminated`` (0 or 1), so at an episode's last step (``done``) they are
  that episode's metrics, defined as in ``coop-push evaluate`` (zeros after a reset).

Configuration: the keywords of :func:`coop_env.make_config` (``CoopPushTorchRLEnv(num_envs=8,
task="figure8", preset="paper")``, as TorchRL's own ``VmasEnv`` and ``GymEnv`` take their
environment's keywords), or ``config=`` an :class:`coop_env.EnvConfig` made by ``make_config``; a
``dict`` for ``config`` raises ``TypeError`` (unpack it: ``CoopPushTorchRLEnv(8, **d)``).

Partial resets follow TorchRL's ``"_reset"`` mask (collectors reset only the finished environments);
``set_seed(s)`` reseeds every environment's generator, as ``CoopPushCore.reset(seed=s)``.

The PettingZoo view works with TorchRL's own wrapper too (one env at a time, slower)::

    PettingZooWrapper(coop_env.parallel_env(), group_map={"fingers": env.possible_agents},
                      return_state=True)
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .config import EnvConfig, make_config
from .core import CoopPushCore
from .layout import agent_names
from .metrics import METRICS, EpisodeMetrics
from .views import action_box

#: the agent group's name (one group: every finger runs the same kind of policy)
GROUP = "fingers"
#: per-finger info entries (B, N) and their ``CoopPushCore.step`` info keys
FINGER_INFO = {"normal_force": "normal_forces", "tangential_force": "tangential_forces"}
#: env-level info entries (B,), the evaluation metrics
ENV_INFO = ("pos_err", "theta_err", "max_normal", "friction_power")

#: the per-episode metrics entry ``("episode", k)``, ``k`` in :data:`EPISODE_KEYS`
EPISODE = "episode"
#: the metrics of :data:`coop_env.metrics.METRICS`, the episode's length (steps) and terminated (0/1)
EPISODE_KEYS = (*METRICS, "length", "terminated")

__all__ = ["CoopPushTorchRLEnv", "GROUP", "FINGER_INFO", "ENV_INFO", "EPISODE", "EPISODE_KEYS"]


class CoopPushTorchRLEnv(EnvBase):
    """TorchRL env of ``num_envs`` coop-push environments stepped together (see module docstring).

    Keywords: ``num_envs`` (>= 1), ``device`` (the tensors' device; simulation is on the CPU),
    ``seed`` (optional, as :meth:`set_seed`), ``config=EnvConfig`` or the configuration keywords
    of :func:`coop_env.make_config` (bad ones raise its ``ValueError``; a ``config`` that is not an
    ``EnvConfig`` raises ``TypeError``)."""

    batch_locked = True

    def __init__(self, num_envs: int = 1, device: Any = "cpu", seed: int | None = None,
                 config: EnvConfig | None = None, **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if config is not None and not isinstance(config, EnvConfig):
            hint = " (unpack a dict: CoopPushTorchRLEnv(num_envs, **config))" if isinstance(config, dict) else ""
            raise TypeError(f"config must be an EnvConfig from coop_env.make_config(...) or None, with the "
                            f"configuration keywords given directly; got {type(config).__name__}{hint}")
        if config is not None and kwargs:
            raise ValueError(f"give config=EnvConfig or keywords, not both (got {sorted(kwargs)})")
        cfg = config if config is not None else make_config(**kwargs)
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.core = CoopPushCore(num_envs=int(num_envs), config=cfg)
        self.cfg = self.core.cfg
        self.n_fingers = n = self.core.n_fingers
        self.agent_names = agent_names(n)
        self.group_map = {GROUP: list(self.agent_names)}
        self.episode_metrics = EpisodeMetrics(int(num_envs))
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        B, N, dev = self.batch_size[0], self.n_fingers, self.device
        box = action_box(self.cfg)
        f32 = torch.float32
        finger = Composite(
            observation=Unbounded((B, N, self.core.obs_dim), dtype=f32, device=dev),
            info=Composite({k: Unbounded((B, N), dtype=f32, device=dev) for k in FINGER_INFO},
                           shape=(B, N), device=dev),
            shape=(B, N), device=dev)
        self.observation_spec = Composite(
            {GROUP: finger,
             "state": Unbounded((B, self.core.state().shape[1]), dtype=f32, device=dev),
             "info": Composite({k: Unbounded((B,), dtype=f32, device=dev) for k in ENV_INFO},
                               shape=(B,), device=dev),
             EPISODE: Composite({k: Unbounded((B,), dtype=f32, device=dev) for k in EPISODE_KEYS},
                                shape=(B,), device=dev)},
            shape=(B,), device=dev)
        low = torch.as_tensor(box.low, dtype=f32, device=dev).expand(B, N, 2)
        high = torch.as_tensor(box.high, dtype=f32, device=dev).expand(B, N, 2)
        self.action_spec = Composite(
            {GROUP: Composite(action=Bounded(low.clone(), high.clone(), (B, N, 2), dtype=f32, device=dev),
                              shape=(B, N), device=dev)}, shape=(B,), device=dev)
        self.reward_spec = Composite(
            {GROUP: Composite(reward=Unbounded((B, N, 1), dtype=f32, device=dev), shape=(B, N), device=dev)},
            shape=(B,), device=dev)
        self.done_spec = Composite(
            {k: Categorical(2, (B, 1), dtype=torch.bool, device=dev) for k in ("done", "terminated", "truncated")},
            shape=(B,), device=dev)

    # ------------------------------------------------------------------ helpers
    def _tensor(self, x: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x), dtype=dtype, device=self.device)

    def _out(self, obs: np.ndarray, info: dict[str, np.ndarray] | None, reward: np.ndarray | None,
             terminated: np.ndarray, truncated: np.ndarray) -> TensorDict:
        B, N = self.batch_size[0], self.n_fingers
        zeros = np.zeros(B)
        finger_info = {k: self._tensor(info[v] if info else np.zeros((B, N))) for k, v in FINGER_INFO.items()}
        group = {"observation": self._tensor(obs),
                 "info": TensorDict(finger_info, batch_size=(B, N), device=self.device)}
        if reward is not None:
            group["reward"] = self._tensor(reward)[:, None, None].expand(B, N, 1).clone()
        term, trunc = self._tensor(terminated, torch.bool)[:, None], self._tensor(truncated, torch.bool)[:, None]
        ep = self.episode_metrics.values()
        episode = {k: self._tensor(np.nan_to_num(ep[k]) if info else zeros) for k in EPISODE_KEYS}
        return TensorDict(
            {GROUP: TensorDict(group, batch_size=(B, N), device=self.device),
             "state": self._tensor(self.core.state()),
             "info": TensorDict({k: self._tensor(info[k] if info else zeros) for k in ENV_INFO},
                                batch_size=(B,), device=self.device),
             EPISODE: TensorDict(episode, batch_size=(B,), device=self.device),
             "done": term | trunc, "terminated": term, "truncated": trunc},
            batch_size=(B,), device=self.device)

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        ids = None
        if tensordict is not None and "_reset" in tensordict.keys():
            ids = np.flatnonzero(tensordict.get("_reset").reshape(-1).cpu().numpy())
        obs = self.core.reset(env_ids=ids)
        self.episode_metrics.reset(ids)
        done = self.core.done.copy()
        return self._out(obs, None, None, done, np.zeros_like(done))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        a = tensordict.get((GROUP, "action")).detach().cpu().numpy()
        obs, reward, terminated, truncated, info = self.core.step(a.astype(np.float64))
        self.episode_metrics.update(info, reward, terminated)
        return self._out(obs, info, reward, terminated, truncated)

    def _set_seed(self, seed: int | None) -> None:
        self.core.seed(None if seed is None else int(seed) % 2**63)
