"""coop-push: multi-agent dynamic cooperative pushing (PettingZoo / Gymnasium environments).

Public interface (see README): ``parallel_env``, ``env``, ``raw_env``, the batched
``CoopPushCore``, geometry helpers, and the Gymnasium ids ``CoopPush-v0`` registered on import.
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


def _register() -> None:
    """Register the Gymnasium ids once (re-import or reload neither warns nor raises)."""
    import gymnasium

    if "CoopPush-v0" not in gymnasium.registry:
        gymnasium.register(
            id="CoopPush-v0",
            entry_point="coop_env.centralized:CoopPushCentralizedEnv",
            vector_entry_point="coop_env.vector:CoopPushVectorEnv",
        )


_register()
