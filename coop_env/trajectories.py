"""Reference trajectories with analytic ``q_d``, ``q_d'``, ``q_d''`` (paper eq. 43 and more).

Every task is one parametric family, per axis (X, Y, theta)::

    q(t) = c0 + c1 t + sum_j A_j sin(w_j t + phi_j) + D s(min(t / T, 1))

with ``s`` the quintic minimum-jerk blend ``10 u^3 - 15 u^4 + 6 u^5``. Parameters are arrays
``(B, 3, P)`` so the batched simulator evaluates every environment at once.
"""

from __future__ import annotations

import numpy as np
from numba import njit

N_SIN = 3
#: parameter layout along the last axis
C0, C1, D, T_BLEND = 0, 1, 2, 3
AMP, FREQ, PHASE = 4, 4 + N_SIN, 4 + 2 * N_SIN
N_PARAMS = 4 + 3 * N_SIN
N_DRAWS = 6 + 9 * N_SIN  # uniforms drawn per episode

TASKS = ("paper", "circle", "figure8", "line", "random", "hold")

__all__ = ["TASKS", "N_PARAMS", "N_DRAWS", "sample_trajectory", "sample_trajectories", "evaluate"]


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


@njit(cache=True, error_model="numpy")
def sample_trajectory(task: int, u: np.ndarray, p: np.ndarray, q0: np.ndarray) -> None:
    """One episode's parameters ``p`` (3, N_PARAMS) and start pose ``q0`` (3,), written in full,
    from uniforms ``u`` (N_DRAWS,) in [0, 1); ``task`` indexes ``TASKS``.

    - ``paper``: X = sin t, Y = cos t, theta = 0.5 sin t; start (1, 0.5, 0.2) (Section IV).
    - ``circle``: radius 0.15-0.3 m, period 8-16 s, random centre, phase and direction; theta
      turns with the tangent times a random gain in [-0.5, 0.5].
    - ``figure8``: lemniscate-like X = a sin wt, Y = b sin 2wt; theta = 0.3 sin wt.
    - ``line``: constant speed 0.03-0.1 m/s in a random direction, slow constant spin.
    - ``random``: three random sinusoids per axis (smooth, bounded speed).
    - ``hold``: a minimum-jerk move to a random pose 0.1-0.3 m away within 2-4 s, then hold.

    Except for ``paper``, the start pose is the reference's initial pose plus a small offset
    (up to 2 cm, 0.05 rad). Columns: ``u[0:3]`` pose, ``u[3:6]`` offset, ``u[6:]`` task.
    """
    p[:] = 0.0
    if task == 0:  # paper
        p[0, AMP], p[0, FREQ], p[0, PHASE] = 1.0, 1.0, 0.0
        p[1, AMP], p[1, FREQ], p[1, PHASE] = 1.0, 1.0, np.pi / 2
        p[2, AMP], p[2, FREQ], p[2, PHASE] = 0.5, 1.0, 0.0
        q0[0], q0[1], q0[2] = 1.0, 0.5, 0.2
        return
    p[0, C0] = -0.2 + 0.4 * u[0]
    p[1, C0] = -0.2 + 0.4 * u[1]
    p[2, C0] = -np.pi + 2 * np.pi * u[2]
    if task == 1:  # circle
        r = 0.15 + 0.15 * u[6]
        w = 2 * np.pi / (8.0 + 8.0 * u[7]) * (1.0 if u[8] < 0.5 else -1.0)
        ph = 2 * np.pi * u[9]
        p[0, AMP], p[0, FREQ], p[0, PHASE] = r, w, ph + np.pi / 2
        p[1, AMP], p[1, FREQ], p[1, PHASE] = r, w, ph
        p[2, C1] = w * (-0.5 + u[10])
    elif task == 2:  # figure8
        a, b = 0.15 + 0.15 * u[6], 0.08 + 0.07 * u[7]
        w = 2 * np.pi / (10.0 + 6.0 * u[8])
        p[0, AMP], p[0, FREQ] = a, w
        p[1, AMP], p[1, FREQ] = b, 2 * w
        p[2, AMP], p[2, FREQ] = 0.3, w
    elif task == 3:  # line
        speed, ang = 0.03 + 0.07 * u[6], 2 * np.pi * u[7]
        p[0, C1], p[1, C1] = speed * np.cos(ang), speed * np.sin(ang)
        p[2, C1] = -0.1 + 0.2 * u[8]
    elif task == 4:  # random
        i = 6
        for axis in range(3):
            scale = 0.3 if axis == 2 else 0.1
            for j in range(N_SIN):
                p[axis, AMP + j] = (0.3 + 0.7 * u[i]) * scale / (1 + j)
                p[axis, FREQ + j] = 0.2 + 1.0 * u[i + 1]
                p[axis, PHASE + j] = 2 * np.pi * u[i + 2]
                i += 3
    else:  # hold
        dist, ang = 0.1 + 0.2 * u[6], 2 * np.pi * u[7]
        p[0, D], p[1, D] = dist * np.cos(ang), dist * np.sin(ang)
        p[2, D] = -0.5 + u[8]
        T = 2.0 + 2.0 * u[9]
        p[0, T_BLEND], p[1, T_BLEND], p[2, T_BLEND] = T, T, T
    for ax in range(3):  # the blend is 0 at t = 0
        q = p[ax, C0]
        for j in range(N_SIN):
            q += p[ax, AMP + j] * np.sin(p[ax, PHASE + j])
        q0[ax] = q
    q0[0] += -0.02 + 0.04 * u[3]
    q0[1] += -0.02 + 0.04 * u[4]
    q0[2] += -0.05 + 0.1 * u[5]


def sample_trajectories(task: str, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_trajectory` for rows of ``u`` (n, N_DRAWS): parameters (n, 3, N_PARAMS)
    and start poses (n, 3)."""
    if task not in TASKS:
        raise ValueError(f"task must be one of {TASKS}, got {task!r}")
    u = np.ascontiguousarray(u, dtype=float)
    p, q0 = np.empty((u.shape[0], 3, N_PARAMS)), np.empty((u.shape[0], 3))
    for i in range(u.shape[0]):
        sample_trajectory(TASKS.index(task), u[i], p[i], q0[i])
    return p, q0
