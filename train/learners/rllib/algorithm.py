"""RLlib PPO (new API stack) on ``coop_env.parallel_env``: the env, its seeding and the ``PPOConfig``.

The PettingZoo env reaches RLlib through RLlib's ``ParallelPettingZooEnv`` wrapper. Modes:
``shared`` maps every finger to one RLModule (parameter sharing; the observation carries the one-hot
finger index), ``independent`` gives each finger its own module (independent PPO). The settings
(:class:`train.config.settings.RLlibConfig`) follow ``coop-push train``'s legacy recipe where RLlib
has the same knob (lr 3e-4, gamma 0.99, GAE lambda 0.95, clip 0.2, 10 epochs, value-loss weight 0.5,
gradient clip 0.5, no entropy bonus, separate actor and critic MLPs of two tanh layers of 128); the
train batch is 4096 environment steps per iteration (the legacy rollout of 16 envs x 256 steps), in
minibatches of 512. No observation filter: the observations are already scaled (``coop_env.parallel``).

Env runners (``env_runner``): ``batched`` (the default) installs
:class:`coop_env.rllib_env.CoopPushEnvRunner`, which steps all environments of a runner as one
batched core and builds RLlib's episodes from arrays; ``rllib`` keeps RLlib's ``MultiAgentEnvRunner``
with one ``ParallelPettingZooEnv`` per environment.

Seeding: RLlib seeds an env runner's envs with ``seed + worker_index`` plus the vector index, so the
streams of neighbouring runners overlap. Here every env seeds itself on its first reset from
``SeedSequence([seed, worker_index, vector_index])`` (:func:`coop_env.rllib_env.env_seed`, with both
env runners) and ignores the seed RLlib passes; RLlib's own ``seed`` (numpy/torch on each runner) is
set to the same seed. Runs with the same seed and number of env runners sample the same episodes.
"""

from __future__ import annotations

from typing import Any

import coop_env
from coop_env import EnvConfig, make_config
from coop_env.layout import agent_names
from train.config.settings import RLlibConfig

__all__ = ["ENV_NAME", "module_ids", "ppo_config"]

ENV_NAME = "coop_push_parallel"


_INSTANCES: dict[int, int] = {}


def _make_env(ctx: Any):
    """RLlib env creator: ``ParallelPettingZooEnv`` around ``coop_env.parallel_env`` that seeds
    itself (module docstring)."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv  # ray: optional (.[ray])

    from coop_env.rllib_env import env_seed  # imports ray

    worker = int(getattr(ctx, "worker_index", 0) or 0)
    n = _INSTANCES.get(worker, 0)
    _INSTANCES[worker] = n + 1
    vector = n % max(1, int(ctx.get("num_envs", 1)))

    class SeededParallelPettingZooEnv(ParallelPettingZooEnv):
        def __init__(self) -> None:
            super().__init__(coop_env.parallel_env(config=make_config(**ctx["env_config"])))
            # a fixed order (the wrapper fills agents from a set)
            self.agents = list(self.par_env.possible_agents)
            self.possible_agents = list(self.par_env.possible_agents)
            self.seed_ = env_seed(ctx["seed"], worker, vector)
            self._seeded = False

        def reset(self, *, seed: int | None = None, options: dict | None = None):
            first, self._seeded = not self._seeded, True
            return super().reset(seed=self.seed_ if first else None, options=options)

    return SeededParallelPettingZooEnv()


def module_ids(mode: str, n_fingers: int) -> list[str]:
    """RLModule ids: ``["shared"]`` or one per finger (``finger_i``)."""
    if mode == "shared":
        return ["shared"]
    if mode == "independent":
        return agent_names(n_fingers)
    raise ValueError(f"mode must be one of {RLlibConfig.MODES}, got {mode!r}")


def _map_shared(agent_id, episode=None, **kw) -> str:
    return "shared"


def _map_independent(agent_id, episode=None, **kw) -> str:
    return str(agent_id)


def ppo_config(env_cfg: EnvConfig, tc: RLlibConfig):
    """The RLlib ``PPOConfig`` of a run (new API stack, multi-agent)."""
    from ray.rllib.algorithms.ppo import PPOConfig  # ray: optional (.[ray])
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec
    from ray.tune.registry import register_env

    register_env(ENV_NAME, _make_env)
    runner: dict[str, Any] = {}
    if tc.env_runner == "batched":
        from coop_env.rllib_env import CoopPushEnvRunner  # ray: optional (.[ray])

        runner = {"env_runner_cls": CoopPushEnvRunner}
    mids = module_ids(tc.mode, env_cfg.n_fingers)
    mapping = _map_shared if tc.mode == "shared" else _map_independent
    model = DefaultModelConfig(fcnet_hiddens=list(tc.net_arch), fcnet_activation=tc.activation,
                               vf_share_layers=False)
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={"env_config": env_cfg.to_dict(), "seed": int(tc.seed),
                                           "num_envs": int(tc.num_envs_per_env_runner)},
                     disable_env_checking=True)
        .env_runners(num_env_runners=int(tc.num_env_runners),
                     num_envs_per_env_runner=int(tc.num_envs_per_env_runner),
                     num_cpus_per_env_runner=1, rollout_fragment_length="auto", **runner,
                     # RLlib drops samples that take longer (60 s by default) on a busy machine
                     sample_timeout_s=3600.0,
                     # RLlib 2.60 converts every finished episode of a sample again at each
                     # step: quadratic in the number of (early, short) episodes per batch
                     episodes_to_numpy=False)
        .learners(num_learners=0)
        .multi_agent(policies=set(mids), policy_mapping_fn=mapping)
        .rl_module(rl_module_spec=MultiRLModuleSpec(
            rl_module_specs={m: RLModuleSpec(model_config=model) for m in mids}))
        .training(lr=tc.learning_rate, gamma=tc.gamma, lambda_=tc.gae_lambda,
                  clip_param=tc.clip_range, entropy_coeff=tc.ent_coef,
                  vf_loss_coeff=tc.vf_coef, grad_clip=tc.max_grad_norm,
                  num_epochs=tc.n_epochs, train_batch_size_per_learner=tc.train_batch_size,
                  minibatch_size=tc.minibatch_size, vf_clip_param=float("inf"))
        .fault_tolerance(restart_failed_env_runners=True, max_num_env_runner_restarts=100)
        .debugging(seed=int(tc.seed), log_level="ERROR")
        .reporting(min_sample_timesteps_per_iteration=0)
    )
