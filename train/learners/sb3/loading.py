"""An SB3 run directory loaded back as a batched policy, without unpickling anything.

Loading reads ``config.json`` with ``json.load``, the network weights from ``model.zip`` with
``torch.load(weights_only=True)`` (SB3's ``load_from_zip_file(load_data=False)``) and the
observation-normalisation statistics from ``normalization.npz`` with ``allow_pickle=False``, all from
the run's last complete checkpoint (weights and statistics of one step). The policy
(:mod:`train.learners.sb3.trained`) has the interface of ``baselines.policy``: ``reset(env_ids)``,
``act_batch(obs, state)`` and ``act(observations, state)``.
"""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.save_util import load_from_zip_file

from coop_env import CoopPushCore, EnvConfig
from train.config.settings import TrainConfig
from train.learners.sb3.checkpoint import MODEL, read_obs_norm
from train.learners.sb3.layout import SlotLayout
from train.learners.sb3.networks import build_sb3_policy
from train.learners.sb3.trained import TrainedPolicy, make_trained_policy
from train.runs.run_dir import Run, check_env_config

__all__ = ["load_policy"]


def load_policy(run: Run, config: EnvConfig | None = None, num_envs: int = 1, core: CoopPushCore | None = None,
                base_policy: Any = None, ignore_reward: bool = False) -> TrainedPolicy:
    """The SB3 run ``run`` as a batched policy for ``num_envs`` envs of ``config`` (``None``: the
    run's own; another configuration than the run's raises ``ValueError``, see
    :func:`train.runs.run_dir.check_env_config`)."""
    config = check_env_config(run, config, ignore_reward)
    tc = TrainConfig.from_dict(run.meta["training"])
    net = build_sb3_policy(tc, SlotLayout.of(tc.mode, config, tc.action, tc.critic_state))
    _, params, _ = load_from_zip_file(run.checkpoint / MODEL, device="cpu", load_data=False)
    net.load_state_dict(params["policy"])
    net.set_training_mode(False)
    obs_norm = read_obs_norm(run.checkpoint) if tc.norm_obs else None
    return make_trained_policy(net, tc, config, num_envs, obs_norm, core=core, base_policy=base_policy,
                               name=run.name)
