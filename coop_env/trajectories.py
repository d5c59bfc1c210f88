"""Reference trajectories with analytic ``q_d``, ``q_d'``, ``q_d''`` (paper eq. 43 and more).

Every task is one parametric family, per axis (X, Y, theta)::

    q(t) = c0 + c1 t + sum_j A_j sin(w_j t + phi_j) + D s(min(t / T, 1))

with ``s`` the quintic minimum-jerk blend ``10 u^3 - 15 u^4 + 6 u^5``. Parameters are arrays
``(B, 3, P)`` so the batched simulator evaluates every environment at once.
"""

from __future__ import annotations

import numpy as np

N_SIN = 3
#: parameter layout along the last axis
C0, C1, D, T_BLEND = 0, 1, 2, 3
AMP, FREQ, PHASE = 4, 4 + N_SIN, 4 + 2 * N_SIN
N_PARAMS = 4 + 3 * N_SIN
N_DRAWS = 6 + 9 * N_SIN  # uniforms drawn per episode

TASKS = ("paper", "circle", "figure8", "line", "random", "hold")

__all__ = ["TASKS", "N_PARAMS", "N_DRAWS", "sample_trajectories", "evaluate"]


def evaluate(params: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(q_d, q_d', q_d'')`` each (B, 3) at times ``t`` (B,) for ``params`` (B, 3, N_PARAMS)."""
    t = np.asarray(t, float)[:, None]
    amp, w, ph = params[..., AMP:FREQ], params[..., FREQ:PHASE], params[..., PHASE:]
    arg = w * t[..., None] + ph
    sn, cs = np.sin(arg), np.cos(arg)
    q = params[..., C0] + params[..., C1] * t + (amp * sn).sum(-1)
    dq = params[..., C1] + (amp * w * cs).sum(-1)
    ddq = -(amp * w * w * sn).sum(-1)
    T = params[..., T_BLEND]
    has = T > 0
    u = np.clip(np.where(has, t / np.where(has, T, 1.0), 0.0), 0.0, 1.0)
    inside = has & (u < 1.0)
    Tsafe = np.where(has, T, 1.0)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = np.where(inside, (30 * u**2 - 60 * u**3 + 30 * u**4) / Tsafe, 0.0)
    dds = np.where(inside, (60 * u - 180 * u**2 + 120 * u**3) / Tsafe**2, 0.0)
    Dl = params[..., D]
    return q + Dl * np.where(has, s, 0.0), dq + Dl * ds, ddq + Dl * dds


def sample_trajectories(task: str, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised draw: parameters (n, 3, N_PARAMS) and start poses (n, 3) from uniforms
    ``u`` (n, N_DRAWS) in [0, 1).

    - ``paper``: X = sin t, Y = cos t, theta = 0.5 sin t; start (1, 0.5, 0.2) (Section IV).
    - ``circle``: radius 0.15-0.3 m, period 8-16 s, random centre, phase and direction; theta
      turns with the tangent times a random gain in [-0.5, 0.5].
    - ``figure8``: lemniscate-like X = a sin wt, Y = b sin 2wt; theta = 0.3 sin wt.
    - ``line``: constant speed 0.03-0.1 m/s in a random direction, slow constant spin.
    - ``random``: three random sinusoids per axis (smooth, bounded speed).
    - ``hold``: a minimum-jerk move to a random pose 0.1-0.3 m away within 2-4 s, then hold.

    Except for ``paper``, the start pose is the reference's initial pose plus a small offset
    (up to 2 cm, 0.05 rad). Columns: ``u[:, 0:3]`` pose, ``u[:, 3:6]`` offset, ``u[:, 6:]`` task.
    """
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    u = np.asarray(u, dtype=float)
    n = u.shape[0]
    p = np.zeros((n, 3, N_PARAMS))

    def U(i: int, lo: float, hi: float) -> np.ndarray:
        return lo + (hi - lo) * u[:, i]

    def sin_term(axis: int, j: int, amp, w, phase) -> None:
        p[:, axis, AMP + j], p[:, axis, FREQ + j], p[:, axis, PHASE + j] = amp, w, phase

    if task == "paper":
        sin_term(0, 0, 1.0, 1.0, 0.0)
        sin_term(1, 0, 1.0, 1.0, np.pi / 2)
        sin_term(2, 0, 0.5, 1.0, 0.0)
        return p, np.tile([1.0, 0.5, 0.2], (n, 1))
    p[:, 0, C0], p[:, 1, C0], p[:, 2, C0] = U(0, -0.2, 0.2), U(1, -0.2, 0.2), U(2, -np.pi, np.pi)
    if task == "circle":
        r = U(6, 0.15, 0.3)
        w = 2 * np.pi / U(7, 8.0, 16.0) * np.where(u[:, 8] < 0.5, 1.0, -1.0)
        ph = U(9, 0, 2 * np.pi)
        sin_term(0, 0, r, w, ph + np.pi / 2)
        sin_term(1, 0, r, w, ph)
        p[:, 2, C1] = w * U(10, -0.5, 0.5)
    elif task == "figure8":
        a, b = U(6, 0.15, 0.3), U(7, 0.08, 0.15)
        w = 2 * np.pi / U(8, 10.0, 16.0)
        sin_term(0, 0, a, w, 0.0)
        sin_term(1, 0, b, 2 * w, 0.0)
        sin_term(2, 0, 0.3, w, 0.0)
    elif task == "line":
        speed, ang = U(6, 0.03, 0.1), U(7, 0, 2 * np.pi)
        p[:, 0, C1], p[:, 1, C1] = speed * np.cos(ang), speed * np.sin(ang)
        p[:, 2, C1] = U(8, -0.1, 0.1)
    elif task == "random":
        i = 6
        for axis, scale in ((0, 0.1), (1, 0.1), (2, 0.3)):
            for j in range(N_SIN):
                sin_term(axis, j, U(i, 0.3, 1.0) * scale / (1 + j), U(i + 1, 0.2, 1.2),
                         U(i + 2, 0, 2 * np.pi))
                i += 3
    elif task == "hold":
        dist, ang = U(6, 0.1, 0.3), U(7, 0, 2 * np.pi)
        p[:, 0, D], p[:, 1, D] = dist * np.cos(ang), dist * np.sin(ang)
        p[:, 2, D] = U(8, -0.5, 0.5)
        p[:, :, T_BLEND] = U(9, 2.0, 4.0)[:, None]
    q0 = p[..., C0] + (p[..., AMP:FREQ] * np.sin(p[..., PHASE:])).sum(-1)  # blend is 0 at t=0
    off = np.stack([U(3, -0.02, 0.02), U(4, -0.02, 0.02), U(5, -0.05, 0.05)], axis=1)
    return p, q0 + off
