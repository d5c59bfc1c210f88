"""The paper's planner as policies on the coop-push environments (layer 2: imports only ``coop_env``).

Public API (imported lazily on first use, so ``import baselines`` stays light):

- policies (:mod:`baselines.policy`): ``make_policy(name, config, num_envs, core)``, ``POLICY_NAMES``,
  ``available_policies``, ``PlannerPolicy``;
- the force coordination (eq. 36-37, :mod:`baselines.coordination`): ``minimax_distribution``,
  ``qp_distribution``, ``minimax_distribution_cvxpy``, ``CoordinationResult``;
- the NN-H-infinity wrench controller (eq. 5-35, :mod:`baselines.hinf`): ``NNHinfController``,
  ``hinf_design``, ``HinfDesign``.

Example::

    from baselines import make_policy, minimax_distribution
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name -> the submodule that defines it (one home each; this module only re-exports)
_EXPORTS = {
    "make_policy": "policy",
    "POLICY_NAMES": "policy",
    "available_policies": "policy",
    "PlannerPolicy": "policy",
    "minimax_distribution": "coordination",
    "qp_distribution": "coordination",
    "minimax_distribution_cvxpy": "coordination",
    "CoordinationResult": "coordination",
    "NNHinfController": "hinf",
    "hinf_design": "hinf",
    "HinfDesign": "hinf",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import the submodule that holds ``name`` on first access (PEP 562) and cache the value."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
