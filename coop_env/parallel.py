"""PettingZoo views of the cooperative-pushing task: ``parallel_env``, ``env`` (AEC), ``raw_env``.

The ParallelEnv is a thin view of :class:`coop_env.core.CoopPushCore` with ``num_envs=1`` (the
single env is the batch of one, not a second physics path).
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils import wrappers
from pettingzoo.utils.conversions import parallel_to_aec_wrapper

from .config import EnvConfig, make_config
from .core import FRICTION_OPTIONS, CoopPushCore
from .layout import ACTION_DIM, AGENT_INFO_KEYS, agent_names
from .views import SingleCoreView, action_box, as_real_array, observation_box

__all__ = ["CoopPushParallelEnv", "parallel_env", "raw_env", "env"]


def _known_options(options: Any) -> dict[str, Any] | None:
    """The friction keys of PettingZoo ``reset`` options; other keys are ignored with a warning."""
    if options is None:
        return None
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = [k for k in options if k not in FRICTION_OPTIONS]
    if unknown:
        warnings.warn(f"reset options {unknown} are not used (ignored); the env reads "
                      f"{sorted(FRICTION_OPTIONS)}", UserWarning, stacklevel=3)
    return {k: v for k, v in options.items() if k in FRICTION_OPTIONS} or None


class CoopPushParallelEnv(SingleCoreView, ParallelEnv):
    """Cooperative dynamic pushing of a planar rigid body by N fingers (PettingZoo ParallelEnv).

    Agents ``finger_0 ... finger_{N-1}`` (default N = 3, the paper's contacts, eq. 39) each choose
    the contact force of one finger; the reward is shared (a mirror of the paper's objective, eq. 2).

    | | |
    | --- | --- |
    | Agents | ``finger_i``, i < N (3 by default) |
    | Action (per agent) | ``Box(-1, 1, (2,), float32)``; ``action_mode='force'``: ``(F_n, F_t)`` N |
    | Observation (per agent) | ``Box(-inf, inf, (obs_dim(N),), float32)``, object frame, order 1 |
    | State | ``Box(-inf, inf, (state_dim(N),), float32)``, world frame (``state()``) |
    | Import | ``coop_env.parallel_env(**config)``, ``coop_env.env(**config)`` (AEC) |

    Observation of agent i and the state: named slices of :func:`coop_env.layout.obs_layout` and
    :func:`coop_env.layout.state_layout` (the table of entries and scales is
    :func:`coop_env.layout.observation_table`): pose, velocity and reference errors in the object
    frame, ``cos theta``, ``sin theta``, the agent's contact point and normal, its one-hot index.

    Reward (every agent): ``w_pos exp(-|e_p|/0.05) + w_theta exp(-|e_theta|/0.2)
    - w_force max_i F_in / F_scale - w_termination [terminated]``.

    Episode end: *terminated* when the tracking error exceeds ``termination`` bounds (default
    0.5 m, 1.5 rad; never for ``task='paper'`` or ``termination=None``) or the state is not
    finite; *truncated* after ``max_cycles`` control steps. Then ``agents`` becomes empty.

    ``infos[agent]`` after a step: the Gymnasium view's keys (:data:`coop_env.layout.INFO_KEYS`:
    ``pos_err`` (m), ``theta_err`` (rad), ``max_normal`` (N), ``normal_forces`` and
    ``tangential_forces`` (N,) of all agents, ``friction_power`` (W), ``time`` (s)) plus
    ``normal_force`` and ``tangential_force`` of that agent (N). Reset infos are empty dicts.

    Arguments: the configuration keywords of :func:`coop_env.make_config` (``task``, ``preset``,
    ``f_max``, ``mu_f``, ``control_dt``, ``physics_dt``, ``max_cycles``, ``body``, ``contacts``,
    ``reward_weights``, ``termination``, ``render_mode``, ``action_mode``, ``quadrature``,
    ``require_force_closure``, ``render_pressure``), or ``config=EnvConfig``.

    Bad input at step time (NaN/inf, wrong shape, non-numeric dtype, missing or unknown agents,
    stepping before ``reset`` or after every agent is done) raises ``ValueError`` (``TypeError``
    for a dtype) and leaves the state unchanged.

    Version history: v0 (this version).
    """

    metadata = {
        "name": "coop_push_v0",
        "render_modes": ["human", "rgb_array"],
        "is_parallelizable": True,
        "render_fps": 100,
    }

    def __init__(self, config: EnvConfig | None = None, **kwargs: Any):
        self.core = CoopPushCore(num_envs=1, config=config if config is not None
                                 else make_config(**kwargs))
        cfg = self.cfg = self.core.cfg
        self.n_fingers = n = cfg.n_fingers
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / cfg.control_dt}
        self.render_mode = cfg.render_mode
        self.possible_agents = agent_names(n)
        self.agents: list[str] = []
        self.state_space = observation_box(self.core.state_dim)
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._act = np.zeros((1, n, ACTION_DIM))
        self._renderer = None
        self._has_reset = False
        self.observation_spaces = {a: observation_box(self.core.obs_dim) for a in self.possible_agents}
        self.action_spaces = {a: action_box(cfg) for a in self.possible_agents}

    @property
    def max_cycles(self) -> int:
        """Truncation horizon (control steps); the core truncates (PettingZoo's tests set it)."""
        return self.core.cfg.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"max_cycles must be a positive int, got {value!r}")
        self.core.cfg = self.cfg = dataclasses.replace(self.core.cfg, max_cycles=int(value))

    # ------------------------------------------------------------------ spaces
    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    def observation_space(self, agent: str) -> spaces.Box:
        """The same object at each call (PettingZoo's API), also in a pickled copy."""
        self._check_agent(agent)
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The same object at each call (its sampling stream is the env's, also in a pickled copy)."""
        self._check_agent(agent)
        return self.action_spaces[agent]

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode; ``seed`` reseeds the env's generator (``None`` continues its stream).

        ``options``: exact friction parameters of the episode (``coop_env.core.FRICTION_OPTIONS``,
        e.g. ``{"mu": 0.4, "mass_scale": 1.1}``), read back by ``core.friction_params()``; bad
        values raise ``ValueError``. Other keys are ignored with a warning (PettingZoo's API tests
        reset with a placeholder option)."""
        obs = self.core.reset(seed=seed, options=_known_options(options))[0]
        self.agents = self.possible_agents[:]
        self._has_reset = True
        if self._renderer is not None:
            self._renderer.reset()
        if self.render_mode == "human":
            self.render()
        return ({a: obs[i] for i, a in enumerate(self.agents)},
                {a: {} for a in self.agents})

    def _gather(self, actions: Any) -> np.ndarray:
        """Validate the action dict completely, before the simulator is touched."""
        if not self.agents:
            if not self._has_reset:
                raise ValueError("step() called before reset(); call reset() first")
            raise ValueError("step() called after every agent is done (terminated or "
                             "truncated); call reset() to start a new episode")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict {{agent: action}} for agents {self.agents}, "
                            f"got {type(actions).__name__}")
        buf = self._act
        shape = (ACTION_DIM,)
        for i, agent in enumerate(self.agents):
            try:
                a = actions[agent]
            except KeyError:
                raise ValueError(f"missing action for agent {agent!r}; expected actions for "
                                 f"{self.agents}") from None
            if type(a) is np.ndarray and a.shape == shape and a.dtype.kind == "f":
                buf[0, i] = a
            else:
                buf[0, i] = as_real_array(a, shape, f"action of agent {agent!r}")
        if len(actions) != len(self.agents):
            extra = [k for k in actions if k not in self._index or k not in self.agents]
            raise ValueError(f"actions for unknown agents {extra}; expected exactly {self.agents}")
        if not np.isfinite(buf).all():
            bad = [a for i, a in enumerate(self.agents) if not np.isfinite(buf[0, i]).all()]
            raise ValueError(f"action of agent {bad[0]!r} is not finite: "
                             f"{np.asarray(actions[bad[0]]).tolist()}; expected finite values")
        return buf

    def step(self, actions: dict[str, Any]):
        """One control period (``control_dt``); returns PettingZoo's five dicts."""
        buf = self._gather(actions)
        core = self.core
        # _gather validated shape, dtype and finiteness into a float64 buffer: skip the core's checks
        obs, r, terminated, truncated, shared = core.step_single(buf, checked=True)
        o = obs[0]
        nk, tk = AGENT_INFO_KEYS
        own = zip(shared["normal_forces"].tolist(), shared["tangential_forces"].tolist())
        observations, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for i, (a, (fn, ft)) in enumerate(zip(self.agents, own)):
            observations[a] = o[i]
            rewards[a] = r
            terms[a] = terminated
            truncs[a] = truncated
            infos[a] = {**shared, nk: fn, tk: ft}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terms, truncs, infos



def parallel_env(**config: Any) -> CoopPushParallelEnv:
    """The PettingZoo ParallelEnv; keywords as :func:`coop_env.make_config`."""
    return CoopPushParallelEnv(**config)


class _CoopPushAEC(parallel_to_aec_wrapper):
    """``parallel_to_aec`` that checks each action on the acting agent's own ``step`` (the
    plain wrapper only stores it, so a bad action would surface, and stick, at the cycle's end)."""

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if action is not None and not (self.terminations.get(agent) or self.truncations.get(agent)):
            action = as_real_array(action, (ACTION_DIM,), f"action of agent {agent!r}")
        super().step(action)


def raw_env(**config: Any) -> AECEnv:
    """The AEC view of :func:`parallel_env` (``parallel_to_aec``, actions checked per step,
    without extra wrappers)."""
    return _CoopPushAEC(CoopPushParallelEnv(**config))


def env(**config: Any) -> AECEnv:
    """The AEC environment as PettingZoo modules build it: :func:`raw_env` wrapped in
    ``OrderEnforcingWrapper``. Actions out of range are clipped by the simulator (documented),
    so no ``ClipOutOfBoundsWrapper`` is applied."""
    return wrappers.OrderEnforcingWrapper(raw_env(**config))
