"""The learners by framework: what trains a framework's runs and what loads them back.

``config.json["training"]["framework"]`` (:func:`train.config.methods.framework_of`) picks the
entry of :data:`LEARNERS`; :func:`load_policy` loads any run directory (SB3 or RLlib, also one
written by an earlier version) or BenchMARL experiment folder as a batched policy, and
:func:`policy_source` turns what a user names on the command line (an analytic policy or a run) into
something the evaluation protocol runs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.policy import POLICY_NAMES
from coop_env import CoopPushCore, EnvConfig
from train.learners.benchmarl import loading as benchmarl_loading
from train.learners.rllib import loading as rllib_loading
from train.learners.rllib import training as rllib_training
from train.learners.sb3 import checkpoint as sb3_checkpoint
from train.learners.sb3 import loading as sb3_loading
from train.learners.sb3 import training as sb3_training
from train.runs.run_dir import read_run

__all__ = ["Learner", "LEARNERS", "load_policy", "policy_source"]


@dataclass(frozen=True)
class Learner:
    """A framework's code: ``train(env_cfg, settings, out, resume=, verbose=, name=, on_checkpoint=)``,
    ``load_policy(run, config, num_envs, core=, base_policy=, ignore_reward=)`` and the checkpoint
    files linked into the run directory for that framework's users. BenchMARL's ``train`` raises
    ``ValueError``: BenchMARL trains its runs itself."""

    train: Callable[..., dict[str, Any]]
    load_policy: Callable[..., Any]
    top_level: tuple[str, ...] = ()


LEARNERS: dict[str, Learner] = {
    "sb3": Learner(sb3_training.train, sb3_loading.load_policy, sb3_checkpoint.TOP_LEVEL),
    "rllib": Learner(rllib_training.train, rllib_loading.load_policy),
    "benchmarl": Learner(benchmarl_loading.train, benchmarl_loading.load_policy),
}


def load_policy(run_dir: str | Path, config: EnvConfig | None = None, num_envs: int = 1,
                core: CoopPushCore | None = None, base_policy: Any = None, ignore_reward: bool = False) -> Any:
    """Load a trained run as a batched policy (``reset(env_ids)``, ``act_batch(obs, state)``).

    ``config``: the env configuration the policy is asked to act in; a run trained on a different
    configuration is refused with ``ValueError`` naming the differing keys. ``None`` uses the run's
    own configuration (see ``policy.config``). ``ignore_reward=True`` accepts a run trained with
    other ``reward_weights`` (same dynamics and observations; for comparing reward designs on the
    same episodes). ``core`` and ``base_policy``: the core a residual's planner reads, or that
    planner itself.
    """
    run = read_run(run_dir)
    return LEARNERS[run.framework].load_policy(run, config, num_envs, core=core, base_policy=base_policy,
                                                ignore_reward=ignore_reward)


def policy_source(spec: str | Path, ignore_reward: bool = False) -> Any:
    """What :func:`train.evaluation.protocol.evaluate_policy_on_seeds` runs for a command-line
    policy: an analytic policy's name as it is, a run directory as a factory that loads it (refusing
    another env configuration than the run's, unless ``ignore_reward`` and only the reward differs)."""
    s = str(spec)
    if s in POLICY_NAMES:
        return s
    if not Path(s).is_dir():
        raise ValueError(f"policy must be one of {POLICY_NAMES}, a training run directory or a BenchMARL "
                         f"experiment folder, got {s!r}")

    def factory(cfg: EnvConfig, n: int, core: CoopPushCore) -> Any:
        return load_policy(s, cfg, n, core=core, ignore_reward=ignore_reward)

    return factory
