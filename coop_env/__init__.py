"""coop-push: multi-agent dynamic cooperative pushing (PettingZoo / Gymnasium environments).

Public interface (see README): ``parallel_env``, ``env``, ``raw_env``, the batched
``CoopPushCore``, geometry helpers, and the registry entries made on import (``coop_env.registration``):
Gymnasium ``CoopPush-v0`` and, on PettingZoo 1.27+, ``pettingzoo.make("parallel" | "aec", "coop_push/CoopPush-v0")``.
"""

from . import coop_push_v0
from .config import DEFAULTS, EnvConfig, make_config
from .core import STATE_BASE, CoopPushCore, wrap_angle
from .geometry import (
    Body,
    Grasp,
    grasp_matrix,
    is_force_closure,
    make_body,
    make_grasp,
    paper_contacts,
    paper_triangle,
    wrench_matrix,
)
from .parallel import CoopPushParallelEnv, env, parallel_env, raw_env

__version__ = "0.1.0"

__all__ = [
    "DEFAULTS", "EnvConfig", "make_config", "CoopPushCore", "STATE_BASE", "wrap_angle", "Body",
    "Grasp", "grasp_matrix", "is_force_closure", "make_body", "make_grasp", "paper_contacts",
    "paper_triangle", "wrench_matrix", "__version__", "CoopPushParallelEnv", "env",
    "parallel_env", "raw_env", "coop_push_v0",
]


from .registration import register_envs as _register_envs

_register_envs()
