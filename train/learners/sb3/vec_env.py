"""Stable-Baselines3 ``VecEnv`` adapter over the batched core :class:`coop_env.CoopPushCore`.

One core with ``M`` environments is stepped at once (no ``M`` separate env objects, no
SuperSuit); its ``M x N`` agents are laid out on SB3 "slots" by the mode's
:class:`train.learners.sb3.layout.SlotLayout` (``shared``, ``centralized``, ``ctde``).

Rewards: the team reward (paper eq. 2 tracking plus force objective, see ``coop_env.core``) is
given to every slot of an environment.

Episodes and SB3's episode bookkeeping: each slot is its own "episode stream". In ``shared`` and
``ctde`` modes the N slots of one environment end together and all carry the team return, so
``VecMonitor``'s ``ep_rew_mean`` / ``ep_len_mean`` and ``evaluate_policy``'s mean reward are the
team's mean episode return and length (each environment counted N times; the mean is unchanged).
``evaluate_policy(n_eval_episodes=k)`` counts slot-episodes: ``k`` slot-episodes are
``k / N`` environment episodes. Use :mod:`train.evaluation.protocol` for the evaluation protocol.

Auto-reset follows SB3: when an environment ends, its slots report ``done=True``, the info holds
``"terminal_observation"`` (the last observation of the finished episode) and
``"TimeLimit.truncated"`` is ``True`` only when the episode was cut by ``max_cycles`` and not
terminated (failure); the returned observation is the first one of the next episode.

Seeding: ``seed(s)`` (or the ``seed`` argument) takes effect at the next ``reset()``, which
reseeds the core (environment ``i`` uses ``SeedSequence(s).spawn(M)[i]``). With
``fixed_seed=True`` every ``reset()`` reseeds with the same seed, so an evaluation env replays the
same held-out episodes at each evaluation (evaluation envs).

Excess-force shaping (``excess_weight > 0``, training only): each env's reward less
``excess_weight * excess_force() / F_scale``, the force the fingers spent beyond the least that
applies their wrench (eq. 37).

Quadratic position-error shaping (:attr:`CoopPushVecEnv.pos_sq_weight` set > 0, training only): each env's reward less
``pos_sq_weight * (|e_p| / REWARD_POS_SCALE)^2``.

Force-price curriculum (:attr:`CoopPushVecEnv.force_weight`, training only): setting it to ``w``
subtracts ``(w - w_env) * max_i F_in / F_scale`` from each env's reward, so the team reward's force
term is priced at ``w`` instead of the env's ``reward_weights['force']``.

Residual (``residual=True``): the applied action is ``clip(a_baseline + residual_scale * a, -1,
1)``, where ``a_baseline`` comes from ``baselines.policy.make_policy("baseline", cfg, M)``
evaluated on ``core.observations()`` and ``core.state()`` before each step.

SB3 2.9 ships a checker for single Gymnasium envs only (``stable_baselines3.common.env_checker.
check_env``); :func:`check_vecenv` runs the equivalent checks on a ``VecEnv`` (spaces, shapes,
dtypes, auto-reset, infos, ``VecCheckNan``) and is used in the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecCheckNan, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn
from stable_baselines3.common.vec_env.util import obs_space_info

from baselines.coordination import least_max_normal
from baselines.policy import make_policy
from coop_env import CoopPushCore, EnvConfig, make_config
from coop_env.layout import REWARD_POS_SCALE, agent_names
from train.config.settings import DEFAULT_RESIDUAL_SCALE
from train.learners.sb3.layout import SlotLayout

__all__ = ["CoopPushVecEnv", "check_vecenv", "make_baseline_policy"]


def make_baseline_policy(cfg: EnvConfig, num_envs: int, core: CoopPushCore | None = None):
    """The paper's planner as a batched policy (``baselines.policy.make_policy("baseline")``),
    the base of the residual methods."""
    return make_policy("baseline", cfg, num_envs, core=core)


def _check_weight(name: str, w: Any) -> None:
    """``ValueError`` naming ``name`` unless ``w`` is a non-negative finite number."""
    if isinstance(w, bool) or not isinstance(w, (int, float, np.floating)) or not np.isfinite(w) or w < 0:
        raise ValueError(f"{name} must be a non-negative finite number, got {w!r}")


class CoopPushVecEnv(VecEnv):
    """SB3 ``VecEnv`` on one batched core (see the module docstring for the slot layout).

    Arguments:
        num_envs: number of simulated environments ``M`` (not slots; see ``num_envs`` attribute,
            which SB3 requires to be the number of slots).
        config: an :class:`coop_env.EnvConfig`; or give configuration keywords instead.
        mode: ``"shared"``, ``"centralized"`` or ``"ctde"``.
        residual: add the baseline's action to the agent's (see module docstring).
        residual_scale: scale of the learned action in residual mode.
        seed: seed used at the first ``reset()`` (``None``: fresh entropy).
        fixed_seed: reseed with ``seed`` at every ``reset()`` (evaluation envs).
        baseline_policy: a policy with ``reset(env_ids)`` / ``act_batch(obs, state)`` to use as
            the residual's base instead of the default baseline (for tests).
    """

    #: what a slot's action is (the layout's ``action``): finger actions here, the wrench in
    #: :class:`train.learners.sb3.wrench.WrenchVecEnv`
    action = "finger"

    def __init__(self, num_envs: int = 1, config: EnvConfig | None = None, mode: str = "shared",
                 residual: bool = False, residual_scale: float = DEFAULT_RESIDUAL_SCALE,
                 seed: int | None = None, fixed_seed: bool = False, baseline_policy: Any = None,
                 stagger: bool = False, critic_state: str = "forces", excess_weight: float = 0.0,
                 **kwargs: Any):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if config is not None and kwargs:
            raise ValueError(f"give either config or configuration keywords, not both (got {sorted(kwargs)})")
        if not (isinstance(residual_scale, (int, float)) and residual_scale > 0):
            raise ValueError(f"residual_scale must be a positive number, got {residual_scale!r}")
        _check_weight("excess_weight", excess_weight)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))
                                 or seed < 0):
            raise ValueError(f"seed must be a non-negative int or None, got {seed!r}")
        cfg = config if config is not None else make_config(**kwargs)
        if cfg.action_mode != "normalized":
            raise ValueError(f"the SB3 adapter needs action_mode='normalized' (actions in [-1, 1]), got "
                             f"action_mode={cfg.action_mode!r}")
        self.layout = layout = SlotLayout.of(mode, cfg, self.action, critic_state)
        self.cfg = cfg
        self.mode = mode
        self.core = CoopPushCore(int(num_envs), config=cfg)
        self.n_sim_envs = M = int(num_envs)
        self.n_agents = cfg.n_fingers
        self.agents = agent_names(self.n_agents)
        self.residual = bool(residual)
        self.residual_scale = float(residual_scale)
        self.excess_weight = float(excess_weight)
        self._pos_sq_weight = 0.0
        self._force_extra = 0.0  # force_weight less the env's
        self.render_mode = None
        self.slots_per_env = layout.slots_per_env
        self._slot_attrs: dict[str, list[Any]] = {}
        self._seed = None if seed is None else int(seed)
        self.fixed_seed = bool(fixed_seed)
        self.stagger = bool(stagger)
        self._cut = np.zeros(M, dtype=np.int64)  # > 0: end this env's episode at this length
        self._actions: np.ndarray | None = None
        self.base_policy = baseline_policy
        if self.residual and self.base_policy is None:
            self.base_policy = make_baseline_policy(cfg, M, core=self.core)
        self._obs = self.core.observations()
        super().__init__(M * layout.slots_per_env, layout.observation_space, layout.action_space)

    # ------------------------------------------------------------------ layout
    def slot_env(self, slot: int) -> int:
        """Index of the simulated environment behind ``slot``."""
        return self.layout.slot_env(slot)

    def slot_agent(self, slot: int) -> int | None:
        """Agent index behind ``slot`` (``None`` in centralized mode: all agents)."""
        return self.layout.slot_agent(slot)

    def _slot_obs(self) -> np.ndarray:
        state = self.core.state() if self.layout.needs_state else None
        return self.layout.slot_observations(self._obs, state)

    # ------------------------------------------------------------------ VecEnv API
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed used at the next ``reset()``; returns it once per slot."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
        self._seed = int(seed)
        return [self._seed] * self.num_envs

    def reset(self):
        seed = self._seed
        self._obs = self.core.reset(seed=seed)
        self._cut[:] = 0
        if self.stagger:  # first episodes cut at random lengths (from the reset's seed)
            rng = np.random.default_rng(np.random.SeedSequence([0 if seed is None else seed, 7]))
            self._cut[:] = rng.integers(1, self.cfg.max_cycles + 1, self.n_sim_envs)
        if not self.fixed_seed:
            self._seed = None
        if self.base_policy is not None:
            self.base_policy.reset(None)
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_options()
        return self._slot_obs()

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if a.shape != (self.num_envs, *self.action_space.shape):
            raise ValueError(f"actions must have shape {(self.num_envs, *self.action_space.shape)}, "
                             f"got {a.shape}")
        self._actions = a

    def applied_actions(self, actions: np.ndarray) -> np.ndarray:
        """Core actions (M, N, 2) actually applied for slot ``actions`` (adds the residual base)."""
        a = self.layout.core_actions(actions, self.n_sim_envs)
        if self.residual:
            base = np.asarray(self.base_policy.act_batch(self._obs, self.core.state()), dtype=float)
            a = np.clip(base + self.residual_scale * np.clip(a, -1.0, 1.0), -1.0, 1.0)
        return a

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        a = self.applied_actions(self._actions)
        self._actions = None
        obs, reward, terminated, truncated, info = self.core.step(a)
        if self._pos_sq_weight:
            reward = reward - self._pos_sq_weight * (info["pos_err"] / REWARD_POS_SCALE) ** 2
        if self.excess_weight:
            reward = reward - self.excess_weight * self.excess_force() / self.cfg.force_scale
        if self._force_extra:
            reward = reward - self._force_extra * self.core.forces[..., 0].max(axis=1) / self.cfg.force_scale
        spe = self.slots_per_env
        if self.stagger:
            cut = (self._cut > 0) & (self.core.steps >= self._cut) & ~terminated
            truncated = truncated | cut
            self.core.truncate(cut)
        done_env = terminated | truncated
        rewards = np.repeat(reward.astype(np.float32), spe)
        dones = np.repeat(done_env, spe)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done_env.any():  # the core's autoreset; here only its results turned into SB3's infos
            obs, final = self.core.reset_done(obs, final_state=self.layout.needs_state)
            ids = final["reset_ids"]
            last = self.layout.slot_observations(final["final_obs"], final.get("final_state"))
            for r, j in enumerate(ids):
                trunc = bool(truncated[j] and not terminated[j])
                for s in range(spe):
                    infos[j * spe + s]["terminal_observation"] = last[r * spe + s]
                    infos[j * spe + s]["TimeLimit.truncated"] = trunc
            self._cut[ids] = 0
            if self.base_policy is not None:
                self.base_policy.reset(ids)
        self._obs = obs
        return self._slot_obs(), rewards, dones, infos

    def excess_force(self) -> np.ndarray:
        """(M,) each env's ``max_i F_in`` of its last step less the least that applies the same
        wrench (:func:`baselines.coordination.least_max_normal`, each env's own finger friction):
        the force of ``excess_weight``'s shaping term."""
        forces = self.core.forces
        need = least_max_normal(self.core.W, forces, self.core.mu_f_true, self.cfg.f_max)
        return np.maximum(forces[..., 0].max(axis=1) - need, 0.0)

    @property
    def pos_sq_weight(self) -> float:
        """The weight of the training-only quadratic position-error term (``TrainConfig.pos_sq_weight``;
        0 unless set)."""
        return self._pos_sq_weight

    @pos_sq_weight.setter
    def pos_sq_weight(self, w: float) -> None:
        _check_weight("pos_sq_weight", w)
        self._pos_sq_weight = float(w)

    @property
    def force_weight(self) -> float:
        """The weight of ``max_i F_in / F_scale`` in the training reward: the env's
        ``reward_weights['force']`` unless set (the curriculum of ``TrainConfig.final_force_weight``)."""
        return self.cfg.reward_weights["force"] + self._force_extra

    @force_weight.setter
    def force_weight(self, w: float) -> None:
        _check_weight("force_weight", w)
        self._force_extra = float(w) - self.cfg.reward_weights["force"]

    def close(self) -> None:
        return None

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Per-slot attributes: ``env_index``, ``agent_index``, ``agent`` (name, or ``None`` in
        centralized mode), values set with :meth:`set_attr`, attributes of this adapter, then of
        the core (arrays with the environment axis first are indexed by the slot's env)."""
        idx = self._indices(indices)
        if attr_name == "env_index":
            return [self.slot_env(i) for i in idx]
        if attr_name == "agent_index":
            return [self.slot_agent(i) for i in idx]
        if attr_name == "agent":
            return [None if self.slot_agent(i) is None else self.agents[self.slot_agent(i)]
                    for i in idx]
        if attr_name in self._slot_attrs:
            return [self._slot_attrs[attr_name][i] for i in idx]
        if attr_name in ("render_mode", "cfg", "mode", "residual", "n_agents", "agents"):
            return [getattr(self, attr_name)] * len(idx)
        if hasattr(self.core, attr_name):
            v = getattr(self.core, attr_name)
            if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == self.n_sim_envs:
                return [v[self.slot_env(i)] for i in idx]
            return [v] * len(idx)
        raise AttributeError(f"CoopPushVecEnv slots have no attribute {attr_name!r}")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Store a per-slot value (read back by :meth:`get_attr`); the simulation is unchanged."""
        store = self._slot_attrs.setdefault(attr_name, [None] * self.num_envs)
        for i in self._indices(indices):
            store[i] = value

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None,
                   **method_kwargs) -> list[Any]:
        """Call a method of the shared core once and return its result for each selected slot
        (all slots share one batched simulator); ``render`` is a stub returning ``None``."""
        idx = self._indices(indices)
        if method_name == "render":
            return [None] * len(idx)
        fn = getattr(self.core, method_name, None)
        if fn is None or not callable(fn):
            raise AttributeError(f"the core has no method {method_name!r}")
        result = fn(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Render stub: the adapter does not render (use ``coop-push render``)."""
        return [None] * self.num_envs

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return None


def check_vecenv(venv: VecEnv, n_steps: int = 20) -> None:
    """SB3-style checks of a ``VecEnv`` (SB3 2.9 checks single Gymnasium envs only).

    Checks: Box spaces of float32 with finite action bounds in [-1, 1]; ``reset()`` and
    ``step()`` shapes, dtypes and containment in the observation space; rewards finite float
    array (num_envs,), dones bool (num_envs,), one info dict per env; auto-reset infos carry a
    ``terminal_observation`` of the right shape and a bool ``TimeLimit.truncated``; no NaN/inf
    (through SB3's ``VecCheckNan``); ``get_attr('render_mode')`` and ``env_is_wrapped`` answer
    per env. Raises ``AssertionError`` with the failing check.
    """
    obs_space, act_space = venv.observation_space, venv.action_space
    assert isinstance(obs_space, spaces.Box), "observation space must be a Box"
    assert isinstance(act_space, spaces.Box), "action space must be a Box"
    obs_space_info(obs_space)
    assert obs_space.dtype == np.float32, "observations should be float32"
    assert np.all(np.isfinite(act_space.low)) and np.all(np.isfinite(act_space.high)), \
        "continuous action bounds must be finite"
    assert np.all(act_space.low == -1) and np.all(act_space.high == 1), \
        "SB3 recommends a symmetric normalised action space [-1, 1]"
    n = venv.num_envs
    assert len(venv.get_attr("render_mode")) == n
    assert len(venv.env_is_wrapped(gym.Wrapper)) == n
    checked = VecCheckNan(venv, raise_exception=True)
    obs = checked.reset()
    assert isinstance(obs, np.ndarray) and obs.shape == (n, *obs_space.shape), \
        f"reset() observation shape {getattr(obs, 'shape', None)} != {(n, *obs_space.shape)}"
    assert obs.dtype == obs_space.dtype, f"reset() observation dtype {obs.dtype}"
    rng = np.random.default_rng(0)
    for _ in range(n_steps):
        act = rng.uniform(-1, 1, size=(n, *act_space.shape)).astype(np.float32)
        obs, rew, dones, infos = checked.step(act)
        assert obs.shape == (n, *obs_space.shape) and obs.dtype == obs_space.dtype
        assert all(obs_space.contains(o) for o in obs), "observation outside observation space"
        assert isinstance(rew, np.ndarray) and rew.shape == (n,), f"reward shape {np.shape(rew)}"
        assert np.all(np.isfinite(rew))
        assert isinstance(dones, np.ndarray) and dones.shape == (n,) and dones.dtype == bool
        assert isinstance(infos, (list, tuple)) and len(infos) == n
        for d, info in zip(dones, infos, strict=True):
            assert isinstance(info, dict)
            if d:
                assert info["terminal_observation"].shape == obs_space.shape
                assert isinstance(info["TimeLimit.truncated"], bool)
            else:
                assert "terminal_observation" not in info

