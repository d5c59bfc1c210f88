"""coop-push: multi-agent dynamic cooperative pushing (PettingZoo / Gymnasium environments).

Public interface (see README): ``parallel_env``, ``env``, ``raw_env``, the batched
``CoopPushCore``, geometry helpers, and the Gymnasium ids ``CoopPush-v0`` registered on import.
"""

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

__version__ = "0.1.0"

__all__ = [
    "DEFAULTS", "EnvConfig", "make_config", "CoopPushCore", "STATE_BASE", "wrap_angle", "Body",
    "Grasp", "grasp_matrix", "is_force_closure", "make_body", "make_grasp", "paper_contacts",
    "paper_triangle", "wrench_matrix", "__version__",
]
