"""coop-push as a BenchMARL environment (needs ``benchmarl``, ``torchrl`` and ``torch``; imported here
only): one BenchMARL task ``coop_push/<task>`` per task of :data:`coop_env.trajectories.TASK_REGISTRY`
(``circle``, ``figure8``, ``line``, ``paper``, ``random``, ``hold`` and any task registered with
:func:`coop_env.trajectories.register_task`), on the batched :class:`coop_env.torchrl_env.CoopPushTorchRLEnv`.

Registered the way BenchMARL's "creating a new task" guide describes, from outside its tree, by
:func:`register` (run on import of this module, again by the Hydra plugin, idempotent): the ``Task``
enum :data:`CoopPushTask` (generated from the task registry: one member per task, its name in upper
case) goes into ``benchmarl.environments.tasks`` and ``task_config_registry``; the config schema
:class:`TaskConfig` (every configuration keyword of :func:`coop_env.make_config` with its default)
is stored in Hydra's ``ConfigStore`` as ``task/coop_push_<task>_config`` and as the task's config
itself, ``task/coop_push/<task>`` (so no yaml file per task). For BenchMARL's command line the
Hydra search-path plugin ``hydra_plugins.coop_push_benchmarl`` (found by Hydra's plugin discovery)
calls :func:`register` and adds :data:`CONF_DIR` (the shipped recipes, ``experiment=coop_push_*``)
to the search path, so::

    python -m benchmarl.run algorithm=mappo task=coop_push/circle task.max_cycles=200

works unchanged. From Python::

    from coop_env.benchmarl_task import make_experiment
    experiment = make_experiment("mappo", "circle", max_n_frames=60_000)
    experiment.run()

A task registered after this module was imported: call :func:`register` again (the enum is then
rebuilt; read it as ``benchmarl_task.CoopPushTask``).

Layout: one group ``fingers`` (N agents, parameters shared by default), continuous actions only
(QMIX/VDN and the other discrete-action algorithms are refused by BenchMARL). The centralized
critics (MAPPO, MASAC, MADDPG) read every agent's observation by default; the task config key
``global_state=True`` gives them the global state ``state`` (B, 16 + 2N) instead (the behaviour
before the key existed, which a pickled experiment without the key keeps).

The recipe that learns (:mod:`coop_env.benchmarl_algorithms`, registered by :func:`register`):
``algorithm=coop_mappo`` or ``coop_ippo``, ``experiment=coop_push``, ``model=layers/coop_push_mlp``
and ``model@critic_model=layers/coop_push_mlp``.

Metrics, whatever the entry point (command line, :func:`make_experiment`, ``Experiment(...)``,
BenchMARL's ``Benchmark``, a reloaded checkpoint), named as ``coop-push evaluate``'s
(:data:`coop_env.metrics.METRICS`): each iteration ``collection/info/<metric>``, the mean over the
episodes that ended in the collected batch (stochastic policy; nothing logged when none ended),
and after each evaluation ``eval/info/<metric>``, the mean over the evaluation episodes; besides
BenchMARL's own step means of the infos ``collection/info/pos_err``, ``theta_err``, ``max_normal``,
``friction_power``, ``collection/info/max_normal_max`` (the batch's peak) and per finger
``collection/fingers/info/normal_force``. The evaluation metrics come from :class:`CoopPushMetrics`,
a BenchMARL callback that :func:`register` adds to every ``Experiment`` on a coop-push task
(BenchMARL's command line passes no callbacks), unless one is given already.

A task config with an unknown key or a bad value is refused when the task is built (``TypeError``
or ``ValueError`` naming the key, the same checks as :func:`coop_env.make_config`).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import inspect
import sys
import types
from collections.abc import Callable, Sequence
from enum import Enum
from pathlib import Path
from typing import Any

import torch
from benchmarl.environments.common import Task, TaskClass
from benchmarl.experiment.callback import Callback
from torchrl.data import Composite
from torchrl.envs import EnvBase

from .config import DEFAULTS, EnvConfig, make_config
from .layout import agent_names
from .torchrl_env import EPISODE, EPISODE_KEYS, GROUP, CoopPushTorchRLEnv
from .trajectories import TASKS

#: BenchMARL environment name (``task=coop_push/<task>``)
ENV_NAME = "coop_push"
#: Hydra config folder added to BenchMARL's search path (the shipped recipes)
CONF_DIR = Path(__file__).resolve().parent / "benchmarl_conf"
#: the task config key that gives the centralized critics (MAPPO, MASAC, MADDPG) the global state
#: ``state`` (``True``) or, the default, no state, so they read every agent's observation
#: (BenchMARL's critic without a state spec): the world-frame pose, reference and time of the state
#: slowed MAPPO's actor (docs/ecosystem.md, "A recipe that learns")
GLOBAL_STATE = "global_state"
#: its value in a task config that has none (from a pickled experiment of a version before the key)
_GLOBAL_STATE_BEFORE = True
#: configuration keywords a task config may set (the trajectory is the task's name; no rendering),
#: and :data:`GLOBAL_STATE`
TASK_CONFIG_KEYS = (*(k for k in DEFAULTS if k not in ("task", "render_mode")), GLOBAL_STATE)
#: the episode entries logged as ``collection/info/<key>`` and ``eval/info/<key>``: the metrics of
#: :data:`coop_env.metrics.METRICS`, ``length`` and ``terminated`` (the fraction terminated)
LOGGED_METRICS = EPISODE_KEYS

__all__ = ["ENV_NAME", "CONF_DIR", "GLOBAL_STATE", "TASK_CONFIG_KEYS", "LOGGED_METRICS", "TaskConfig", "CoopPushClass",
           "CoopPushTask", "CoopPushMetrics", "BenchMARLPolicy", "task_enum", "register", "make_experiment"]

#: the task config schema (BenchMARL's optional ``TaskConfig`` dataclass): every keyword, its default
TaskConfig = dataclasses.make_dataclass(
    "TaskConfig", [*((k, Any, dataclasses.field(default_factory=functools.partial(copy.deepcopy, DEFAULTS[k])))
                     for k in TASK_CONFIG_KEYS if k != GLOBAL_STATE), (GLOBAL_STATE, bool, False)])
TaskConfig.__doc__ = ("coop-push task config: the keywords of coop_env.make_config (task and render_mode "
                      "excepted) and global_state (the centralized critics read the global state).")
TaskConfig.__module__ = __name__


def _task_name(member_name: str) -> str:
    """The task registry's name of the enum member ``member_name`` (its name in upper case)."""
    for t in TASKS:
        if t.upper() == member_name.upper():
            return t
    raise ValueError(f"no coop_push task {member_name.lower()!r}; registered tasks are {list(TASKS)}")


def _task_config(name: str, config: dict[str, Any] | None) -> dict[str, Any]:
    """``config`` checked by :func:`coop_env.make_config` (unknown key or bad value: its error)."""
    config = dict(config or {})
    for bad in ("task", "render_mode"):
        if bad in config:
            raise ValueError(f"{bad!r} is not a coop_push task config key (the task is {name!r}, "
                             f"set by task=coop_push/<task>); allowed keys are {list(TASK_CONFIG_KEYS)}")
    config.setdefault(GLOBAL_STATE, False)
    if not isinstance(config[GLOBAL_STATE], bool):
        raise TypeError(f"{GLOBAL_STATE} must be a bool, got {config[GLOBAL_STATE]!r}")
    make_config(task=name, **{k: v for k, v in config.items() if k != GLOBAL_STATE})
    return config


class CoopPushClass(TaskClass):
    """BenchMARL ``TaskClass`` of the coop-push tasks (see module docstring)."""

    def __init__(self, name: str, config: dict[str, Any] | None):
        #: the task's name in coop_env's registry (``name`` is the enum member's, in upper case)
        self.task = _task_name(name)
        super().__init__(name, _task_config(self.task, config))

    def env_config(self) -> EnvConfig:
        """The task's environment configuration (``make_config`` of its task and config keywords)."""
        return make_config(task=self.task, **{k: v for k, v in self.config.items() if k != GLOBAL_STATE})

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None,
                    device: Any) -> Callable[[], EnvBase]:
        if not continuous_actions:
            raise ValueError("coop_push tasks have continuous actions only (continuous_actions=False given)")
        cfg = self.env_config()
        return lambda: CoopPushTorchRLEnv(num_envs=num_envs, device=device, seed=seed, config=cfg)

    def supports_continuous_actions(self) -> bool:
        return True

    def supports_discrete_actions(self) -> bool:
        return False

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return self.env_config().max_cycles

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: agent_names(self.env_config().n_fingers)}

    # BenchMARL wants the specs without the batch dimension (the agent dimension stays)
    def observation_spec(self, env: EnvBase) -> Composite:
        spec = env.full_observation_spec_unbatched.clone()
        for key in ("state", "info", EPISODE, (GROUP, "info")):
            del spec[key]
        return spec

    def info_spec(self, env: EnvBase) -> Composite | None:
        spec = env.full_observation_spec_unbatched.clone()
        for key in ("state", "info", EPISODE, (GROUP, "observation")):
            del spec[key]
        return spec

    def state_spec(self, env: EnvBase) -> Composite | None:
        """The global state ``state`` if the task config's :data:`GLOBAL_STATE` is true, else ``None``
        (BenchMARL's centralized critics then read every agent's observation)."""
        if not self.config.get(GLOBAL_STATE, _GLOBAL_STATE_BEFORE):
            return None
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
        """``collection/info/<metric>``: the mean over the episodes that ended in ``batch``, and
        ``collection/info/max_normal_max``, the batch's peak normal force (BenchMARL logs the step
        means of the infos itself)."""
        out = {"collection/info/max_normal_max": batch.get(("next", "info", "max_normal")).max().item()}
        done = batch.get(("next", "done"))[..., 0]
        if done.any():
            out.update({f"collection/info/{k}": batch.get(("next", EPISODE, k))[done].mean().item()
                        for k in LOGGED_METRICS})
        return out


class _CoopPushTaskBase(Task):
    """The methods of :data:`CoopPushTask` (a BenchMARL ``Task`` enum without members)."""

    @staticmethod
    def associated_class():
        return CoopPushClass

    def get_from_yaml(self, path: str | None = None) -> TaskClass:
        """The task with the config read from the yaml file ``path``, or (default) with every key at
        its default (:class:`TaskConfig`; no yaml file is shipped per task)."""
        if path is None:
            return self.get_task(dataclasses.asdict(TaskConfig()))
        return super().get_from_yaml(path)


_ENUMS: dict[tuple[str, ...], type[Enum]] = {}


def task_enum() -> type[Enum]:
    """The BenchMARL ``Task`` enum of the registered tasks (members: the names in upper case),
    generated from :data:`coop_env.trajectories.TASK_REGISTRY` (rebuilt when it changed)."""
    names = tuple(TASKS)
    if names not in _ENUMS:
        upper = [n.upper() for n in names]
        clash = sorted({n for n in names if upper.count(n.upper()) > 1})
        if clash:
            raise ValueError(f"tasks {clash} differ only in case; BenchMARL names tasks in lower case")
        _ENUMS[names] = _CoopPushTaskBase("CoopPushTask", upper, module=__name__, qualname="CoopPushTask")
        _ENUMS[names].__doc__ = "Enum of the coop-push BenchMARL tasks (``coop_push/<name>``), one per registered task."
    return _ENUMS[names]


#: the ``Task`` enum of the tasks registered when this module was imported or :func:`register` last ran
CoopPushTask = task_enum()


class CoopPushMetrics(Callback):
    """Logs ``eval/info/<metric>`` after each evaluation: the mean over the evaluation episodes of
    each metric of :data:`LOGGED_METRICS` (``rms_pos_err``, ``rms_theta_err``, ``mean_max_normal``,
    ``peak_normal``, ``final_pos_err``, ``final_theta_err``, ``success``, ``return``, ``length``,
    ``terminated``),
    each episode's value defined as by ``coop-push evaluate`` (the env's ``("episode", <metric>)`` at
    the episode's first ``done``)."""

    def on_evaluation_end(self, rollouts: list) -> None:
        values: dict[str, list[float]] = {k: [] for k in LOGGED_METRICS}
        for r in rollouts:
            if ("next", EPISODE, "rms_pos_err") not in r.keys(True):
                return
            done = r.get(("next", "done")).reshape(-1).nonzero()
            t = int(done[0]) if done.numel() else r.shape[0] - 1
            for k in LOGGED_METRICS:
                values[k].append(float(r.get(("next", EPISODE, k))[t]))
        if rollouts:
            self.experiment.logger.log({f"eval/info/{k}": float(torch.tensor(v).mean()) for k, v in values.items()},
                                       step=self.experiment.n_iters_performed)


class BenchMARLPolicy:
    """A BenchMARL experiment's policy as a batched deterministic policy with the interface of
    ``baselines.policy``: ``act_batch(obs (B, N, 18 + N), state (B, 16 + 2N)) -> (B, N, 2)`` (the
    distribution's deterministic action: the Gaussian mean, or ``tanh`` of the location for
    BenchMARL's tanh-normal; the env clips to the action box) and ``reset(env_ids)``. Build it from
    an ``Experiment`` or with :meth:`from_checkpoint`."""

    def __init__(self, experiment: Any):
        self.experiment = experiment
        self.policy = experiment.policy

    @classmethod
    def from_checkpoint(cls, checkpoint_file: str | Path) -> BenchMARLPolicy:
        """The policy of a BenchMARL checkpoint (``<experiment folder>/checkpoints/checkpoint_<frames>.pt``),
        through BenchMARL's ``Experiment.reload_from_file``: it unpickles the experiment's
        ``config.pkl``, so load only trusted checkpoints. The experiment folder is left as it is (the
        reloaded experiment's ``config.pkl`` and logs go to a temporary folder, no logger, no json);
        BenchMARL's "Reloaded experiment" line goes to stderr."""
        import contextlib
        import tempfile

        from benchmarl.experiment import Experiment

        path = Path(checkpoint_file)
        if not path.is_file():
            raise ValueError(f"checkpoint_file must be a BenchMARL checkpoint file, got {str(path)!r}")
        with tempfile.TemporaryDirectory(prefix="coop-push-benchmarl-") as tmp, \
                contextlib.redirect_stdout(sys.stderr):
            return cls(Experiment.reload_from_file(str(path.resolve()), experiment_patch={
                "save_folder": tmp, "loggers": [], "create_json": False}))

    def reset(self, env_ids: Any = None) -> None:
        pass

    def act_batch(self, obs: Any, state: Any) -> Any:
        import numpy as np
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        obs = torch.as_tensor(np.asarray(obs), dtype=torch.float32)
        td = TensorDict({GROUP: TensorDict({"observation": obs}, batch_size=obs.shape[:2]),
                         "state": torch.as_tensor(np.asarray(state), dtype=torch.float32)},
                        batch_size=obs.shape[:1])
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            return self.policy(td).get((GROUP, "action")).numpy().astype(np.float64)


def _schema_modules(enum: type[Enum]) -> None:
    """Make ``benchmarl.environments.coop_push.<task>.TaskConfig`` importable, where BenchMARL's
    ``_get_task_config_class`` looks for a task's schema (no warning about missing type checks)."""
    pkg_name = f"benchmarl.environments.{ENV_NAME}"
    pkg = sys.modules.get(pkg_name) or types.ModuleType(pkg_name)
    pkg.__path__ = []  # a package without files: only the submodules below
    sys.modules[pkg_name] = pkg
    for t in enum:
        mod = types.ModuleType(f"{pkg_name}.{t.name.lower()}")
        mod.TaskConfig = TaskConfig
        sys.modules[mod.__name__] = mod
        setattr(pkg, t.name.lower(), mod)


def _add_metrics_callback() -> None:
    """Give every BenchMARL ``Experiment`` on a coop-push task a :class:`CoopPushMetrics` callback
    (unless it has one), wrapping ``Experiment.__init__`` once."""
    from benchmarl.experiment import Experiment

    init = Experiment.__init__
    if getattr(init, "_coop_push_metrics", False):
        return
    signature = inspect.signature(init)

    @functools.wraps(init)
    def __init__(*args: Any, **kwargs: Any) -> None:
        bound = signature.bind(*args, **kwargs)
        task, callbacks = bound.arguments.get("task"), list(bound.arguments.get("callbacks") or ())
        if isinstance(task, (CoopPushClass, _CoopPushTaskBase)) and not any(
                isinstance(c, CoopPushMetrics) for c in callbacks):
            bound.arguments["callbacks"] = [*callbacks, CoopPushMetrics()]
        init(*bound.args, **bound.kwargs)

    __init__._coop_push_metrics = True
    Experiment.__init__ = __init__


def register() -> None:
    """Add the registered coop-push tasks to BenchMARL's registries (idempotent; again after a task
    was registered): ``benchmarl.environments.tasks``, ``task_config_registry``
    (``"coop_push/<task>"``), the schema registry, Hydra's ``ConfigStore`` (``task/coop_push/<task>``
    and ``task/coop_push_<task>_config``) when Hydra is installed, the metrics callback, and the
    recipe's algorithms (:func:`coop_env.benchmarl_algorithms.register`)."""
    import benchmarl.environments as envs

    from . import benchmarl_algorithms

    benchmarl_algorithms.register()
    global CoopPushTask
    enum = CoopPushTask = task_enum()
    envs.tasks[:] = [t for t in envs.tasks if not (isinstance(t, type) and issubclass(t, _CoopPushTaskBase))]
    envs.tasks.append(enum)
    _schema_modules(enum)
    for t in enum:
        full = f"{ENV_NAME}/{t.name.lower()}"
        envs.task_config_registry[full] = t
        envs._task_class_registry[full.replace("/", "_")] = TaskConfig
    _add_metrics_callback()
    try:
        from hydra.core.config_store import ConfigStore
    except ImportError:
        return
    cs = ConfigStore.instance()
    for t in enum:
        cs.store(name=f"{ENV_NAME}_{t.name.lower()}_config", group="task", node=TaskConfig)
        cs.store(name=t.name.lower(), group=f"task/{ENV_NAME}", node=TaskConfig)


def make_experiment(algorithm: str = "mappo", task: str = "circle", seed: int = 0,
                    task_config: dict[str, Any] | None = None, callbacks: Sequence[Callback] = (),
                    save_folder: str | None = None, **experiment: Any):
    """A BenchMARL ``Experiment`` of ``algorithm`` (BenchMARL's name: ``mappo``, ``ippo``, ``masac``,
    ``isac``, ``maddpg``, ``iddpg``) on ``coop_push/<task>``, every config from BenchMARL's yamls
    (MLP actor and critic) except ``task_config`` (coop-push keywords) and ``experiment`` (fields of
    BenchMARL's ``ExperimentConfig``, e.g. ``max_n_frames``; ``loggers`` defaults to ``["csv"]``
    here, BenchMARL's yaml also asks for wandb)."""
    from benchmarl.algorithms import algorithm_config_registry
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    register()
    if algorithm not in algorithm_config_registry:
        raise ValueError(f"algorithm must be one of {sorted(algorithm_config_registry)}, got {algorithm!r}")
    if task not in TASKS:
        raise ValueError(f"task must be one of {list(TASKS)}, got {task!r}")
    t = task_enum()[task.upper()]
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
                      seed=seed, config=exp_cfg, callbacks=list(callbacks))


register()
