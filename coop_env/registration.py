"""Registry entries made on ``import coop_env``: the Gymnasium ids and, on PettingZoo 1.27+ (the releases
with a Gymnasium-like registry), the PettingZoo AEC and parallel entries.

- Gymnasium: ``gymnasium.make("CoopPush-v0", **config)`` (single-agent centralized view) and
  ``gymnasium.make_vec("CoopPush-v0", num_envs=B, vectorization_mode="vector_entry_point")``.
- PettingZoo 1.27+: ``pettingzoo.make("parallel", "coop_push/CoopPush-v0", **config)`` and
  ``pettingzoo.make("aec", "coop_push/CoopPush-v0", **config)`` build the same environments as
  ``coop_env.parallel_env(**config)`` and ``coop_env.env(**config)`` (same validation: an unknown key
  or a bad value raises the same ``ValueError``). PettingZoo (1.27, 1.28) has no plugin entry-point group,
  so ``import coop_env`` has to come first, as for mpe2's ``mpe/...`` ids.

On PettingZoo 1.25-1.26 (no registry) only the module entry points exist:
``coop_env.parallel_env``, ``coop_env.env`` and ``coop_env.coop_push_v0``.
"""

from __future__ import annotations

from typing import Any

#: Gymnasium id (single-agent centralized view, vector entry point)
GYMNASIUM_ID = "CoopPush-v0"
#: PettingZoo registry id, ``[namespace/]Name-vN`` (PettingZoo 1.27+); AEC and parallel entries
PETTINGZOO_ID = "coop_push/CoopPush-v0"
#: PettingZoo entry points (the versioned module, as PettingZoo's own and mpe2's entries use)
PETTINGZOO_ENTRY_POINTS = {"aec": "coop_env.coop_push_v0:env",
                           "parallel": "coop_env.coop_push_v0:parallel_env"}

__all__ = ["GYMNASIUM_ID", "PETTINGZOO_ID", "PETTINGZOO_ENTRY_POINTS", "has_pettingzoo_registry",
           "register_envs"]


def has_pettingzoo_registry() -> bool:
    """True when the installed PettingZoo has ``register``/``make`` (1.27+)."""
    import pettingzoo

    return callable(getattr(pettingzoo, "register", None)) and callable(getattr(pettingzoo, "make", None))


def _pettingzoo_registry(pettingzoo: Any, env_type: str) -> dict:
    return getattr(pettingzoo, f"{env_type}_registry", None) or {}


def register_envs() -> None:
    """Register the Gymnasium ids and (PettingZoo 1.27+) the PettingZoo entries, once: a re-import
    or ``importlib.reload`` neither warns nor raises."""
    import gymnasium

    if GYMNASIUM_ID not in gymnasium.registry:
        gymnasium.register(
            id=GYMNASIUM_ID,
            entry_point="coop_env.centralized:CoopPushCentralizedEnv",
            vector_entry_point="coop_env.vector:CoopPushVectorEnv",
        )
    if not has_pettingzoo_registry():
        return
    import pettingzoo

    for env_type, entry_point in PETTINGZOO_ENTRY_POINTS.items():
        if PETTINGZOO_ID not in _pettingzoo_registry(pettingzoo, env_type):
            # max_cycles=None: the configuration's own max_cycles (500) holds unless make() is given one
            pettingzoo.register(env_type, PETTINGZOO_ID, entry_point=entry_point)
