"""The slot layout: how the agents of a batched core are laid out on Stable-Baselines3's "slots".

One core with ``M`` environments of ``N`` fingers is stepped at once; SB3 sees ``num_envs`` slots,
each with a flat observation and action:

- ``shared``: ``M * N`` slots, slot ``k`` = env ``k // N``, agent ``k % N``; slot observation the
  agent's own observation ``(obs_dim(N),)`` (``coop_env.layout``; the agent one-hot is part of it);
  slot action ``(2,)``.
- ``centralized``: ``M`` slots; all agents' observations concatenated ``(N obs_dim(N),)``; action
  ``(2 N,)`` = agent 0's ``(a_n, a_t)``, then agent 1's, ... With ``action="wrench"`` the action is
  the object wrench ``(3,)`` (:mod:`train.learners.sb3.wrench`).
- ``ctde``: ``M * N`` slots as ``shared``; slot observation ``[own observation (obs_dim(N)),
  the critic's part of the global state core.state()]``; slot action ``(2,)``. The actor reads the
  first :attr:`SlotLayout.actor_obs_dim` entries only, the critic all of them. The critic's part
  (``critic_state``, :data:`train.config.settings.CRITIC_STATES`) is every finger's last applied
  forces (``forces``, 2N entries) or the whole state (``state``, state_dim(N); runs written before
  the setting).

The training VecEnv (:class:`train.learners.sb3.vec_env.CoopPushVecEnv`), the networks and the
trained policies loaded back from a run all take their sizes, spaces and packing from here.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from gymnasium import spaces

from coop_env.layout import memory_channels, obs_dim, state_dim, state_layout
from train.config.settings import ACTIONS, CRITIC_STATES, TrainConfig

__all__ = ["SlotLayout", "WRENCH_DIM"]

#: the object wrench (F_x, F_y, T) of ``action="wrench"``
WRENCH_DIM = 3


@dataclass(frozen=True)
class SlotLayout:
    """Sizes, spaces and packing of the slots of ``mode`` for ``n_fingers`` fingers."""

    mode: str
    n_fingers: int
    action: str = "finger"
    #: the memory channels of the environment's observation (``coop_env.layout.memory_channels``)
    memory: tuple[str, ...] = ()
    #: what a ``ctde`` slot carries of the global state for the critic (:data:`CRITIC_STATES`)
    critic_state: str = "forces"

    @classmethod
    def of(cls, mode: str, config, action: str = "finger", critic_state: str = "forces") -> SlotLayout:
        """The layout of ``mode`` for an ``EnvConfig`` (its fingers and memory channels)."""
        return cls(mode, config.n_fingers, action, memory_channels(config.memory), critic_state)

    def __post_init__(self) -> None:
        if self.mode not in TrainConfig.MODES:
            raise ValueError(f"mode must be one of {TrainConfig.MODES}, got {self.mode!r}")
        if self.action not in ACTIONS:
            raise ValueError(f"action must be one of {ACTIONS}, got {self.action!r}")
        if self.action == "wrench" and self.mode != "centralized":
            raise ValueError(f"action='wrench' needs mode='centralized' (one policy outputs the object's "
                             f"wrench), got mode={self.mode!r}")
        if self.critic_state not in CRITIC_STATES:
            raise ValueError(f"critic_state must be one of {CRITIC_STATES}, got {self.critic_state!r}")

    @cached_property
    def obs_dim(self) -> int:
        """One agent's observation (``18 + N``, plus the memory channels)."""
        return obs_dim(self.n_fingers, self.memory)

    @cached_property
    def state_dim(self) -> int:
        """The global state (``16 + 2 N``, plus the memory channels it carries)."""
        return state_dim(self.n_fingers, self.memory)

    @cached_property
    def critic_state_slice(self) -> slice:
        """The entries of ``core.state()`` a ``ctde`` slot observation carries for the critic."""
        return state_layout(self.n_fingers, self.memory).finger_forces if self.critic_state == "forces" else slice(None)

    @cached_property
    def critic_state_dim(self) -> int:
        """How many entries of the global state a slot observation carries (0 but in ``ctde``)."""
        if not self.needs_state:
            return 0
        return len(range(self.state_dim)[self.critic_state_slice])

    @cached_property
    def slots_per_env(self) -> int:
        return 1 if self.mode == "centralized" else self.n_fingers

    @cached_property
    def needs_state(self) -> bool:
        """Whether a slot observation holds the global state (``ctde``)."""
        return self.mode == "ctde"

    @cached_property
    def slot_obs_dim(self) -> int:
        if self.mode == "centralized":
            return self.n_fingers * self.obs_dim
        return self.obs_dim + self.critic_state_dim

    @cached_property
    def actor_obs_dim(self) -> int:
        """What the actor reads: the first entries of a slot observation (all but ``ctde``'s state)."""
        return self.slot_obs_dim - self.critic_state_dim

    @cached_property
    def action_dim(self) -> int:
        """A slot's action: 3 (wrench), ``2 N`` (centralized) or 2 (one finger)."""
        if self.action == "wrench":
            return WRENCH_DIM
        return 2 * self.n_fingers if self.mode == "centralized" else 2

    @property
    def observation_space(self) -> spaces.Box:
        return spaces.Box(-np.inf, np.inf, shape=(self.slot_obs_dim,), dtype=np.float32)

    @property
    def action_space(self) -> spaces.Box:
        """Normalised actions in ``[-1, 1]`` (SB3's recommended symmetric box)."""
        return spaces.Box(-1.0, 1.0, shape=(self.action_dim,), dtype=np.float32)

    def slot_env(self, slot: int) -> int:
        """Index of the simulated environment behind ``slot``."""
        return int(slot) // self.slots_per_env

    def slot_agent(self, slot: int) -> int | None:
        """Agent index behind ``slot`` (``None`` in centralized mode: all agents)."""
        return None if self.mode == "centralized" else int(slot) % self.n_fingers

    def slot_observations(self, obs: np.ndarray, state: np.ndarray | None = None) -> np.ndarray:
        """Core observations (M, N, obs_dim) (and ``state`` (M, state_dim) for ``ctde``) -> slot
        observations (M * slots_per_env, slot_obs_dim), float32."""
        M = obs.shape[0]
        if self.mode == "centralized":
            return np.ascontiguousarray(obs.reshape(M, -1), dtype=np.float32)
        if self.mode == "shared":
            return np.ascontiguousarray(obs.reshape(M * self.n_fingers, -1), dtype=np.float32)
        if state is None:
            raise ValueError("ctde slot observations need the global state")
        D = self.obs_dim
        out = np.empty((M, self.n_fingers, self.slot_obs_dim), dtype=np.float32)
        out[:, :, :D] = obs
        out[:, :, D:] = state[:, None, self.critic_state_slice]
        return out.reshape(M * self.n_fingers, -1)

    def core_actions(self, actions: np.ndarray, n_envs: int) -> np.ndarray:
        """Slot finger actions -> core actions (n_envs, N, 2)."""
        return np.asarray(actions, dtype=float).reshape(n_envs, self.n_fingers, 2)
