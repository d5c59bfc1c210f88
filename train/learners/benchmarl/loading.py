"""A BenchMARL experiment folder (:mod:`train.runs.benchmarl`) loaded back as a batched policy.

The policy of the experiment's last checkpoint (``coop_env.benchmarl_task.BenchMARLPolicy``, through
BenchMARL's ``Experiment.reload_from_file``, which unpickles: trusted folders only) acts with its
deterministic action through the interface of ``baselines.policy``: ``reset(env_ids)``,
``act_batch(obs, state)``. No ``train``: BenchMARL trains these runs itself (:func:`train`
says how).
"""

from __future__ import annotations

from typing import Any

from coop_env import EnvConfig
from train.runs.run_dir import Run, check_env_config

__all__ = ["load_policy", "train"]


def load_policy(run: Run, config: EnvConfig | None = None, num_envs: int = 1, core: Any = None,
                base_policy: Any = None, ignore_reward: bool = False) -> Any:
    """The policy of the BenchMARL run ``run`` (its last checkpoint) for envs of ``config``
    (``None``: the run's own; another configuration is refused, see
    :func:`train.runs.run_dir.check_env_config`); batched, so ``num_envs`` any; ``core`` and
    ``base_policy`` are not used (no BenchMARL method is residual)."""
    config = check_env_config(run, config, ignore_reward)
    try:
        from coop_env.benchmarl_task import BenchMARLPolicy  # imports benchmarl and torchrl: BenchMARL runs only
    except ImportError as e:
        raise ValueError(f"{run.path} is a BenchMARL experiment; loading it needs benchmarl "
                         "(pip install coop-push[marl] and benchmarl --no-deps, see docs/ecosystem.md)") from e
    policy = BenchMARLPolicy.from_checkpoint(run.checkpoint)
    policy.config = config
    policy.name = run.name
    return policy


def train(*args: Any, **kwargs: Any) -> dict[str, Any]:
    """Not here: BenchMARL trains its experiments (``ValueError`` saying how)."""
    raise ValueError("BenchMARL runs are trained by BenchMARL, not coop-push: python -m benchmarl.run "
                     "algorithm=coop_mappo task=coop_push/circle experiment=coop_push ... (docs/ecosystem.md), "
                     "or coop_env.benchmarl_task.make_experiment(...).run()")
