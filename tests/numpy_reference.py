"""numpy reference of the compiled post-step (``task_kernels._post_env`` and ``_memory_env``): the
errors, reward, termination, truncation and observations of a core's current state, written from
the formulas of the README and ``coop_env.layout``, for the tests to compare the kernels against."""

from __future__ import annotations

from typing import Any

import numpy as np

from coop_env import CoopPushCore, wrap_angle
from coop_env.layout import (
    ACC_SCALE,
    OBS_SHARED,
    OMEGA_SCALE,
    POS_SCALE,
    REWARD_POS_SCALE,
    REWARD_THETA_SCALE,
    THETA_SCALE,
    VEL_SCALE,
)


def post_step(core: CoopPushCore) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """``obs, reward, terminated, truncated, info`` of ``core``'s current state, as ``core.step``
    returns them (the memory channels as stored: the integral is not advanced)."""
    cfg = core.cfg
    qd, dqd, ddqd = core.reference()
    ep = np.hypot(core.q[:, 0] - qd[:, 0], core.q[:, 1] - qd[:, 1])
    eth = wrap_angle(core.q[:, 2] - qd[:, 2])
    fn = core.forces[..., 0]
    max_fn = fn.max(axis=1)
    w = cfg.reward_weights
    terminated = np.zeros(core.num_envs, dtype=bool)
    if cfg.termination is not None:
        terminated = (ep > cfg.termination["pos"]) | (np.abs(eth) > cfg.termination["theta"])
    terminated |= ~np.all(np.isfinite(core.q), axis=1) | ~np.all(np.isfinite(core.v), axis=1)
    reward = (w["pos"] * np.exp(-ep / REWARD_POS_SCALE) + w["theta"] * np.exp(-np.abs(eth) / REWARD_THETA_SCALE)
              - w["force"] * max_fn / cfg.force_scale - w["termination"] * terminated)
    truncated = (core.steps >= cfg.max_cycles) & ~terminated
    info = {"pos_err": ep, "theta_err": eth, "max_normal": max_fn, "normal_forces": fn.copy(),
            "tangential_forces": core.forces[..., 1].copy(), "friction_power": core.friction_power.copy(),
            "time": core.t.copy()}
    return observations(core, qd, dqd, ddqd), reward, terminated, truncated, info


def observations(core: CoopPushCore, qd: np.ndarray, dqd: np.ndarray, ddqd: np.ndarray) -> np.ndarray:
    """Per-agent observations (B, N, obs_dim), object frame, scaled to order 1, laid out as
    ``core.obs_layout``, for the reference ``qd, dqd, ddqd`` (B, 3) at the current time."""
    B, N = core.num_envs, core.n_fingers
    th = core.q[:, 2]
    c, s = np.cos(th), np.sin(th)

    def to_body(x, y):
        return c * x + s * y, -s * x + c * y

    ex, ey = to_body(core.q[:, 0] - qd[:, 0], core.q[:, 1] - qd[:, 1])
    evx, evy = to_body(core.v[:, 0] - dqd[:, 0], core.v[:, 1] - dqd[:, 1])
    vdx, vdy = to_body(dqd[:, 0], dqd[:, 1])
    adx, ady = to_body(ddqd[:, 0], ddqd[:, 1])
    shared = np.stack([
        ex / POS_SCALE, ey / POS_SCALE, wrap_angle(th - qd[:, 2]) / THETA_SCALE,
        evx / VEL_SCALE, evy / VEL_SCALE, (core.v[:, 2] - dqd[:, 2]) / OMEGA_SCALE,
        vdx / VEL_SCALE, vdy / VEL_SCALE, dqd[:, 2] / OMEGA_SCALE,
        adx / ACC_SCALE, ady / ACC_SCALE, ddqd[:, 2] / ACC_SCALE, c, s,
    ], axis=1)  # (B, OBS_SHARED): pos_err ... heading
    L = core.obs_layout
    obs = np.empty((B, N, core.obs_dim), dtype=np.float32)
    obs[:, :, :OBS_SHARED] = shared[:, None, :]
    obs[:, :, L.contact] = core.grasp.points / POS_SCALE
    obs[:, :, L.normal] = core.grasp.normals
    obs[:, :, L.agent_id] = np.eye(N)
    if "err_integral" in core.memory_channels:
        obs[:, :, L.err_integral] = core.memory[:, None, :]
    if "last_force" in core.memory_channels:
        obs[:, :, L.last_force] = core.forces / core.cfg.force_scale
    return obs
