"""Learned wrench + minimax LP: the centralized policy outputs the generalized force, the paper's
coordination splits it among the fingers.

The planner of Section III has two levels: a wrench controller that outputs the generalized force
``u_bar = (F_OX, F_OY, T_O)`` (eq. 26-29) and the minimax coordination (eq. 36-37) that turns it into
finger forces with the least largest normal force. Here PPO learns the first level only:

- ``action="wrench"``: the centralized policy (``mode="centralized"``) outputs ``a`` in ``[-1, 1]^3``,
  the **object-frame** wrench ``u_body = a * u_ref`` with ``u_ref = (m a_ref, m a_ref, m a_ref r_g)``,
  ``a_ref = g`` (:data:`WRENCH_ACCEL`) and ``r_g = sqrt(I / m)`` the radius of gyration (nominal mass
  and inertia of ``config.body``; 17 N and 0.8 N m on the default body, so the action spans a friction
  force up to ``mu m g`` with ``mu = 1`` and the matching torque). The object frame matches the
  observations (body-frame errors), so the policy need not learn the rotation ``R(theta)``.
- ``action="wrench"`` with ``residual``: ``u_body = R(theta)^T u_planner + residual_scale * a * u_ref``,
  a learned correction of the planner's NN-H-infinity wrench (eq. 27, :mod:`baselines.hinf`; its
  adaptation, eq. 28, runs as in the planner, frozen where the wrench is unreachable).

The wrench then goes through :func:`baselines.coordination.minimax_distribution` with the body-frame
grasp matrix ``W`` (``G(theta) F = R(theta) W F = u_world`` is ``W F = u_body``), nominal ``mu_f``
and ``f_max``: the finger forces are the least-max-normal-force split of that wrench, so the learned
part cannot spend force on internal squeezing. An unreachable wrench gets the closest reachable one
(see the solver). The forces reach the core as the planner's do, through the inverse action map
(:func:`coop_env.layout.forces_to_actions`), which the core inverts exactly (``core.forces`` after
the step equals the LP forces to rounding; the same as ``core.step_forces``).

Entry points: :class:`WrenchMap` (wrench actions -> finger forces / env actions, usable on its own)
and :class:`WrenchVecEnv` (the SB3 VecEnv, a :class:`train.learners.sb3.vec_env.CoopPushVecEnv` whose
slot action is the wrench); a trained run acts through the same map
(:class:`train.learners.sb3.trained.WrenchTrainedPolicy`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.coordination import minimax_distribution
from baselines.policy import make_policy
from coop_env import CoopPushCore, EnvConfig, make_config
from coop_env.layout import forces_to_actions
from train.config.settings import DEFAULT_RESIDUAL_SCALE
from train.learners.sb3.layout import WRENCH_DIM
from train.learners.sb3.vec_env import CoopPushVecEnv

#: reference acceleration a_ref (m/s^2) of the wrench scale u_ref = m a_ref (standard gravity)
WRENCH_ACCEL = 9.81

__all__ = ["WRENCH_ACCEL", "wrench_scale", "check_wrench_config", "WrenchMap", "WrenchVecEnv"]


def wrench_scale(config: EnvConfig) -> np.ndarray:
    """``u_ref = (m a_ref, m a_ref, m a_ref r_g)`` (N, N, N m), ``r_g = sqrt(I / m)``: the wrench of
    a unit action (nominal body of ``config``)."""
    m, inertia = float(config.body.mass), float(config.body.inertia)
    f = m * WRENCH_ACCEL
    return np.array([f, f, f * np.sqrt(inertia / m)])


def check_wrench_config(config: EnvConfig | dict | None) -> EnvConfig:
    """The env config of a wrench method (``None``: the defaults; a dict: keywords), which must
    have ``action_mode="normalized"`` (``ValueError`` otherwise)."""
    if config is None:
        config = make_config()
    elif isinstance(config, dict):
        config = make_config(**config)
    if config.action_mode != "normalized":
        raise ValueError(f"action='wrench' needs action_mode='normalized' (allowed: 'normalized'; the "
                         f"policy outputs a wrench, the LP forces are mapped to normalized actions), "
                         f"got action_mode={config.action_mode!r}")
    return config


class WrenchMap:
    """Wrench actions ``a`` (B, 3) in ``[-1, 1]`` -> finger forces (B, N, 2) by the minimax LP (eq. 37).

    Arguments: ``config`` (``action_mode`` must be ``"normalized"``), ``num_envs`` (B), ``residual``
    (add the planner's wrench), ``residual_scale`` (scale of the learned part in residual mode),
    ``planner`` (a :class:`baselines.policy.PlannerPolicy` for B envs; default the ``baseline``
    planner when ``residual``), ``core`` (given to the default planner). After each call
    ``last_wrench`` (body frame, B x 3) and ``last_result`` (the solver's result) hold the decision.
    """

    def __init__(self, config: EnvConfig | dict | None, num_envs: int, residual: bool = False,
                 residual_scale: float = DEFAULT_RESIDUAL_SCALE, planner: Any = None,
                 core: CoopPushCore | None = None):
        self.cfg = cfg = check_wrench_config(config)
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        if not (isinstance(residual_scale, (int, float)) and residual_scale > 0):
            raise ValueError(f"residual_scale must be a positive number, got {residual_scale!r}")
        self.num_envs = int(num_envs)
        self.residual = bool(residual)
        self.residual_scale = float(residual_scale)
        self.scale = wrench_scale(cfg)
        self.W = np.ascontiguousarray(cfg.grasp.W, dtype=float)
        self.mu_f, self.f_max = float(cfg.mu_f), cfg.f_max
        self.planner = planner
        if self.residual and self.planner is None:
            self.planner = make_policy("baseline", cfg, self.num_envs, core=core)
        self.last_wrench = np.zeros((self.num_envs, WRENCH_DIM))
        self.last_result: Any = None

    def reset(self, env_ids: Any = None) -> None:
        """New episodes for ``env_ids`` (the planner's adaptation restarts)."""
        if self.planner is not None:
            self.planner.reset(env_ids)

    def body_wrench(self, actions: np.ndarray, state: np.ndarray) -> np.ndarray:
        """The object-frame wrench (B, 3) of ``actions`` (B, 3) at ``state()`` (B, 16 + 2N)."""
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs, WRENCH_DIM), -1.0, 1.0)
        if not self.residual:
            return a * self.scale
        s = np.asarray(state, dtype=float)
        up = self.planner.wrench(s)  # world frame, eq. 27
        c, sn = np.cos(s[:, 2]), np.sin(s[:, 2])
        ub = np.stack([c * up[:, 0] + sn * up[:, 1], -sn * up[:, 0] + c * up[:, 1], up[:, 2]], axis=1)
        return ub + self.residual_scale * a * self.scale

    def forces(self, actions: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Finger forces (B, N, 2) ``(F_n, F_t)``: the minimax split (eq. 37) of the wrench."""
        u = self.body_wrench(actions, state)
        finite = np.all(np.isfinite(u), axis=1)
        if not finite.all():  # a diverged planner state: push with zero force (the episode ends)
            u = np.where(finite[:, None], u, 0.0)
        res = minimax_distribution(self.W, u, self.mu_f, self.f_max)
        if self.residual:
            p = self.planner
            reachable = np.asarray(res.reachable, dtype=bool) & finite
            p.controller.adapt(p.dt, active=reachable if p.anti_windup else None)
        self.last_wrench, self.last_result = u, res
        return np.where(finite[:, None, None], np.asarray(res.forces, dtype=float), 0.0)

    def actions(self, actions: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Normalized env actions (B, N, 2) whose forces are :meth:`forces`."""
        return forces_to_actions(self.forces(actions, state), self.cfg)


class WrenchVecEnv(CoopPushVecEnv):
    """:class:`train.learners.sb3.vec_env.CoopPushVecEnv` in centralized mode whose action (3,) is
    the wrench of :class:`WrenchMap` (same constructor; ``mode`` must be ``"centralized"``)."""

    action = "wrench"

    def __init__(self, num_envs: int = 1, config: EnvConfig | None = None, mode: str = "centralized",
                 residual: bool = False, residual_scale: float = DEFAULT_RESIDUAL_SCALE,
                 seed: int | None = None, fixed_seed: bool = False, baseline_policy: Any = None,
                 stagger: bool = False, critic_state: str = "forces", excess_weight: float = 0.0,
                 **kwargs: Any):
        if config is not None and kwargs:
            raise ValueError(f"give either config or configuration keywords, not both (got {sorted(kwargs)})")
        cfg = check_wrench_config(config if config is not None else make_config(**kwargs))
        super().__init__(num_envs, config=cfg, mode=mode, residual=residual,
                         residual_scale=residual_scale, seed=seed, fixed_seed=fixed_seed,
                         baseline_policy=baseline_policy, stagger=stagger, critic_state=critic_state,
                         excess_weight=excess_weight)
        self.wrench_map = WrenchMap(cfg, self.n_sim_envs, residual, residual_scale,
                                    planner=self.base_policy)

    def applied_actions(self, actions: np.ndarray) -> np.ndarray:
        """Core actions (M, N, 2) of the wrench actions (M, 3) (the minimax split, eq. 37)."""
        return self.wrench_map.actions(np.asarray(actions, dtype=float), self.core.state())
