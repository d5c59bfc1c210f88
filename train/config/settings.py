"""The one training configuration: :class:`TrainConfig` (one documented field per setting, the way
CleanRL's ``Args`` works), the recipes, and the ``coop-push train`` flags generated from it.

No torch or Stable-Baselines3 import here: commands, sweeps and reports read and validate training
configurations without loading the learner.

Recipes (:data:`RECIPES`; ``--recipe``, the default ``fast``): ``fast`` is the massively parallel
PPO recipe of Brax / Isaac Gym / rl_games (Rudin et al. 2022, "Learning to Walk in Minutes Using
Massively Parallel Deep RL"; Makoviychuk et al. 2021): hundreds of simulated environments on the
batched core, short rollouts, a few large minibatches and few epochs, so that each PPO update sees
a large, fresh batch and the learner's per-sample cost is small. ``fast-overlap`` is ``fast`` with
the next rollout collected in a second process during each update (``overlap``). ``legacy`` is the recipe used
before (MAPPO-style, Yu et al. 2022: 16 environments x 256 steps, 8 minibatches, 10 epochs), kept
for comparison (``coop-push bench --train`` and the recipe learning curves).

The run directory's ``config.json`` stores :meth:`TrainConfig.to_dict` under ``"training"``;
:meth:`TrainConfig.from_dict` reads it back (also from run directories written before this
module existed: their extra key ``residual_log_std_init`` is ignored).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import math
import numbers
import textwrap
from dataclasses import dataclass, field
from typing import Any

__all__ = ["TrainConfig", "RECIPES", "MODES", "ACTIONS", "ACTIVATIONS", "METHODS", "method_name", "TRAIN_SEED_LIMIT",
           "VALIDATION_SEED_BASE", "validation_seeds", "add_train_arguments",
           "train_config_from_args", "field_docs", "markdown_table"]

MODES = ("shared", "centralized", "ctde")
#: what the policy outputs: finger actions, or (centralized only) the object wrench split by the LP
ACTIONS = ("finger", "wrench")


def method_name(mode: str, action: str = "finger", residual: bool = False) -> str:
    """A learned method's name, ``MODE[-wrench][-residual]`` (run directories, sweeps, Pareto)."""
    return f"{mode}{'-wrench' if action == 'wrench' else ''}{'-residual' if residual else ''}"


#: every learned (SB3) method: name -> the ``coop-push train`` flags that select it
METHODS: dict[str, tuple[str, ...]] = {
    method_name(m, a, r): ("--mode", m) + (("--action", a) if a != "finger" else ())
    + (("--residual",) if r else ())
    for m in MODES for a in ACTIONS for r in (False, True) if a == "finger" or m == "centralized"}
#: hidden-layer activations (names stored in config.json; the torch modules live in train.policies)
ACTIVATIONS = ("tanh", "relu")
#: training seeds must be below this; validation (periodic evaluation) and test seeds live above it
TRAIN_SEED_LIMIT = 1_000_000
VALIDATION_SEED_BASE = 10_000_000_000


def validation_seeds(seed: int, n: int) -> list[int]:
    """Held-out per-episode seeds for periodic evaluation during training (disjoint from the
    training seeds, which are below ``TRAIN_SEED_LIMIT``, and from
    :func:`train.evaluate.evaluation_seeds`)."""
    return [VALIDATION_SEED_BASE + 1000 * int(seed) + k for k in range(n)]


@dataclass
class TrainConfig:
    """PPO (Stable-Baselines3) training configuration of ``coop-push train``.

    ``timesteps``, ``eval_freq`` and ``checkpoint_freq`` count *environment* steps (control
    periods of one simulated environment), the same for every mode; in ``shared`` and ``ctde``
    modes SB3 sees ``N`` samples (slots) per environment step. The minibatch size follows from the
    rollout: ``n_envs * n_steps * slots_per_env / n_minibatches``.
    """

    mode: str = "shared"
    """shared (per-agent observations, one policy for all fingers), centralized (one policy sees
    all observations and outputs all fingers' actions) or ctde (decentralised actors, centralized
    critic on [own observation, global state])"""
    action: str = "finger"
    """finger: the policy outputs finger actions; wrench: the centralized policy outputs the
    object-frame generalized force u_bar (eq. 27) in units of m*g (torque m*g*r_g), split into
    finger forces by the minimax LP (eq. 37); with residual, a correction of the planner's wrench"""
    residual: bool = False
    """learn a correction added to the baseline planner's action (or wrench)"""
    seed: int = 0
    """training seed, 0 <= seed < 1e6 (validation episodes are drawn from a disjoint range)"""
    timesteps: int = 1_000_000
    """environment steps to train"""
    n_envs: int = 128
    """simulated environments stepped together on one batched core"""
    n_steps: int = 32
    """rollout length per environment per PPO update"""
    n_minibatches: int = 4
    """minibatches per epoch (minibatch size = n_envs * n_steps * slots_per_env / n_minibatches)"""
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
    log_std_init: float | None = None
    """initial log standard deviation of the Gaussian policy (None: -0.5, std 0.6; -1.0 with
    residual, so early exploration does not swamp the planner's action)"""
    residual_scale: float = 0.5
    """scale of the learned action in residual mode"""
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
    checkpoint_freq: int = 250_000
    """write the checkpoint every this many environment steps"""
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
    policy lag, values from the current critic; train/overlap.py); uses a second core"""

    def __post_init__(self) -> None:
        if isinstance(self.net_arch, tuple):
            self.net_arch = list(self.net_arch)
        self.validate()

    # ------------------------------------------------------------------ validation
    def validate(self) -> None:
        """Raise ``ValueError`` naming the field and its allowed values for a bad setting."""
        for name, choices in (("mode", MODES), ("action", ACTIONS), ("activation", ACTIVATIONS)):
            if getattr(self, name) not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {getattr(self, name)!r}")
        if self.action == "wrench" and self.mode != "centralized":
            raise ValueError(f"action='wrench' needs mode='centralized', got mode={self.mode!r}")
        for name in ("residual", "stagger", "norm_obs", "norm_reward", "overlap"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if not _is_int(self.seed) or not 0 <= self.seed < TRAIN_SEED_LIMIT:
            raise ValueError(f"seed must be an int in [0, {TRAIN_SEED_LIMIT}), got {self.seed!r}")
        for name in ("timesteps", "n_envs", "n_steps", "n_minibatches", "n_epochs", "eval_episodes",
                     "checkpoint_freq", "torch_threads", "sim_threads"):
            v = getattr(self, name)
            if not _is_int(v) or v < 1:
                raise ValueError(f"{name} must be a positive int, got {v!r}")
        if not _is_int(self.eval_freq) or self.eval_freq < 0:
            raise ValueError(f"eval_freq must be an int >= 0 (0: never), got {self.eval_freq!r}")
        for name, lo, hi in (("learning_rate", 0.0, math.inf), ("gamma", 0.0, 1.0),
                             ("gae_lambda", 0.0, 1.0), ("clip_range", 0.0, math.inf),
                             ("max_grad_norm", 0.0, math.inf), ("residual_scale", 0.0, math.inf),
                             ("clip_obs", 0.0, math.inf)):
            v = getattr(self, name)
            if not _is_real(v) or not lo < v <= hi or not math.isfinite(v):
                raise ValueError(f"{name} must be a number in ({lo}, {hi}], got {v!r}")
        for name in ("ent_coef", "vf_coef"):
            v = getattr(self, name)
            if not _is_real(v) or not 0 <= v < math.inf:
                raise ValueError(f"{name} must be a non-negative number, got {v!r}")
        if self.log_std_init is not None and (not _is_real(self.log_std_init)
                                              or not math.isfinite(self.log_std_init)):
            raise ValueError(f"log_std_init must be a finite number or None, got {self.log_std_init!r}")
        if (not isinstance(self.net_arch, list) or not self.net_arch
                or not all(_is_int(x) and x >= 1 for x in self.net_arch)):
            raise ValueError(f"net_arch must list at least one positive hidden layer size, "
                             f"got {self.net_arch!r}")

    # ------------------------------------------------------------------ derived values
    @property
    def log_std(self) -> float:
        """The initial log standard deviation actually used (``log_std_init`` resolved)."""
        if self.log_std_init is not None:
            return float(self.log_std_init)
        return -1.0 if self.residual else -0.5

    def batch_size(self, slots_per_env: int = 1) -> int:
        """SB3 minibatch size for a VecEnv with ``slots_per_env`` slots per environment."""
        return max(1, self.n_envs * self.n_steps * slots_per_env // self.n_minibatches)

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict stored as ``config.json["training"]`` (``log_std_init`` resolved)."""
        d = dataclasses.asdict(self)
        d["log_std_init"] = self.log_std
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        """Read :meth:`to_dict`'s output back; keys of earlier versions that are now derived
        (``residual_log_std_init``) are dropped, missing keys take the *legacy* recipe's values
        (the recipe such a run was trained with); unknown keys raise ``ValueError``."""
        if isinstance(d, TrainConfig):
            return dataclasses.replace(d)
        d = {k: v for k, v in d.items() if k not in _DROPPED}
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown training configuration keys {sorted(unknown)}; allowed keys "
                             f"are {sorted(names)}")
        missing = {k: v for k, v in RECIPES["legacy"].items() if k not in d}
        return cls(**{**missing, **d})

    @classmethod
    def recipe(cls, name: str = "fast", **overrides: Any) -> TrainConfig:
        """The configuration of recipe ``name`` (:data:`RECIPES`) with ``overrides``."""
        if name not in RECIPES:
            raise ValueError(f"recipe must be one of {tuple(RECIPES)}, got {name!r}")
        return cls(**{**RECIPES[name], **overrides})


#: keys stored by earlier versions that are derived now
_DROPPED = ("residual_log_std_init",)

#: recipe name -> the fields it sets (the rest keep the TrainConfig defaults); "fast" = the defaults
RECIPES: dict[str, dict[str, Any]] = {
    "fast": {},
    "fast-overlap": {"overlap": True},
    "legacy": {"timesteps": 500_000, "n_envs": 16, "n_steps": 256, "n_minibatches": 8,
               "n_epochs": 10, "learning_rate": 3e-4, "net_arch": [128, 128], "stagger": False,
               "eval_freq": 50_000, "checkpoint_freq": 100_000},
}


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def field_docs(cls: type = TrainConfig) -> dict[str, str]:
    """Field name -> its docstring (the string literal right after the field), one line."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for a, b in zip(body, body[1:], strict=False):
        if (isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name) and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant) and isinstance(b.value.value, str)):
            docs[a.target.id] = " ".join(b.value.value.split())
    return docs


#: extra spellings kept from earlier versions of the command line
_ALIASES = {"learning_rate": ("--lr",)}


def _list_of_ints(s: str) -> list[int]:
    try:
        return [int(x) for x in s.split(",") if x.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected comma separated ints, got {s!r}") from exc


def _float_or_none(s: str) -> float | None:
    return None if s.strip().lower() == "none" else float(s)


def add_train_arguments(parser: argparse.ArgumentParser, exclude: tuple[str, ...] = (),
                        title: str = "training configuration (TrainConfig)") -> None:
    """One flag per :class:`TrainConfig` field (``--n-envs`` for ``n_envs``; booleans as
    ``--residual/--no-residual``; help = the field's docstring and its default) and ``--recipe``.
    Flags not given stay out of the namespace (:func:`train_config_from_args` keeps the recipe's
    value)."""
    g = parser.add_argument_group(title)
    docs = field_docs()
    S = argparse.SUPPRESS
    if "recipe" not in exclude:
        g.add_argument("--recipe", choices=tuple(RECIPES), default=S,
                       help="base recipe the other flags change: fast (massively parallel, the "
                            "default), fast-overlap (fast with --overlap) or legacy (16 envs x "
                            "256 steps, 10 epochs)")
    choices = {"mode": MODES, "action": ACTIONS, "activation": ACTIVATIONS}
    default = TrainConfig()
    for f in dataclasses.fields(TrainConfig):
        if f.name in exclude:
            continue
        flags = ["--" + f.name.replace("_", "-"), *_ALIASES.get(f.name, ())]
        d = getattr(default, f.name)
        shown = ",".join(map(str, d)) if isinstance(d, list) else d
        help_ = f"{docs.get(f.name, '')} (default {shown})"
        if isinstance(d, bool):
            g.add_argument(*flags, dest=f.name, action=argparse.BooleanOptionalAction, default=S,
                           help=help_)
            continue
        typ: Any = {int: int, float: float, str: str, list: _list_of_ints}.get(type(d), _float_or_none)
        g.add_argument(*flags, dest=f.name, type=typ, choices=choices.get(f.name), default=S,
                       metavar=None if f.name in choices else f.name.split("_")[-1].upper(),
                       help=help_)


def train_config_from_args(args: argparse.Namespace, **overrides: Any) -> TrainConfig:
    """:class:`TrainConfig` of ``--recipe`` (default fast) with the flags given, then
    ``overrides``."""
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(TrainConfig)
             if hasattr(args, f.name)}
    return TrainConfig.recipe(getattr(args, "recipe", "fast"), **{**given, **overrides})


def markdown_table() -> str:
    """The training configuration as a markdown table (flag, default, legacy value, meaning),
    from the :class:`TrainConfig` fields and their docstrings (for the README)."""
    docs = field_docs()
    default = TrainConfig()
    legacy = TrainConfig.recipe("legacy")
    rows = ["| flag | default (`fast`) | `legacy` | meaning |", "|---|---|---|---|"]

    def show(v: Any) -> str:
        return ",".join(map(str, v)) if isinstance(v, list) else str(v)

    for f in dataclasses.fields(TrainConfig):
        d, g = getattr(default, f.name), getattr(legacy, f.name)
        rows.append(f"| `--{f.name.replace('_', '-')}` | {show(d)} | {show(g) if g != d else ''} | "
                    f"{docs.get(f.name, '')} |")
    return "\n".join(rows)
