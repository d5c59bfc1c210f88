"""A trained SB3 network as a batched policy: ``reset(env_ids)``, ``act_batch(obs, state)``, ``act``.

Deterministic actions (the Gaussian mean, clipped to [-1, 1]), on the observations normalised with
the run's statistics, packed into slots by the run's :class:`train.learners.sb3.layout.SlotLayout`.
:class:`TrainedPolicy` acts with finger actions (plus the planner's action in residual mode);
:class:`WrenchTrainedPolicy` turns the network's wrench into finger actions through the minimax LP
(:class:`train.learners.sb3.wrench.WrenchMap`); :class:`RecurrentTrainedPolicy` carries an LSTM
policy's state from step to step. :func:`make_trained_policy` picks the class from the
training settings (the periodic evaluation during training and the loading of a run use it).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

from coop_env import CoopPushCore, EnvConfig
from coop_env.layout import agent_names
from train.config.methods import method_of
from train.config.settings import DEFAULT_RESIDUAL_SCALE, TrainConfig
from train.learners.sb3.layout import WRENCH_DIM, SlotLayout
from train.learners.sb3.vec_env import make_baseline_policy
from train.learners.sb3.wrench import WrenchMap, check_wrench_config

__all__ = ["TrainedPolicy", "WrenchTrainedPolicy", "RecurrentTrainedPolicy", "make_trained_policy"]


class TrainedPolicy:
    """A learned policy as a batched policy (``act_batch(obs, state) -> actions (B, N, 2)``).

    Arguments: the SB3 policy network, ``mode``, the env config, the batch size, observation-
    normalisation statistics (``obs_mean``, ``obs_var``, ``clip_obs``, ``epsilon``; ``None`` for
    no normalisation), residual settings, and (for residual) the core the base policy may read or
    the base policy itself.
    """

    action = "finger"

    def __init__(self, net: ActorCriticPolicy, mode: str, config: EnvConfig, num_envs: int = 1,
                 obs_norm: dict[str, Any] | None = None, residual: bool = False,
                 residual_scale: float = DEFAULT_RESIDUAL_SCALE, core: CoopPushCore | None = None,
                 base_policy: Any = None, name: str = "learned", critic_state: str = "forces"):
        self.net = net
        self.mode = mode
        self.config = config
        self.layout = SlotLayout.of(mode, config, self.action, critic_state)
        self.num_envs = int(num_envs)
        self.n_agents = config.n_fingers
        self.agents = agent_names(self.n_agents)
        self.obs_norm = obs_norm
        self.residual = bool(residual)
        self.residual_scale = float(residual_scale)
        self.name = name
        self.base_policy = base_policy
        if self.residual and self.base_policy is None:
            self.base_policy = make_baseline_policy(config, self.num_envs, core=core)

    def reset(self, env_ids: Any = None) -> None:
        if self.base_policy is not None:
            self.base_policy.reset(env_ids)

    def normalise(self, x: np.ndarray) -> np.ndarray:
        if self.obs_norm is None:
            return x
        n = self.obs_norm
        return np.clip((x - n["obs_mean"]) / np.sqrt(n["obs_var"] + n["epsilon"]),
                       -n["clip_obs"], n["clip_obs"]).astype(np.float32)

    def network_actions(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The network's deterministic slot actions for observations (B, N, obs_dim) and states."""
        x = self.normalise(self.layout.slot_observations(obs, np.asarray(state, dtype=np.float32)))
        with th.no_grad():
            return self.net._predict(th.as_tensor(x), deterministic=True).cpu().numpy()

    def act_batch(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Deterministic actions (B, N, 2) for observations (B, N, 18 + N) and states (B, S)."""
        obs = np.asarray(obs, dtype=np.float32)
        state = np.asarray(state, dtype=np.float32)
        B, N = obs.shape[:2]
        a = np.clip(self.network_actions(obs, state), -1.0, 1.0).reshape(B, N, 2).astype(float)
        if self.residual:
            base = np.asarray(self.base_policy.act_batch(obs, state), dtype=float)
            a = np.clip(base + self.residual_scale * a, -1.0, 1.0)
        return a

    def act(self, observations: dict[str, np.ndarray], state: np.ndarray) -> dict[str, np.ndarray]:
        """Single environment: ``{agent: obs}`` and state (S,) -> ``{agent: action (2,)}``."""
        obs = np.stack([observations[a] for a in self.agents])[None]
        acts = self.act_batch(obs, np.asarray(state)[None])[0]
        return {a: acts[i] for i, a in enumerate(self.agents)}


class WrenchTrainedPolicy(TrainedPolicy):
    """A trained wrench run as a batched policy (``act_batch(obs, state) -> actions (B, N, 2)``);
    the arguments of :class:`TrainedPolicy` (``mode`` must be ``"centralized"``)."""

    action = "wrench"

    def __init__(self, net: Any, mode: str, config: EnvConfig, num_envs: int = 1,
                 obs_norm: dict[str, Any] | None = None, residual: bool = False,
                 residual_scale: float = DEFAULT_RESIDUAL_SCALE, core: CoopPushCore | None = None,
                 base_policy: Any = None, name: str = "learned", critic_state: str = "forces"):
        super().__init__(net, mode, check_wrench_config(config), num_envs, obs_norm, residual,
                         residual_scale, core=core, base_policy=base_policy, name=name,
                         critic_state=critic_state)
        self.wrench_map = WrenchMap(self.config, self.num_envs, residual, residual_scale,
                                    planner=self.base_policy)

    def act_batch(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        state = np.asarray(state, dtype=float)
        a = self.network_actions(obs, state)
        return self.wrench_map.actions(a.reshape(obs.shape[0], WRENCH_DIM), state)


class RecurrentTrainedPolicy(TrainedPolicy):
    """A trained LSTM run (``recurrent``) as a batched policy: the arguments of :class:`TrainedPolicy`
    (``net``: sb3-contrib's ``MlpLstmPolicy``). The actor's LSTM state (hidden and cell) is carried
    from one ``act_batch`` to the next, one per slot (per environment; in ``shared`` mode per
    environment and finger), and zeroed by ``reset(env_ids)`` for those environments' slots (all for
    ``None``): the actions of ``RecurrentPPO.predict(obs, state, episode_start)`` with the state
    carried and ``episode_start`` true at each episode's first step. ``act_batch`` takes all
    ``num_envs`` environments at every step."""

    def __init__(self, net: Any, mode: str, config: EnvConfig, num_envs: int = 1,
                 obs_norm: dict[str, Any] | None = None, residual: bool = False,
                 residual_scale: float = DEFAULT_RESIDUAL_SCALE, core: CoopPushCore | None = None,
                 base_policy: Any = None, name: str = "learned", critic_state: str = "forces"):
        super().__init__(net, mode, config, num_envs, obs_norm, residual, residual_scale, core=core,
                         base_policy=base_policy, name=name, critic_state=critic_state)
        lstm = net.lstm_actor
        shape = (lstm.num_layers, self.num_envs * self.layout.slots_per_env, lstm.hidden_size)
        self.lstm_state: tuple[th.Tensor, th.Tensor] = (th.zeros(shape), th.zeros(shape))

    def reset(self, env_ids: Any = None) -> None:
        super().reset(env_ids)
        if env_ids is None:
            slots = slice(None)
        else:
            ids = np.atleast_1d(np.asarray(env_ids))
            ids = np.flatnonzero(ids) if ids.dtype == bool else ids.astype(np.int64)
            spe = self.layout.slots_per_env
            slots = th.as_tensor((ids[:, None] * spe + np.arange(spe)).ravel())
        for x in self.lstm_state:
            x[:, slots] = 0.0

    def network_actions(self, obs: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The network's deterministic slot actions, one LSTM step on from the carried state."""
        x = self.normalise(self.layout.slot_observations(obs, np.asarray(state, dtype=np.float32)))
        n = self.lstm_state[0].shape[1]
        if x.shape[0] != n:
            raise ValueError(f"obs must hold all {self.num_envs} environments of the policy (its LSTM "
                             f"state is carried per environment), got {obs.shape[0]}")
        with th.no_grad():
            a, self.lstm_state = self.net._predict(th.as_tensor(x), self.lstm_state, th.zeros(n),
                                                   deterministic=True)
        return a.cpu().numpy()


def make_trained_policy(net: Any, tc: TrainConfig | dict[str, Any], config: EnvConfig, num_envs: int = 1,
                        obs_norm: dict[str, Any] | None = None, core: CoopPushCore | None = None,
                        base_policy: Any = None, name: str = "learned") -> TrainedPolicy:
    """The batched policy of a network trained with settings ``tc`` (a ``TrainConfig`` or its
    ``config.json`` dict, also of an earlier version)."""
    m = method_of(tc)
    if isinstance(tc, dict):  # a config.json dict; runs before critic_state carried the whole state
        scale, critic = tc.get("residual_scale", DEFAULT_RESIDUAL_SCALE), tc.get("critic_state", "state")
        recurrent = bool(tc.get("recurrent", False))
    else:
        scale, critic, recurrent = tc.residual_scale, tc.critic_state, tc.recurrent
    cls = WrenchTrainedPolicy if m.action == "wrench" else RecurrentTrainedPolicy if recurrent else TrainedPolicy
    return cls(net, m.mode, config, num_envs, obs_norm, m.residual, float(scale), core=core,
               base_policy=base_policy, name=name, critic_state=critic)
