"""coop-push as a BenchMARL environment (needs ``benchmarl``, ``torchrl`` and ``torch``; imported here
only): one BenchMARL task per reference task, ``coop_push/<task>`` (``circle``, ``figure8``, ``line``,
``paper``, ``random``, ``hold``), on the batched :class:`coop_env.torchrl_env.CoopPushTorchRLEnv`.

Registered the way BenchMARL's "creating a new task" guide describes, from outside its tree:
:func:`register` appends :class:`CoopPushTask` (the ``Task`` enum) to ``benchmarl.environments.tasks``
and ``task_config_registry``, stores each task's config schema (``coop_push_<task>_config``, the
configuration keywords of :func:`coop_env.make_config` with their defaults) in Hydra's ``ConfigStore``,
and the task yamls live in ``coop_env/benchmarl_conf/task/coop_push/<task>.yaml``. For BenchMARL's
command line the Hydra search-path plugin ``hydra_plugins.coop_push_benchmarl`` (found by Hydra's
plugin discovery) calls :func:`register` and adds that folder to the search path, so::

    python -m benchmarl.run algorithm=mappo task=coop_push/circle task.max_cycles=200

works unchanged. From Python::

    from coop_env.benchmarl_task import CoopPushTask, make_experiment
    experiment = make_experiment("mappo", "circle", max_n_frames=60_000)
    experiment.run()

Layout: one group ``fingers`` (N agents, parameters shared by default), the global state ``state``
(B, 16 + 2N) for centralized critics (MAPPO, MASAC, MADDPG), continuous actions only (QMIX/VDN and
the other discrete-action algorithms are refused by BenchMARL). Metrics in the logs (csv and any
other logger): ``collection/info/pos_err``, ``theta_err``, ``max_normal``, ``friction_power`` (means
over the collected batch), ``collection/info/max_normal_max`` (its peak), per finger
``collection/fingers/info/normal_force``; with :class:`CoopPushMetrics` (added by
:func:`make_experiment`) also ``eval/info/rms_pos_err``, ``rms_theta_err``, ``mean_max_normal`` and
``peak_normal`` over the evaluation episodes.

A task config with an unknown key or a bad value is refused when the task is built (``TypeError``
or ``ValueError`` naming the key, the same checks as :func:`coop_env.make_config`).
"""

from __future__ import annotations

import dataclasses
import sys
import types
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment.callback import Callback
from torchrl.data import Composite
from torchrl.envs import EnvBase

from .config import DEFAULTS, make_config
from .layout import agent_names
from .torchrl_env import ENV_INFO, GROUP, CoopPushTorchRLEnv
from .trajectories import TASKS

#: BenchMARL environment name (``task=coop_push/<task>``)
ENV_NAME = "coop_push"
#: Hydra config folder holding ``task/coop_push/<task>.yaml``
CONF_DIR = Path(__file__).resolve().parent / "benchmarl_conf"
#: configuration keywords a task config may set (the trajectory is the task's name; no rendering)
TASK_CONFIG_KEYS = tuple(k for k in DEFAULTS if k not in ("task", "render_mode"))

__all__ = ["ENV_NAME", "CONF_DIR", "TASK_CONFIG_KEYS", "TaskConfig", "CoopPushClass", "CoopPushTask",
           "CoopPushMetrics", "register", "make_experiment"]

#: the task config schema (BenchMARL's optional ``TaskConfig`` dataclass): every keyword, its default
TaskConfig = dataclasses.make_dataclass(
    "TaskConfig", [(k, Any, dataclasses.field(default=DEFAULTS[k])) for k in TASK_CONFIG_KEYS])
TaskConfig.__doc__ = "coop-push task config: the keywords of coop_env.make_config (task and render_mode excepted)."


def _task_config(name: str, config: dict[str, Any] | None) -> dict[str, Any]:
    """``config`` checked by :func:`coop_env.make_config` (unknown key or bad value: its error)."""
    config = dict(config or {})
    for bad in ("task", "render_mode"):
        if bad in config:
            raise ValueError(f"{bad!r} is not a coop_push task config key (the task is {name.lower()!r}, "
                             f"set by task=coop_push/<task>); allowed keys are {list(TASK_CONFIG_KEYS)}")
    make_config(task=name.lower(), **config)
    return config


class CoopPushClass(TaskClass):
    """BenchMARL ``TaskClass`` of the coop-push tasks (see module docstring)."""

    def __init__(self, name: str, config: dict[str, Any] | None):
        super().__init__(name, _task_config(name, config))

    def _env_config(self):
        return make_config(task=self.name.lower(), **self.config)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("coop_push tasks have continuous actions only (continuous_actions=False given)")
        cfg = self._env_config()
        return lambda: CoopPushTorchRLEnv(num_envs=num_envs, device=device, seed=seed, config=cfg)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self._env_config().max_cycles

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: agent_names(self._env_config().n_fingers)}

    # BenchMARL wants the specs without the batch dimension (the agent dimension stays)
    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for key in ("state", "info", (GROUP, "info")):
            del spec[key]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched.clone()
        for key in ("state", "info", (GROUP, "observation")):
            del spec[key]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return None

    @staticmethod
    def env_name() -> str:
        return ENV_NAME

    @staticmethod
    def log_info(batch: Any) -> dict[str, float]:
        """The peak normal force of the collected batch (the means are logged by BenchMARL)."""
        return {"collection/info/max_normal_max": batch.get(("next", "info", "max_normal")).max().item()}


class CoopPushTask(Task):
    """Enum of the coop-push BenchMARL tasks (``coop_push/<name>``): one per reference task."""

    PAPER = None
    CIRCLE = None
    FIGURE8 = None
    LINE = None
    RANDOM = None
    HOLD = None

    @staticmethod
    def associated_class():
        return CoopPushClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with its config from ``path`` (default: the shipped
        ``benchmarl_conf/task/coop_push/<task>.yaml``)."""
        if path is None:
            path = str(CONF_DIR / "task" / ENV_NAME / f"{self.name.lower()}.yaml")
        return super().get_from_yaml(path)


assert {t.name.lower() for t in CoopPushTask} == set(TASKS), "CoopPushTask must list coop_env's TASKS"


class CoopPushMetrics(Callback):
    """Logs the evaluation episodes' tracking errors and normal forces, named as ``coop-push
    evaluate``'s metrics but over all steps of the evaluation episodes together:
    ``eval/info/rms_pos_err`` (m), ``eval/info/rms_theta_err`` (rad), ``eval/info/mean_max_normal``
    and ``eval/info/peak_normal`` (mean and peak of the largest normal force per step, N; eq. 2)."""

    def on_evaluation_end(self, rollouts: list) -> None:
        import torch

        if not rollouts or ("next", "info", "pos_err") not in rollouts[0].keys(True):
            return
        info = {k: torch.cat([r.get(("next", "info", k)).reshape(-1) for r in rollouts]) for k in ENV_INFO}
        self.experiment.logger.log({
            "eval/info/rms_pos_err": info["pos_err"].square().mean().sqrt().item(),
            "eval/info/rms_theta_err": info["theta_err"].square().mean().sqrt().item(),
            "eval/info/mean_max_normal": info["max_normal"].mean().item(),
            "eval/info/peak_normal": info["max_normal"].max().item(),
        }, step=self.experiment.n_iters_performed)


def _schema_modules() -> None:
    """Make ``benchmarl.environments.coop_push.<task>.TaskConfig`` importable, where BenchMARL's
    ``_get_task_config_class`` looks for a task's schema (no warning about missing type checks)."""
    pkg_name = f"benchmarl.environments.{ENV_NAME}"
    pkg = sys.modules.get(pkg_name) or types.ModuleType(pkg_name)
    pkg.__path__ = []  # a package without files: only the submodules below
    sys.modules[pkg_name] = pkg
    for t in CoopPushTask:
        mod = types.ModuleType(f"{pkg_name}.{t.name.lower()}")
        mod.TaskConfig = TaskConfig
        sys.modules[mod.__name__] = mod
        setattr(pkg, t.name.lower(), mod)


def register() -> None:
    """Add the coop-push tasks to BenchMARL's registries (idempotent): ``benchmarl.environments.tasks``,
    ``task_config_registry`` (``"coop_push/<task>"``), the schema registry and Hydra's ``ConfigStore``
    (``task/coop_push_<task>_config``) when Hydra is installed."""
    import benchmarl.environments as envs

    if CoopPushTask not in envs.tasks:
        envs.tasks.append(CoopPushTask)
    _schema_modules()
    for t in CoopPushTask:
        full = f"{ENV_NAME}/{t.name.lower()}"
        envs.task_config_registry[full] = t
        envs._task_class_registry[full.replace("/", "_")] = TaskConfig
    try:
        from hydra.core.config_store import ConfigStore
    except ImportError:
        return
    cs = ConfigStore.instance()
    for t in CoopPushTask:
        cs.store(name=f"{ENV_NAME}_{t.name.lower()}_config", group="task", node=TaskConfig)


def make_experiment(algorithm: str = "mappo", task: str = "circle", seed: int = 0,
                    task_config: dict[str, Any] | None = None, callbacks: Sequence[Callback] = (),
                    save_folder: str | None = None, **experiment: Any):
    """A BenchMARL ``Experiment`` of ``algorithm`` (BenchMARL's name: ``mappo``, ``ippo``, ``masac``,
    ``isac``, ``maddpg``, ``iddpg``) on ``coop_push/<task>``, every config from BenchMARL's yamls
    (MLP actor and critic) except ``task_config`` (coop-push keywords) and ``experiment`` (fields of
    BenchMARL's ``ExperimentConfig``, e.g. ``max_n_frames``; ``loggers`` defaults to ``["csv"]``
    here, BenchMARL's yaml also asks for wandb). Adds :class:`CoopPushMetrics` to ``callbacks``."""
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    register()
    if algorithm not in algorithm_config_registry:
        raise ValueError(f"algorithm must be one of {sorted(algorithm_config_registry)}, got {algorithm!r}")
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    t = CoopPushTask[task.upper()]
    task_obj = t.get_from_yaml() if task_config is None else t.get_task(
        {**t.get_from_yaml().config, **task_config})
    exp_cfg = ExperimentConfig.get_from_yaml()
    fields = {f.name for f in dataclasses.fields(ExperimentConfig)}
    unknown = sorted(set(experiment) - fields)
    if unknown:
        raise ValueError(f"unknown ExperimentConfig fields {unknown}; allowed are {sorted(fields)}")
    exp_cfg = dataclasses.replace(exp_cfg, **{"loggers": ["csv"], **experiment})
    if save_folder is not None:
        exp_cfg.save_folder = str(save_folder)
    return Experiment(task=task_obj, algorithm_config=algorithm_config_registry[algorithm].get_from_yaml(),
                      model_config=MlpConfig.get_from_yaml(), critic_model_config=MlpConfig.get_from_yaml(),
                      seed=seed, config=exp_cfg, callbacks=[*callbacks, CoopPushMetrics()])
