"""The coop-push PPO recipe as BenchMARL algorithms (needs ``benchmarl``; imported by
:mod:`coop_env.benchmarl_task`): ``coop_mappo`` and ``coop_ippo``, BenchMARL's MAPPO and IPPO with
two more config fields,

- ``normalize_advantage`` (bool): standardise the advantages of each minibatch in the clipped PPO
  loss (TorchRL's ``ClipPPOLoss(normalize_advantage=...)``; BenchMARL hard-codes ``False``);
- ``state_independent_scale`` (bool): the actor outputs only the Gaussian's mean and the standard
  deviation is a learned parameter per action dimension, ``scale_mapping(scale_init)`` at the start
  (TensorDict's ``AddStateIndependentNormalScale``), as in SB3's PPO; ``False`` keeps BenchMARL's
  actor, whose network outputs the scale too. ``scale_init`` is that parameter's initial value.

Registered (by :func:`register`, which :func:`coop_env.benchmarl_task.register` calls) in
``benchmarl.algorithms.algorithm_config_registry`` and as the Hydra schemas
``algorithm/coop_mappo_config`` and ``algorithm/coop_ippo_config``; the yamls
``coop_env/benchmarl_conf/algorithm/coop_mappo.yaml`` and ``coop_ippo.yaml`` hold the recipe's
values, ``experiment/coop_push.yaml`` its batch layout and optimiser (docs/ecosystem.md, "A recipe
that learns")::

    python -m benchmarl.run algorithm=coop_mappo task=coop_push/circle experiment=coop_push \\
        model.num_cells=[128,128] critic_model.num_cells=[128,128]
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass
from pathlib import Path
from typing import Any, ClassVar

from benchmarl.algorithms import Ippo, IppoConfig, Mappo, MappoConfig, algorithm_config_registry
from benchmarl.models.common import ModelConfig
from benchmarl.utils import _read_yaml_config
from tensordict.nn import TensorDictModule, TensorDictSequential
from tensordict.nn.distributions import AddStateIndependentNormalScale
from torchrl.data import Composite, Unbounded
from torchrl.modules import IndependentNormal, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, LossModule

#: the shipped yamls (``algorithm/<name>.yaml``, ``experiment/coop_push.yaml``)
CONF_DIR = Path(__file__).resolve().parent / "benchmarl_conf"

__all__ = ["CoopMappo", "CoopMappoConfig", "CoopIppo", "CoopIppoConfig", "ALGORITHMS", "register"]


class _CoopPPO:
    """What ``coop_mappo``/``coop_ippo`` change in BenchMARL's PPO (module docstring)."""

    def __init__(self, normalize_advantage: bool, state_independent_scale: bool, scale_init: float,
                 **kwargs: Any):
        super().__init__(**kwargs)
        self.normalize_advantage = normalize_advantage
        self.state_independent_scale = state_independent_scale
        self.scale_init = scale_init

    def _get_loss(self, group: str, policy_for_loss: TensorDictModule, continuous: bool
                  ) -> tuple[LossModule, bool]:
        loss, flag = super()._get_loss(group, policy_for_loss, continuous)
        assert isinstance(loss, ClipPPOLoss)
        loss.normalize_advantage = bool(self.normalize_advantage)
        return loss, flag

    def _get_policy_for_loss(self, group: str, model_config: ModelConfig, continuous: bool) -> TensorDictModule:
        if not (continuous and self.state_independent_scale):
            return super()._get_policy_for_loss(group, model_config, continuous)
        n_agents = len(self.group_map[group])
        shape = list(self.action_spec[group, "action"].shape)
        actor = model_config.get_model(
            input_spec=Composite({group: self.observation_spec[group].clone().to(self.device)}),
            output_spec=Composite({group: Composite({"loc": Unbounded(shape=shape)}, shape=(n_agents,))}),
            agent_group=group, input_has_agent_dim=True, n_agents=n_agents, centralised=False,
            share_params=self.experiment_config.share_policy_params, device=self.device,
            action_spec=self.action_spec)
        scale = TensorDictModule(
            AddStateIndependentNormalScale(shape[-1], scale_mapping=self.scale_mapping,
                                           init_value=float(self.scale_init), device=self.device),
            in_keys=[(group, "loc")], out_keys=[(group, "loc"), (group, "scale")])
        space = self.action_spec[group, "action"].space
        return ProbabilisticActor(
            module=TensorDictSequential(actor, scale), spec=self.action_spec[group, "action"],
            in_keys=[(group, "loc"), (group, "scale")], out_keys=[(group, "action")],
            distribution_class=TanhNormal if self.use_tanh_normal else IndependentNormal,
            distribution_kwargs={"low": space.low, "high": space.high} if self.use_tanh_normal else {},
            return_log_prob=True, log_prob_key=(group, "log_prob"))


class CoopMappo(_CoopPPO, Mappo):
    """BenchMARL's MAPPO with the recipe's fields (module docstring)."""


class CoopIppo(_CoopPPO, Ippo):
    """BenchMARL's IPPO with the recipe's fields (module docstring)."""


@dataclass
class _CoopConfig:
    """The recipe's fields (module docstring) and ``get_from_yaml`` reading the shipped yaml
    ``algorithm/<name>.yaml`` by default; ``algorithm``: the class the config builds."""

    name: ClassVar[str]
    algorithm: ClassVar[type]
    normalize_advantage: bool = MISSING
    state_independent_scale: bool = MISSING
    scale_init: float = MISSING

    @classmethod
    def associated_class(cls) -> type:
        return cls.algorithm

    @classmethod
    def get_from_yaml(cls, path: str | None = None):
        return cls(**_read_yaml_config(str(path or CONF_DIR / "algorithm" / f"{cls.name}.yaml")))


@dataclass
class CoopMappoConfig(_CoopConfig, MappoConfig):
    """Config of :class:`CoopMappo` (``algorithm=coop_mappo``): MAPPO's fields and the recipe's."""

    name = "coop_mappo"
    algorithm = CoopMappo


@dataclass
class CoopIppoConfig(_CoopConfig, IppoConfig):
    """Config of :class:`CoopIppo` (``algorithm=coop_ippo``): IPPO's fields and the recipe's."""

    name = "coop_ippo"
    algorithm = CoopIppo


#: BenchMARL algorithm name -> config class of the recipe's algorithms
ALGORITHMS = {c.name: c for c in (CoopMappoConfig, CoopIppoConfig)}


def register() -> None:
    """Add the algorithms to BenchMARL's ``algorithm_config_registry`` and their schemas to Hydra's
    ``ConfigStore`` (``algorithm/<name>_config``, which the shipped yamls extend); idempotent."""
    algorithm_config_registry.update(ALGORITHMS)
    try:
        from hydra.core.config_store import ConfigStore
    except ImportError:
        return
    for name, cls in ALGORITHMS.items():
        ConfigStore.instance().store(name=f"{name}_config", group="algorithm", node=cls)
