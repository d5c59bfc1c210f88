"""Training settings: one shared PPO core, one dataclass per learner, and the recipes.

:class:`PPOSettings` holds what both learners share (the PPO core, the budget, the networks): one
field, one flag and one spelling each. :class:`TrainConfig` adds Stable-Baselines3's own fields
(``coop-push train``), :class:`RLlibConfig` RLlib's (``coop-push rllib``). Each field is documented
by the string literal after it (the way CleanRL's ``Args`` works); those strings are the help of the
flags generated from the fields (:mod:`train.config.flags`). No torch, SB3 or Ray import here:
commands, sweeps and reports read and validate settings without loading a learner.

Recipes (:data:`RECIPES`; ``--recipe``, the default ``fast``): ``fast`` is the massively parallel
PPO recipe of Brax / Isaac Gym / rl_games (Rudin et al. 2022, "Learning to Walk in Minutes Using
Massively Parallel Deep RL"; Makoviychuk et al. 2021): hundreds of simulated environments on the
batched core, short rollouts, a few large minibatches and few epochs, so that each PPO update sees
a large, fresh batch and the learner's per-sample cost is small. ``fast-overlap`` is ``fast`` with
the next rollout collected in a second process during each update (``overlap``). ``legacy``
(:data:`LEGACY`) is the recipe used before (MAPPO-style, Yu et al. 2022: 16 environments x 256
steps, 8 minibatches, 10 epochs), kept for comparison; RLlib's defaults are its PPO core (the
train batch of 16 x 256 environment steps in minibatches of 512).

A run directory's ``config.json`` stores ``to_dict()`` under ``"training"``, with the ``framework``
that tells the learners apart; ``from_dict`` reads it back, also from run directories written
before (keys of earlier versions are dropped or renamed, missing keys take the values such a run
was trained with).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, ClassVar

from train.config.seeds import TRAIN_SEED_LIMIT

__all__ = ["PPOSettings", "TrainConfig", "RLlibConfig", "BenchMARLSettings", "RECIPES",
           "LEGACY", "ACTIONS", "ACTIVATIONS", "CRITIC_STATES", "RECURRENT_MODES",
           "DEFAULT_RESIDUAL_SCALE", "stored_framework"]

#: what an SB3 policy outputs: finger actions, or (centralized only) the object wrench split by the LP
ACTIONS = ("finger", "wrench")
#: hidden-layer activations (names stored in config.json; the torch modules live with the networks)
ACTIVATIONS = ("tanh", "relu")
#: scale of the learned action (or wrench) added to the planner's in residual mode
DEFAULT_RESIDUAL_SCALE = 0.5

#: the modes a recurrent (LSTM) policy trains in (``recurrent``)
RECURRENT_MODES = ("shared", "centralized", "ctde")

#: what the ``ctde`` critic reads of the global state besides the own observation (``critic_state``):
#: every finger's last applied forces, or all of ``core.state()`` (runs written before the setting)
CRITIC_STATES: tuple[str, ...] = ("forces", "state")
#: how the learning rate changes over a training (``lr_schedule``)
LR_SCHEDULES: tuple[str, ...] = ("constant", "linear")

#: the earlier recipe (MAPPO-style): what it changes from the defaults
LEGACY: dict[str, Any] = {"timesteps": 500_000, "n_envs": 16, "n_steps": 256, "n_minibatches": 8,
                          "n_epochs": 10, "learning_rate": 3e-4, "net_arch": [128, 128], "stagger": False,
                          "eval_freq": 50_000, "checkpoint_freq": 100_000}


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")


def _check_ints(obj: Any, names: tuple[str, ...], low: int) -> None:
    for name in names:
        v = getattr(obj, name)
        if not _is_int(v) or v < low:
            what = "a positive int" if low == 1 else f"an int >= {low}"
            raise ValueError(f"{name} must be {what}, got {v!r}")


def _check_bools(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        if not isinstance(getattr(obj, name), bool):
            raise ValueError(f"{name} must be True or False, got {getattr(obj, name)!r}")


def _check_reals(obj: Any, bounds: tuple[tuple[str, float, float], ...]) -> None:
    """Each ``(name, lo, hi)``: a finite number in ``(lo, hi]``."""
    for name, lo, hi in bounds:
        v = getattr(obj, name)
        if not _is_real(v) or not lo < v <= hi or not math.isfinite(v):
            raise ValueError(f"{name} must be a number in ({lo}, {hi}], got {v!r}")


@dataclass
class PPOSettings:
    """The PPO settings both learners share. ``timesteps`` and ``checkpoint_freq`` count
    *environment* steps (control periods of one simulated environment)."""

    #: the learner's modes (the first is the default); set by each learner's settings
    MODES: ClassVar[tuple[str, ...]] = ()
    #: ``config.json["training"]["framework"]`` of the runs these settings train
    framework: ClassVar[str] = ""
    #: keys of earlier versions: dropped (derived or constant now) and renamed
    _DROPPED: ClassVar[tuple[str, ...]] = ()
    _RENAMED: ClassVar[dict[str, str]] = {}

    mode: str = "shared"
    """how the fingers map to policies (see the learner's modes)"""
    seed: int = 0
    """training seed, 0 <= seed < 1e6 (validation episodes are drawn from a disjoint range)"""
    timesteps: int = 1_000_000
    """environment steps to train"""
    n_epochs: int = 5
    """passes over each rollout"""
    learning_rate: float = 1e-3
    """Adam step size (the PPO paper's 3e-4, scaled up for minibatches twice the legacy size and
    half the epochs)"""
    gamma: float = 0.99
    """discount factor (looks about 100 control steps, 1 s, ahead)"""
    gae_lambda: float = 0.95
    """GAE lambda"""
    clip_range: float = 0.2
    """PPO clipping range"""
    ent_coef: float = 0.0
    """entropy bonus coefficient"""
    vf_coef: float = 0.5
    """value loss coefficient"""
    max_grad_norm: float = 0.5
    """gradient norm clipping"""
    net_arch: list[int] = field(default_factory=lambda: [128, 128])
    """hidden layer sizes of the actor and of the critic (comma separated on the command line)"""
    activation: str = "tanh"
    """hidden-layer activation"""
    checkpoint_freq: int = 250_000
    """write the checkpoint every this many environment steps"""

    def __post_init__(self) -> None:
        if isinstance(self.net_arch, tuple):
            self.net_arch = list(self.net_arch)
        self.validate()

    def validate(self) -> None:
        """Raise ``ValueError`` naming the field and its allowed values for a bad setting."""
        _check_choice("mode", self.mode, self.MODES)
        _check_choice("activation", self.activation, ACTIVATIONS)
        if not _is_int(self.seed) or not 0 <= self.seed < TRAIN_SEED_LIMIT:
            raise ValueError(f"seed must be an int in [0, {TRAIN_SEED_LIMIT}), got {self.seed!r}")
        _check_ints(self, ("timesteps", "n_epochs", "checkpoint_freq"), 1)
        _check_reals(self, (("learning_rate", 0.0, math.inf), ("gamma", 0.0, 1.0),
                            ("gae_lambda", 0.0, 1.0), ("clip_range", 0.0, math.inf),
                            ("max_grad_norm", 0.0, math.inf)))
        for name in ("ent_coef", "vf_coef"):
            v = getattr(self, name)
            if not _is_real(v) or not 0 <= v < math.inf:
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        if (not isinstance(self.net_arch, list) or not self.net_arch
                or not all(_is_int(x) and x >= 1 for x in self.net_arch)):
            raise ValueError(f"net_arch must list at least one positive hidden layer size, "
                             f"got {self.net_arch!r}")

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict stored as ``config.json["training"]``, with the ``framework``."""
        return {"framework": self.framework, **dataclasses.asdict(self)}

    @classmethod
    def _old_run_defaults(cls) -> dict[str, Any]:
        """Values of the keys a run directory of an earlier version may lack."""
        return {}

    @classmethod
    def from_dict(cls, d: dict[str, Any] | PPOSettings) -> PPOSettings:
        """Read :meth:`to_dict`'s output back (also from earlier run directories: keys of
        earlier versions are dropped or renamed, missing keys take the values such a run was
        trained with); another framework's settings or unknown keys raise ``ValueError``."""
        if isinstance(d, cls):
            return dataclasses.replace(d)
        if not isinstance(d, dict):
            raise TypeError(f"training settings must be a dict or {cls.__name__}, got {type(d).__name__}")
        framework = stored_framework(d)
        if framework != cls.framework:
            raise ValueError(f"these are {framework!r} training settings, expected {cls.framework!r} "
                             f"({cls.__name__})")
        d = {cls._RENAMED.get(k, k): v for k, v in d.items() if k not in ("framework", *cls._DROPPED)}
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown training configuration keys {sorted(unknown)}; allowed keys "
                             f"are {sorted(names)}")
        return cls(**{**cls._old_run_defaults(), **d})


@dataclass
class TrainConfig(PPOSettings):
    """PPO (Stable-Baselines3) training configuration of ``coop-push train``.

    In ``shared`` and ``ctde`` modes SB3 sees ``N`` samples (slots) per environment step; the
    minibatch size follows from the rollout: ``n_envs * n_steps * slots_per_env / n_minibatches``.
    """

    MODES: ClassVar[tuple[str, ...]] = ("shared", "centralized", "ctde")
    framework: ClassVar[str] = "sb3"
    _DROPPED: ClassVar[tuple[str, ...]] = ("residual_log_std_init",)

    mode: str = "shared"
    """shared (per-agent observations, one policy for all fingers), centralized (one policy sees
    all observations and outputs all fingers' actions) or ctde (decentralised actors, centralized
    critic on [own observation, part of the global state: critic_state])"""
    action: str = "finger"
    """finger: the policy outputs finger actions; wrench: the centralized policy outputs the
    object-frame generalized force u_bar (eq. 27) in units of m*g (torque m*g*r_g), split into
    finger forces by the minimax LP (eq. 37); with residual, a correction of the planner's wrench"""
    residual: bool = False
    """learn a correction added to the baseline planner's action (or wrench)"""
    n_envs: int = 128
    """simulated environments stepped together on one batched core"""
    n_steps: int = 32
    """rollout length per environment per PPO update"""
    n_minibatches: int = 4
    """minibatches per epoch (minibatch size = n_envs * n_steps * slots_per_env / n_minibatches)"""
    log_std_init: float | None = None
    """initial log standard deviation of the Gaussian policy (None: -0.5, std 0.6; -1.0 with
    residual, so early exploration does not swamp the planner's action)"""
    residual_scale: float = DEFAULT_RESIDUAL_SCALE
    """scale of the learned action in residual mode"""
    critic_state: str = "forces"
    """ctde: what the centralized critic reads of the global state besides the agent's own
    observation: forces (every finger's last applied forces, what the observations lack) or state
    (all of core.state(), as before this setting: its world-frame pose and reference and the time,
    which the value does not depend on, slowed the actor's learning; docs/results.md)"""
    stagger: bool = False
    """end the first episode of each training environment at a random length in [1, max_cycles]
    (a time-limit truncation, value-bootstrapped), so that the environments do not all restart at
    the same step and every short rollout mixes all phases of an episode (legged_gym's random
    initial episode length, Rudin et al. 2022)"""
    norm_obs: bool = True
    """normalise observations with running statistics (SB3 VecNormalize)"""
    norm_reward: bool = True
    """normalise rewards by a running estimate of the return's standard deviation"""
    clip_obs: float = 10.0
    """clip normalised observations to [-clip_obs, clip_obs]"""
    eval_freq: int = 100_000
    """evaluate on the held-out validation episodes every this many environment steps (0: never)"""
    eval_episodes: int = 16
    """validation episodes per evaluation"""
    torch_threads: int = 1
    """torch intra-op threads; 1 is right whenever other processes share the cores (two
    trainings at once, a busy machine: 2 threads then collapse to a fraction of the speed); on an
    idle 2-core machine 2 threads measured 1.3x faster"""
    sim_threads: int = 1
    """simulator (numba) threads while training: one steps the training batch as fast as two
    (docs/performance.md, "Training throughput"), and a training cannot then stall on a starved
    second thread when more processes than cores are busy"""
    overlap: bool = False
    """collect the next rollout in a second process while the networks update (one update of
    policy lag, values from the current critic; train/learners/sb3/overlap.py); uses a second core"""
    fast_update: bool = True
    """run SB3's PPO update (PPO.train) with its passes written out (train/learners/sb3/fast_update.py:
    the same loss, minibatches and optimizer, the numbers up to float32 rounding; MLP policies with a
    Gaussian only, others always run SB3's); --no-fast-update: SB3's own"""
    recurrent: bool = False
    """an LSTM policy (the methods shared-lstm and centralized-lstm): sb3-contrib's RecurrentPPO with
    MlpLstmPolicy (the observations pass through an LSTM, one for the actor and one for the critic,
    before the net_arch MLPs; its state is carried through each episode), the same PPO settings on
    sequences of the rollout; shared, centralized and ctde (the critic's LSTM reads the critic state too)
    modes with finger actions only, no residual,
    overlap or fast_update (train/learners/sb3/recurrent.py)"""
    lstm_hidden_size: int = 64
    """recurrent: hidden units of the actor's and of the critic's LSTM (one layer each)"""
    lr_schedule: str = "constant"
    """constant: learning_rate throughout; linear: from learning_rate down to 0 at timesteps
    (SB3's progress_remaining, rl-baselines3-zoo's lin_ schedules; a run continued to more
    timesteps follows the line to its new end)"""
    excess_weight: float = 0.0
    """reward shaping in training only: each step's reward less excess_weight * (max_i F_in - F*) /
    F_scale, F* the least max normal force that applies the fingers' own wrench (the minimax LP,
    eq. 37, with each episode's finger friction; baselines.coordination.least_max_normal): it prices
    the force the fingers spend beyond what their wrench needs, not the wrench. Evaluations use
    the env's reward; with the wrench action the forces are the LP's own and the term is 0"""
    pos_sq_weight: float = 0.0
    """reward shaping in training only: each step's reward less pos_sq_weight * (|e_p| /
    REWARD_POS_SCALE)^2 (coop_env.layout; 5 cm), a quadratic price on the position error beside eq. 2's
    exp(-|e_p| / REWARD_POS_SCALE), which is about linear at the errors of a tracking policy (< 1 cm):
    it weighs the large errors of the transient as the rms error does. Evaluations use the env's
    reward"""
    smooth_coef: float = 0.0
    """recurrent: the temporal smoothness term of CAPS (Mysore et al. 2021) in the PPO loss, smooth_coef
    times the mean over consecutive steps of a sequence of ||mu(s_t+1) - mu(s_t)||^2, mu the actor's
    mean action (action units): it prices a policy that changes its forces from step to step (0: off,
    sb3-contrib's loss as it is)"""
    final_force_weight: float | None = None
    """a curriculum on the reward's force price, in training only: its weight moves linearly from the
    env's (reward_weights['force'], --force-weight) at step 0 to this value at timesteps, set at the
    start of each rollout (tracking is learnt first, the force priced more as training goes on);
    None: the env's weight throughout. Evaluations use the env's reward; not with overlap"""

    def validate(self) -> None:
        super().validate()
        _check_choice("action", self.action, ACTIONS)
        _check_choice("critic_state", self.critic_state, CRITIC_STATES)
        _check_choice("lr_schedule", self.lr_schedule, LR_SCHEDULES)
        if self.action == "wrench" and self.mode != "centralized":
            raise ValueError(f"action='wrench' needs mode='centralized', got mode={self.mode!r}")
        _check_bools(self, ("residual", "stagger", "norm_obs", "norm_reward", "overlap", "fast_update",
                            "recurrent"))
        _check_ints(self, ("n_envs", "n_steps", "n_minibatches", "eval_episodes", "torch_threads",
                           "sim_threads", "lstm_hidden_size"), 1)
        if self.recurrent:
            self._check_recurrent()
        _check_ints(self, ("eval_freq",), 0)
        _check_reals(self, (("residual_scale", 0.0, math.inf), ("clip_obs", 0.0, math.inf)))
        if not _is_real(self.excess_weight) or not math.isfinite(self.excess_weight) or self.excess_weight < 0:
            raise ValueError(f"excess_weight must be a non-negative finite number, got {self.excess_weight!r}")
        if not _is_real(self.pos_sq_weight) or not math.isfinite(self.pos_sq_weight) or self.pos_sq_weight < 0:
            raise ValueError(f"pos_sq_weight must be a non-negative finite number, got {self.pos_sq_weight!r}")
        if not _is_real(self.smooth_coef) or not math.isfinite(self.smooth_coef) or self.smooth_coef < 0:
            raise ValueError(f"smooth_coef must be a non-negative finite number, got {self.smooth_coef!r}")
        if self.smooth_coef and not self.recurrent:
            raise ValueError(f"smooth_coef={self.smooth_coef!r} needs recurrent=True (an LSTM policy, whose "
                             "minibatches hold consecutive steps)")
        if self.final_force_weight is not None:
            if not _is_real(self.final_force_weight) or not math.isfinite(self.final_force_weight) \
                    or self.final_force_weight < 0:
                raise ValueError("final_force_weight must be a non-negative finite number or None, got "
                                 f"{self.final_force_weight!r}")
            if self.overlap:
                raise ValueError("final_force_weight cannot run with overlap=True: the rollout worker's env "
                                 "is in another process (--no-overlap)")
        if self.log_std_init is not None and (not _is_real(self.log_std_init)
                                              or not math.isfinite(self.log_std_init)):
            raise ValueError(f"log_std_init must be a finite number or None, got {self.log_std_init!r}")

    def _check_recurrent(self) -> None:
        """What RecurrentPPO cannot do: ``ValueError`` naming the setting."""
        if self.mode not in RECURRENT_MODES:
            raise ValueError(f"recurrent=True needs mode in {RECURRENT_MODES}, got mode={self.mode!r}")
        for name, bad, why in (("action", "wrench", "finger actions only"),
                               ("residual", True, "no residual on the planner"),
                               ("overlap", True, "rollouts in this process only (--no-overlap)"),
                               ("fast_update", True, "sb3-contrib's own update (--no-fast-update)")):
            if getattr(self, name) == bad:
                raise ValueError(f"recurrent=True cannot run with {name}={bad!r}: {why}")

    @property
    def log_std(self) -> float:
        """The initial log standard deviation actually used (``log_std_init`` resolved)."""
        if self.log_std_init is not None:
            return float(self.log_std_init)
        return -1.0 if self.residual else -0.5

    def batch_size(self, slots_per_env: int = 1) -> int:
        """SB3 minibatch size for a VecEnv with ``slots_per_env`` slots per environment."""
        return max(1, self.n_envs * self.n_steps * slots_per_env // self.n_minibatches)

    def to_dict(self) -> dict[str, Any]:
        """:meth:`PPOSettings.to_dict` with ``log_std_init`` resolved."""
        return {**super().to_dict(), "log_std_init": self.log_std}

    @classmethod
    def _old_run_defaults(cls) -> dict[str, Any]:
        # runs written before a key existed were trained with the legacy recipe, the whole state
        # and SB3's own update
        return {**LEGACY, "critic_state": "state", "fast_update": False}

    @classmethod
    def recipe(cls, name: str = "fast", **overrides: Any) -> TrainConfig:
        """The configuration of recipe ``name`` (:data:`RECIPES`) with ``overrides``."""
        if name not in RECIPES:
            raise ValueError(f"recipe must be one of {tuple(RECIPES)}, got {name!r}")
        return cls(**{**RECIPES[name], **overrides})


@dataclass
class RLlibConfig(PPOSettings):
    """RLlib PPO training configuration of ``coop-push rllib`` (its PPO core is the legacy
    recipe's: one train batch is the legacy rollout of 16 x 256 environment steps)."""

    MODES: ClassVar[tuple[str, ...]] = ("shared", "independent")
    #: who steps the environments of an env runner (the first is the default)
    ENV_RUNNERS: ClassVar[tuple[str, ...]] = ("batched", "rllib")
    framework: ClassVar[str] = "rllib"
    _DROPPED: ClassVar[tuple[str, ...]] = ("algorithm",)
    _RENAMED: ClassVar[dict[str, str]] = {"num_epochs": "n_epochs"}

    mode: str = "shared"
    """shared (one RLModule for every finger, parameter sharing) or independent (one per finger)"""
    timesteps: int = LEGACY["timesteps"]
    n_epochs: int = LEGACY["n_epochs"]
    learning_rate: float = LEGACY["learning_rate"]
    checkpoint_freq: int = LEGACY["checkpoint_freq"]
    num_env_runners: int = 1
    """remote env runners (one CPU each; 0: sample in the driver)"""
    env_runner: str = "batched"
    """batched: each env runner steps its environments as one batched core, one forward pass per
    module for all of them (coop_env.rllib_env.CoopPushEnvRunner); rllib: RLlib's
    MultiAgentEnvRunner, one PettingZoo env per environment"""
    num_envs_per_env_runner: int = 64
    """environments per env runner"""
    train_batch_size: int = LEGACY["n_envs"] * LEGACY["n_steps"]
    """environment steps per PPO iteration"""
    minibatch_size: int = LEGACY["n_envs"] * LEGACY["n_steps"] // LEGACY["n_minibatches"]
    """samples per minibatch"""

    checkpoint_every_s: float = 300.0
    """also write the checkpoint when this many seconds of wall clock passed since the last one
    (0: by environment steps only), so that a run Ray loses keeps its progress"""

    def validate(self) -> None:
        super().validate()
        _check_choice("env_runner", self.env_runner, self.ENV_RUNNERS)
        _check_ints(self, ("num_envs_per_env_runner", "train_batch_size", "minibatch_size"), 1)
        _check_ints(self, ("num_env_runners",), 0)
        v = self.checkpoint_every_s
        if not _is_real(v) or not 0 <= v < math.inf:
            raise ValueError(f"checkpoint_every_s must be a number >= 0 (0: never by time), got {v!r}")

    @classmethod
    def _old_run_defaults(cls) -> dict[str, Any]:
        # runs written before these keys existed: RLlib's own env runner, one env each
        return {"env_runner": "rllib", "num_envs_per_env_runner": 1}


@dataclass
class BenchMARLSettings:
    """What a BenchMARL experiment folder records of its training, as a run's ``training`` entry
    (:mod:`train.runs.benchmarl` reads it from the experiment's ``config.pkl``). BenchMARL trains these
    runs from its own command line (or ``coop_env.benchmarl_task.make_experiment``), not coop-push:
    no flags, and its methods are BenchMARL's algorithms, ``benchmarl-ALGORITHM``, not listed in the
    method table."""

    #: any algorithm of BenchMARL's registry (no fixed list)
    MODES: ClassVar[tuple[str, ...]] = ()
    framework: ClassVar[str] = "benchmarl"

    mode: str = "coop_mappo"
    """the BenchMARL algorithm, its name in BenchMARL's algorithm registry (algorithm=NAME on its
    command line; coop_mappo and coop_ippo are the shipped recipe)"""
    seed: int = 0
    """the experiment's seed"""
    timesteps: int = 0
    """the frame budget (BenchMARL's max_n_frames; a frame is one step of one environment)"""
    eval_episodes: int = 0
    """episodes of each of BenchMARL's periodic evaluations (experiment.evaluation_episodes)"""
    algorithm_config: dict[str, Any] = field(default_factory=dict)
    """BenchMARL's algorithm config, field by field"""
    experiment_config: dict[str, Any] = field(default_factory=dict)
    """BenchMARL's experiment config, field by field"""
    model_config: dict[str, Any] = field(default_factory=dict)
    """the actor's model config"""
    critic_model_config: dict[str, Any] = field(default_factory=dict)
    """the critic's model config"""

    def __post_init__(self) -> None:
        if not isinstance(self.mode, str) or not self.mode.isidentifier():
            raise ValueError(f"mode must be the name of a BenchMARL algorithm (e.g. 'coop_mappo'), got {self.mode!r}")
        if not _is_int(self.seed):
            raise ValueError(f"seed must be an int, got {self.seed!r}")
        _check_ints(self, ("timesteps", "eval_episodes"), 0)
        for name in ("algorithm_config", "experiment_config", "model_config", "critic_model_config"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a dict, got {type(getattr(self, name)).__name__}")

    def to_dict(self) -> dict[str, Any]:
        """The ``training`` entry of the run, with the ``framework``."""
        return {"framework": self.framework, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BenchMARLSettings:
        """:meth:`to_dict`'s output read back; another framework's entry or unknown keys: ``ValueError``."""
        if stored_framework(d) != cls.framework:
            raise ValueError(f"these are {stored_framework(d)!r} training settings, expected {cls.framework!r}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names - {"framework"})
        if unknown:
            raise ValueError(f"unknown training configuration keys {unknown}; allowed keys are {sorted(names)}")
        return cls(**{k: v for k, v in d.items() if k != "framework"})


def stored_framework(training: dict[str, Any]) -> str:
    """The ``framework`` of a ``config.json["training"]`` entry; runs written before the entry
    existed are ``coop-push train`` (SB3) runs."""
    return training.get("framework") or TrainConfig.framework


#: recipe name -> the fields it sets (the rest keep the TrainConfig defaults); "fast" = the defaults
RECIPES: dict[str, dict[str, Any]] = {"fast": {}, "fast-overlap": {"overlap": True}, "legacy": LEGACY}
