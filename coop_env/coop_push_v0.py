"""Versioned entry point (PettingZoo style): ``from coop_env import coop_push_v0``.

``coop_push_v0.parallel_env(**config)``, ``coop_push_v0.env(**config)`` (AEC) and
``coop_push_v0.raw_env(**config)``; see :class:`coop_env.parallel.CoopPushParallelEnv`.
"""

from .parallel import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
