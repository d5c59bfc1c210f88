"""coop-push for RLlib's env runners at the batched core's speed (needs ``ray[rllib]``; imported here
only, nothing imports this module on ``import coop_env``).

RLlib 2.60's ``MultiAgentEnvRunner`` vectorises multi-agent envs only by looping over separate
sub-environments in Python (``SyncVectorMultiAgentEnv``) and keeps one ``MultiAgentEpisode`` per
sub-environment that it extends step by step through its connector pipelines. Two pieces here:

- :class:`CoopPushVectorEnv`: a ``VectorMultiAgentEnv`` whose B environments are ONE
  :class:`coop_env.CoopPushCore` (``num_envs=B``). Its ``reset``/``step`` speak RLlib's list-of-dicts
  protocol (next-step autoreset, as ``SyncVectorMultiAgentEnv``), so RLlib's own runner can use it;
  :meth:`CoopPushVectorEnv.step_arrays` steps the batch as arrays.
- :class:`CoopPushEnvRunner`: a ``MultiAgentEnvRunner`` (``config.env_runners(env_runner_cls=
  CoopPushEnvRunner)``) that samples on :class:`CoopPushVectorEnv` with arrays: one forward pass of
  each RLModule on all its agents' observations per step (the module's action distribution, as
  RLlib's ``GetActions`` connector samples it; actions clipped to the action space, as
  ``NormalizeAndClipActions``), one batched core step with same-step autoreset, and the
  ``MultiAgentEpisode`` chunks built once per :meth:`sample` call from the arrays (the same
  observations, actions, rewards, ``action_logp``, ``action_dist_inputs`` and termination flags as
  RLlib's runner stores, so the learner's connectors and PPO's loss see the same data). Episode
  metrics (return, length) reach RLlib's ``env_runners`` results as with RLlib's runner.

The runner reads ``config.env_config = {"env_config": <make_config keywords>, "seed": int}``. Env
``i`` of runner ``w`` is seeded once, at its first reset, as a single environment with
:func:`env_seed` ``(seed, w, i)`` (later episodes continue each env's stream), so a run's episodes
do not depend on how its environments are spread over runners. Not supported by the batched
runner (it raises ``ValueError`` naming the setting): custom env-to-module or module-to-env
connectors, stateful (recurrent) modules, ``count_steps_by="agent_steps"``. RLlib's per-episode
callbacks (``on_episode_start``/``step``/``end``) are not called.
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from ray.rllib.core.columns import Columns
from ray.rllib.env.env_context import EnvContext
from ray.rllib.env.multi_agent_env import MultiAgentEnv
from ray.rllib.env.multi_agent_env_runner import MultiAgentEnvRunner
from ray.rllib.env.multi_agent_episode import MultiAgentEpisode
from ray.rllib.env.vector.vector_multi_agent_env import VectorMultiAgentEnv
from ray.rllib.utils.metrics import (
    NUM_AGENT_STEPS_SAMPLED,
    NUM_AGENT_STEPS_SAMPLED_LIFETIME,
    NUM_ENV_STEPS_SAMPLED,
    NUM_ENV_STEPS_SAMPLED_LIFETIME,
    NUM_EPISODES,
    NUM_EPISODES_LIFETIME,
    NUM_MODULE_STEPS_SAMPLED,
    NUM_MODULE_STEPS_SAMPLED_LIFETIME,
    WEIGHTS_SEQ_NO,
)

from .config import EnvConfig, make_config
from .core import CoopPushCore
from .layout import agent_names
from .views import action_box, observation_box

__all__ = ["CoopPushVectorEnv", "CoopPushEnvRunner", "env_seed"]


def env_seed(seed: int, worker_index: int, vector_index: int) -> int:
    """Seed of env ``vector_index`` of env runner ``worker_index`` (0: the local runner) of a run
    seeded ``seed``: distinct streams per runner and env, below the validation and test seed ranges
    (< 2**32 < 1e10)."""
    ss = np.random.SeedSequence([int(seed), int(worker_index), int(vector_index)])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


class _AgentsView(MultiAgentEnv):
    """What RLlib reads of one sub-environment (``envs[i].unwrapped``): agents and spaces."""

    def __init__(self, agents: list[str], obs_space: gym.Space, act_space: gym.Space):
        super().__init__()
        self.possible_agents = list(agents)
        self.agents = list(agents)
        self.observation_spaces = {a: obs_space for a in agents}
        self.action_spaces = {a: act_space for a in agents}
        self.observation_space = gym.spaces.Dict(self.observation_spaces)
        self.action_space = gym.spaces.Dict(self.action_spaces)


class CoopPushVectorEnv(VectorMultiAgentEnv):
    """``num_envs`` coop-push environments on one :class:`CoopPushCore` (see module docstring).

    ``config``: an :class:`EnvConfig`; ``seeds``: optional per-env seeds used at the first reset
    (each env as a single environment reset with its seed; RLlib's ``reset(seed=...)`` is then
    ignored), else ``reset(seed=s)`` seeds env ``i`` with ``s + i`` as ``SyncVectorMultiAgentEnv``."""

    metadata = {"autoreset_mode": "next_step"}

    def __init__(self, num_envs: int, config: EnvConfig, seeds: Sequence[int] | None = None):
        super().__init__()
        if not isinstance(config, EnvConfig):
            raise TypeError(f"config must be an EnvConfig (coop_env.make_config(...)), got {type(config).__name__}")
        self.core = CoopPushCore(num_envs=num_envs, config=config)
        self.num_envs = self.core.num_envs
        if seeds is not None and len(seeds) != self.num_envs:
            raise ValueError(f"seeds must have one entry per env ({self.num_envs}), got {len(seeds)}")
        self._seeds = None if seeds is None else [int(s) for s in seeds]
        self.possible_agents = agent_names(self.core.n_fingers)
        obs_space, act_space = observation_box(self.core.obs_dim), action_box(config)
        view = _AgentsView(self.possible_agents, obs_space, act_space)
        self.envs = [view] * self.num_envs  # every sub-env has the same agents and spaces
        self.single_observation_spaces = dict(view.observation_spaces)
        self.single_action_spaces = dict(view.action_spaces)
        self.single_observation_space = gym.spaces.Dict(self.single_observation_spaces)
        self.single_action_space = gym.spaces.Dict(self.single_action_spaces)
        self.action_low, self.action_high = act_space.low, act_space.high
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._started = False

    # ------------------------------------------------------------------ arrays
    def reset_arrays(self, seed: int | None = None) -> np.ndarray:
        """Reset every environment; returns the observations ``(B, N, obs_dim)``."""
        if self._seeds is not None and not self._started:
            self.core.seed_envs(self._seeds)
        elif seed is not None:
            self.core.seed_envs([int(seed) + i for i in range(self.num_envs)])
        self._started = True
        self._autoreset[:] = False
        return self.core.reset()

    def step_arrays(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Step all environments with ``actions`` ``(B, N, 2)`` (clipped to the action space), with
        same-step autoreset: ``obs, reward, terminated, truncated, info``, where the rows of the
        environments that ended are their new episodes' first observations and ``info["final_obs"]``
        holds their last ones (``info["reset_ids"]``), as :meth:`CoopPushCore.step`."""
        a = np.clip(np.asarray(actions, dtype=np.float64), self.action_low, self.action_high)
        return self.core.step(a, autoreset=True)

    # ------------------------------------------------------------------ RLlib's protocol
    def _dicts(self, obs: np.ndarray) -> list[dict[str, np.ndarray]]:
        return [{a: obs[i, k] for k, a in enumerate(self.possible_agents)} for i in range(self.num_envs)]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """RLlib's ``reset``: per-env observation dicts and (empty) info dicts."""
        super().reset(seed=seed, options=options)
        obs = self.reset_arrays(seed)
        return self._dicts(obs), [{} for _ in range(self.num_envs)]

    def step(self, actions: list[dict[str, np.ndarray]]):
        """RLlib's ``step`` (next-step autoreset, as ``SyncVectorMultiAgentEnv``): lists of per-env
        dicts of observations, rewards, terminateds and truncateds (with ``"__all__"``) and infos."""
        B, agents = self.num_envs, self.possible_agents
        a = np.zeros((B, len(agents), 2))
        for i, act in enumerate(actions):
            for k, ag in enumerate(agents):
                if ag in act:
                    a[i, k] = act[ag]
        reset = self._autoreset.copy()
        obs, rew, term, trunc, _ = self.core.step(np.clip(a, self.action_low, self.action_high))
        if reset.any():
            obs = self.core.reset(env_ids=np.flatnonzero(reset))
            rew, term, trunc = np.where(reset, 0.0, rew), term & ~reset, trunc & ~reset
        self._autoreset = term | trunc
        dicts = self._dicts(obs)
        rewards = [{ag: float(rew[i]) for ag in agents} for i in range(B)]
        terms = [{**{ag: bool(term[i]) for ag in agents}, "__all__": bool(term[i])} for i in range(B)]
        truncs = [{**{ag: bool(trunc[i]) for ag in agents}, "__all__": bool(trunc[i])} for i in range(B)]
        return dicts, np.array(rewards), np.array(terms), np.array(truncs), np.array([{} for _ in range(B)])


class CoopPushEnvRunner(MultiAgentEnvRunner):
    """RLlib env runner sampling on :class:`CoopPushVectorEnv` with arrays (see module docstring):
    ``config.env_runners(env_runner_cls=CoopPushEnvRunner, num_envs_per_env_runner=B)``."""

    def __init__(self, config: Any, **kwargs: Any):
        unsupported = [name for name, bad in (
            ("env_to_module_connector", config._env_to_module_connector is not None),
            ("module_to_env_connector", config._module_to_env_connector is not None),
            ("count_steps_by='agent_steps'", config.count_steps_by != "env_steps"),
        ) if bad]
        if unsupported:
            raise ValueError(f"CoopPushEnvRunner does not support {unsupported}; use RLlib's MultiAgentEnvRunner")
        super().__init__(config=config, **kwargs)
        if self.module is not None:
            stateful = [m for m, mod in self.module._rl_modules.items() if mod.is_stateful()]
            if stateful:
                raise ValueError(f"CoopPushEnvRunner does not support stateful RLModules ({stateful})")
        self._obs: np.ndarray | None = None
        self._episode_ids: list[str] = []
        self._episode_t = np.zeros(self.num_envs, dtype=np.int64)

    def make_env(self) -> None:
        if self.env is not None:
            self.env.close()
        ctx = self.config.env_config
        if not isinstance(ctx, EnvContext):
            ctx = EnvContext(ctx, worker_index=self.worker_index, num_workers=self.config.num_env_runners)
        if "env_config" not in ctx:
            raise ValueError("CoopPushEnvRunner needs config.env_config = {'env_config': {<make_config "
                             f"keywords>}}, 'seed': int}}, got keys {sorted(ctx)}")
        worker, B = int(ctx.worker_index or 0), int(self.config.num_envs_per_env_runner)
        seed = int(ctx.get("seed", 0))
        self.env = CoopPushVectorEnv(B, make_config(**ctx["env_config"]),
                                     seeds=[env_seed(seed, worker, i) for i in range(B)])
        self.num_envs = B
        self._needs_initial_reset = True

    # ------------------------------------------------------------------ sampling
    def _new_episodes(self, ids: np.ndarray) -> None:
        for i in ids:
            self._episode_ids[i] = uuid.uuid4().hex
        self._episode_t[ids] = 0

    def _act(self, obs: np.ndarray, explore: bool, random_actions: bool) -> tuple[np.ndarray, dict]:
        """Actions ``(B, N, 2)`` for ``obs`` ``(B, N, D)`` and the extra model outputs per column
        (arrays ``(B, N, ...)``): one forward pass per RLModule over its agents."""
        import torch

        B, N, _ = obs.shape
        env = self.env
        if random_actions:
            a = np.random.uniform(env.action_low, env.action_high, (B, N, len(env.action_low)))
            return a.astype(np.float32), {}
        actions = np.zeros((B, N, len(env.action_low)), dtype=np.float32)
        extra: dict[str, np.ndarray] = {}
        for mid, cols in self._module_columns.items():
            module = self.module[mid]
            x = torch.from_numpy(np.ascontiguousarray(obs[:, cols].reshape(B * len(cols), -1)))
            with torch.no_grad():
                out = (module.forward_exploration if explore else module.forward_inference)({Columns.OBS: x})
                inputs = out[Columns.ACTION_DIST_INPUTS]
                cls = module.get_exploration_action_dist_cls() if explore else module.get_inference_action_dist_cls()
                dist = cls.from_logits(inputs)
                if not explore:
                    dist = dist.to_deterministic()
                act = dist.sample()
                logp = dist.logp(act)
            actions[:, cols] = act.numpy().reshape(B, len(cols), -1)
            for col, v in ((Columns.ACTION_DIST_INPUTS, inputs), (Columns.ACTION_LOGP, logp)):
                v = v.numpy()
                if col not in extra:
                    extra[col] = np.zeros((B, N, *v.shape[1:]), dtype=v.dtype)
                extra[col][:, cols] = v.reshape(B, len(cols), *v.shape[1:])
        return actions, extra

    @property
    def _module_columns(self) -> dict[str, list[int]]:
        """Module id -> the agent indices it acts for (``policy_mapping_fn``, fixed per run)."""
        if not hasattr(self, "_cols"):
            probe = MultiAgentEpisode(agent_to_module_mapping_fn=self.config.policy_mapping_fn)
            cols: dict[str, list[int]] = {}
            for k, a in enumerate(self.env.possible_agents):
                cols.setdefault(probe.module_for(a), []).append(k)
            self._cols = cols
        return self._cols

    def _sample(self, *, num_timesteps: int | None = None, num_episodes: int | None = None, explore: bool,
                random_actions: bool = False, force_reset: bool = False) -> list[MultiAgentEpisode]:
        B, agents = self.num_envs, self.env.possible_agents
        if force_reset or num_episodes is not None or self._needs_initial_reset or self._obs is None:
            self._obs = self.env.reset_arrays(seed=self._seed if self._needs_initial_reset else None)
            self._episode_ids = [""] * B
            self._new_episodes(np.arange(B))
            self._needs_initial_reset = False
        if num_episodes is not None:
            self._needs_initial_reset = True
        obs_t, act_t, rew_t, done_t, term_t, final_t, extra_t = [self._obs], [], [], [], [], [], []
        steps, episodes_done = 0, 0
        while (steps < num_timesteps) if num_timesteps is not None else (episodes_done < num_episodes):
            a, extra = self._act(self._obs, explore, random_actions)
            obs, rew, term, trunc, info = self.env.step_arrays(a)
            act_t.append(a)
            extra_t.append(extra)
            rew_t.append(rew)
            done = term | trunc
            done_t.append(done)
            term_t.append(term)
            final_t.append(dict(zip(info["reset_ids"].tolist(), info["final_obs"])))
            obs_t.append(obs)
            self._obs = obs
            steps += B
            episodes_done += int(done.sum())
        return self._episodes(obs_t, act_t, rew_t, done_t, term_t, final_t, extra_t, agents, steps)

    def _episodes(self, obs_t, act_t, rew_t, done_t, term_t, final_t, extra_t, agents, steps
                  ) -> list[MultiAgentEpisode]:
        """The sample's ``MultiAgentEpisode`` chunks (done episodes first, then the ongoing ones),
        and the sampling metrics RLlib's runner logs step by step."""
        T, B = len(act_t), self.num_envs
        done = np.array(done_t).reshape(T, B)
        term = np.array(term_t).reshape(T, B)
        rew = np.array(rew_t).reshape(T, B)
        spaces = dict(observation_space=self.env.single_observation_space,
                      action_space=self.env.single_action_space)
        seq = self._weights_seq_no
        done_eps, ongoing = [], []
        for i in range(B):
            start = 0
            ends = [int(t) for t in np.flatnonzero(done[:, i])]
            for end in [*ends, T - 1] if (not ends or ends[-1] != T - 1) else ends:
                finished = bool(done[end, i])
                stop = end + 1
                obs = [obs_t[t][i] for t in range(start, stop)]
                obs.append(final_t[end][i] if finished else obs_t[stop][i])
                ep = MultiAgentEpisode(
                    id_=self._episode_ids[i],
                    observations=[{a: o[k] for k, a in enumerate(agents)} for o in obs],
                    actions=[{a: act_t[t][i, k] for k, a in enumerate(agents)} for t in range(start, stop)],
                    rewards=[{a: float(rew[t, i]) for a in agents} for t in range(start, stop)],
                    extra_model_outputs=[{a: {**{c: v[i, k] for c, v in extra_t[t].items()}, WEIGHTS_SEQ_NO: seq}
                                          for k, a in enumerate(agents)} for t in range(start, stop)],
                    terminateds=dict.fromkeys([*agents, "__all__"], bool(finished and term[end, i])),
                    truncateds=dict.fromkeys([*agents, "__all__"], bool(finished and not term[end, i])),
                    env_t_started=int(self._episode_t[i]),
                    agent_t_started={a: int(self._episode_t[i]) for a in agents},
                    len_lookback_buffer=0,
                    agent_to_module_mapping_fn=self.config.policy_mapping_fn,
                    **spaces)
                if self.episodes_to_numpy:
                    ep.to_numpy()
                if finished:
                    done_eps.append(ep)
                    self._new_episodes(np.array([i]))
                else:
                    ongoing.append(ep)
                    self._ongoing_episodes_for_metrics[ep.id_].append(ep)
                    self._episode_t[i] += stop - start
                start = stop
        self._done_episodes_for_metrics.extend(done_eps)
        n_done = len(done_eps)
        m = self.metrics
        m.log_value(NUM_ENV_STEPS_SAMPLED, steps, reduce="sum")
        m.log_value(NUM_ENV_STEPS_SAMPLED_LIFETIME, steps, reduce="lifetime_sum", with_throughput=True)
        m.log_value(NUM_EPISODES, n_done, reduce="sum")
        m.log_value(NUM_EPISODES_LIFETIME, n_done, reduce="lifetime_sum")
        for mid, cols in self._module_columns.items():
            m.log_value((NUM_MODULE_STEPS_SAMPLED, mid), steps * len(cols), reduce="sum")
            m.log_value((NUM_MODULE_STEPS_SAMPLED_LIFETIME, mid), steps * len(cols), reduce="lifetime_sum")
        for a in agents:
            m.log_value((NUM_AGENT_STEPS_SAMPLED, a), steps, reduce="sum")
            m.log_value((NUM_AGENT_STEPS_SAMPLED_LIFETIME, a), steps, reduce="lifetime_sum")
        return done_eps + ongoing
