"""Compiled per-step task arithmetic: action mapping, reference evaluation, errors, reward,
termination and observations, fused with the physics (``physics.py``) into one numba call per
control step (each threaded call costs ~0.1 ms to start on this machine, more than the task work).

Written with numba because at B = 1 the ~40 small numpy operations of the same arithmetic cost
about 100 us per step, several times the physics; ``trajectories.evaluate`` and
``CoopPushCore._observations`` hold the numpy reference these kernels are tested against.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .friction import GRAVITY
from .physics import _integrate_env, stick_hull
from .presets import N_NORMAL, N_UNIFORM, draw_friction
from .rng import box_muller, draw_stream
from .trajectories import AMP, C0, C1, FREQ, N_DRAWS, N_SIN, PHASE, T_BLEND, D, sample_trajectory

PI = math.pi
#: threaded kernels from this batch size on (below it starting the pool costs more than it saves)
PARALLEL_MIN_BATCH = 64


@njit(cache=True, error_model="numpy", inline="always")
def _wrap(a):
    return (a + PI) % (2.0 * PI) - PI


@njit(cache=True, error_model="numpy")
def _reference_env(params, t, b, qd, dqd, ddqd):
    tb = t[b]
    for ax in range(3):
        p = params[b, ax]
        q = p[C0] + p[C1] * tb
        dq = p[C1]
        ddq = 0.0
        for j in range(N_SIN):
            a, w = p[AMP + j], p[FREQ + j]
            arg = w * tb + p[PHASE + j]
            sn, cs = math.sin(arg), math.cos(arg)
            q += a * sn
            dq += a * w * cs
            ddq -= a * w * w * sn
        T = p[T_BLEND]
        if T > 0.0:
            u = tb / T
            if u >= 1.0:
                q += p[D]
            elif u > 0.0:
                q += p[D] * (10 * u**3 - 15 * u**4 + 6 * u**5)
                dq += p[D] * (30 * u**2 - 60 * u**3 + 30 * u**4) / T
                ddq += p[D] * (60 * u - 180 * u**2 + 120 * u**3) / (T * T)
        qd[b, ax] = q
        dqd[b, ax] = dq
        ddqd[b, ax] = ddq


@njit(cache=True, error_model="numpy", inline="always")
def _forces_env(b, actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb):
    N = actions.shape[1]
    fb[b, 0] = 0.0
    fb[b, 1] = 0.0
    fb[b, 2] = 0.0
    for i in range(N):
        a0, a1 = actions[b, i, 0], actions[b, i, 1]
        if normalized:
            a0 = min(1.0, max(-1.0, a0))
            a1 = min(1.0, max(-1.0, a1))
            fn = f_max * 0.5 * (a0 + 1.0)
            ft = a1 * mu_f * fn
        else:
            fn = min(f_max, max(0.0, a0))
            ft = a1
        lim = mu_f_true[b] * fn
        ft = min(lim, max(-lim, ft))
        forces[b, i, 0] = fn
        forces[b, i, 1] = ft
        for r in range(3):
            fb[b, r] += W[r, 2 * i] * fn + W[r, 2 * i + 1] * ft


@njit(cache=True, error_model="numpy", inline="always")
def _post_env(b, q, v, forces, params, t, steps, max_cycles, use_term, term_pos, term_theta,
              weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
              maxfn, qd, dqd, ddqd):
    _reference_env(params, t, b, qd, dqd, ddqd)
    N = forces.shape[1]
    ex0 = q[b, 0] - qd[b, 0]
    ey0 = q[b, 1] - qd[b, 1]
    e = math.sqrt(ex0 * ex0 + ey0 * ey0)
    th = q[b, 2]
    et = _wrap(th - qd[b, 2])
    m = 0.0
    for i in range(N):
        if forces[b, i, 0] > m:
            m = forces[b, i, 0]
    finite = True
    for k in range(3):
        if not (math.isfinite(q[b, k]) and math.isfinite(v[b, k])):
            finite = False
    term = not finite
    if use_term and (e > term_pos or abs(et) > term_theta):
        term = True
    r = (weights[0] * math.exp(-e / 0.05) + weights[1] * math.exp(-abs(et) / 0.2)
         - weights[2] * m / force_scale)
    if term:
        r -= weights[3]
    ep[b] = e
    eth[b] = et
    maxfn[b] = m
    reward[b] = r
    terminated[b] = term
    truncated[b] = (steps[b] >= max_cycles) and not term
    # observations (object frame, scaled)
    c, s = math.cos(th), math.sin(th)
    ps, ts, vs, ws, acs = scales[0], scales[1], scales[2], scales[3], scales[4]
    evx0 = v[b, 0] - dqd[b, 0]
    evy0 = v[b, 1] - dqd[b, 1]
    sh0 = (c * ex0 + s * ey0) / ps
    sh1 = (-s * ex0 + c * ey0) / ps
    sh2 = et / ts
    sh3 = (c * evx0 + s * evy0) / vs
    sh4 = (-s * evx0 + c * evy0) / vs
    sh5 = (v[b, 2] - dqd[b, 2]) / ws
    sh6 = (c * dqd[b, 0] + s * dqd[b, 1]) / vs
    sh7 = (-s * dqd[b, 0] + c * dqd[b, 1]) / vs
    sh8 = dqd[b, 2] / ws
    sh9 = (c * ddqd[b, 0] + s * ddqd[b, 1]) / acs
    sh10 = (-s * ddqd[b, 0] + c * ddqd[b, 1]) / acs
    sh11 = ddqd[b, 2] / acs
    for i in range(N):
        o = obs[b, i]
        o[0] = sh0
        o[1] = sh1
        o[2] = sh2
        o[3] = sh3
        o[4] = sh4
        o[5] = sh5
        o[6] = sh6
        o[7] = sh7
        o[8] = sh8
        o[9] = sh9
        o[10] = sh10
        o[11] = sh11
        o[12] = c
        o[13] = s
        for k in range(4):
            o[14 + k] = Lobs[i, k]
        for k in range(N):
            o[18 + k] = 1.0 if k == i else 0.0


@njit(cache=True, error_model="numpy", parallel=True)
def post_parallel(q, v, forces, params, t, steps, max_cycles, use_term, term_pos, term_theta,
                  weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
                  maxfn, qd, dqd, ddqd):
    for b in prange(q.shape[0]):
        _post_env(b, q, v, forces, params, t, steps, max_cycles, use_term, term_pos, term_theta,
                  weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
                  maxfn, qd, dqd, ddqd)


@njit(cache=True, error_model="numpy")
def post_serial(q, v, forces, params, t, steps, max_cycles, use_term, term_pos, term_theta,
                weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
                maxfn, qd, dqd, ddqd):
    for b in range(q.shape[0]):
        _post_env(b, q, v, forces, params, t, steps, max_cycles, use_term, term_pos, term_theta,
                  weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
                  maxfn, qd, dqd, ddqd)


@njit(cache=True, error_model="numpy", parallel=True)
def _post_subset_parallel(ids, q, v, forces, params, t, steps, max_cycles, use_term, term_pos,
                          term_theta, weights, force_scale, scales, Lobs, obs, reward, terminated,
                          truncated, ep, eth, maxfn, qd, dqd, ddqd):
    for j in prange(ids.shape[0]):
        _post_env(ids[j], q, v, forces, params, t, steps, max_cycles, use_term, term_pos,
                  term_theta, weights, force_scale, scales, Lobs, obs, reward, terminated,
                  truncated, ep, eth, maxfn, qd, dqd, ddqd)


@njit(cache=True, error_model="numpy")
def _post_subset_serial(ids, q, v, forces, params, t, steps, max_cycles, use_term, term_pos,
                        term_theta, weights, force_scale, scales, Lobs, obs, reward, terminated,
                        truncated, ep, eth, maxfn, qd, dqd, ddqd):
    for j in range(ids.shape[0]):
        _post_env(ids[j], q, v, forces, params, t, steps, max_cycles, use_term, term_pos,
                  term_theta, weights, force_scale, scales, Lobs, obs, reward, terminated,
                  truncated, ep, eth, maxfn, qd, dqd, ddqd)


def post_subset(ids, *args):
    """``post_*`` restricted to the envs ``ids`` (after a partial reset); threads only for many
    ids (starting the thread pool costs more than a few envs)."""
    (_post_subset_parallel if ids.shape[0] >= 1024 else _post_subset_serial)(ids, *args)


@njit(cache=True, error_model="numpy")
def _step_env(b, actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb, q, v, mass, inertia, rx, ry,
              radius, cw, sF, sT, stick, cache, h, n_sub, l2, eps2, max_iter, tol, fric, power, iters,
              control_dt, params, t, steps, max_cycles, use_term, term_pos, term_theta, weights,
              force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth, maxfn, qd, dqd,
              ddqd):
    _forces_env(b, actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb)
    _integrate_env(b, q, v, fb, mass, inertia, rx, ry, radius, cw, sF, sT, stick, cache, h, n_sub, l2,
                   eps2, max_iter, tol, fric, power, iters)
    t[b] += control_dt
    steps[b] += 1
    _post_env(b, q, v, forces, params, t, steps, max_cycles, use_term, term_pos, term_theta, weights,
              force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth, maxfn, qd, dqd, ddqd)


@njit(cache=True, error_model="numpy", parallel=True)
def step_parallel(actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb, q, v, mass, inertia, rx,
                  ry, radius, cw, sF, sT, stick, cache, h, n_sub, l2, eps2, max_iter, tol, fric, power,
                  iters, control_dt, params, t, steps, max_cycles, use_term, term_pos, term_theta,
                  weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
                  maxfn, qd, dqd, ddqd):
    """One control step of every env: forces (eq. 4), physics, time, reference, reward, obs."""
    for b in prange(q.shape[0]):
        _step_env(b, actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb, q, v, mass, inertia,
                  rx, ry, radius, cw, sF, sT, stick, cache, h, n_sub, l2, eps2, max_iter, tol, fric,
                  power, iters, control_dt, params, t, steps, max_cycles, use_term, term_pos,
                  term_theta, weights, force_scale, scales, Lobs, obs, reward, terminated, truncated,
                  ep, eth, maxfn, qd, dqd, ddqd)


@njit(cache=True, error_model="numpy")
def step_serial(actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb, q, v, mass, inertia, rx,
                ry, radius, cw, sF, sT, stick, cache, h, n_sub, l2, eps2, max_iter, tol, fric, power,
                iters, control_dt, params, t, steps, max_cycles, use_term, term_pos, term_theta,
                weights, force_scale, scales, Lobs, obs, reward, terminated, truncated, ep, eth,
                maxfn, qd, dqd, ddqd):
    for b in range(q.shape[0]):
        _step_env(b, actions, normalized, f_max, mu_f, mu_f_true, W, forces, fb, q, v, mass, inertia,
                  rx, ry, radius, cw, sF, sT, stick, cache, h, n_sub, l2, eps2, max_iter, tol, fric,
                  power, iters, control_dt, params, t, steps, max_cycles, use_term, term_pos,
                  term_theta, weights, force_scale, scales, Lobs, obs, reward, terminated, truncated,
                  ep, eth, maxfn, qd, dqd, ddqd)


#: stream layout of one reset: trajectory and friction uniforms, then Box-Muller pairs for the normals
N_U = N_DRAWS + N_UNIFORM
N_BLOCKS = -(-(N_U + 2 * ((N_NORMAL + 1) // 2)) // 4)  # Philox blocks of 4 uniforms


@njit(cache=True, error_model="numpy")
def _reset_env(i, keys, counters, task, preset, radius, px, py, r, inv_r, areas, vx, vy,
               body_mass, body_inertia, mu_f, q, v, t, steps, params, forces, done, mass, inertia, mu,
               cw, cw32, sF, sT, mu_f_true, coef, lam, cache, stick, bad):
    """Start a new episode in env ``i``: draw its block of ``N_BLOCKS`` from its stream, sample the
    reference (``trajectories``) and the hidden friction (``presets``), reset the state."""
    u = np.empty(4 * N_BLOCKS)
    draw_stream(i, keys, counters, N_BLOCKS, u)
    z = np.empty(N_NORMAL)
    box_muller(u[N_U:], z)
    sample_trajectory(task, u[:N_DRAWS], params[i], q[i])
    mu_i, sF[i], sT[i], mfs, ms = draw_friction(preset, u[N_DRAWS:N_U], z, radius, px, py, areas, vx, vy,
                                               coef[i], lam[i], cw[i])
    m = body_mass * ms
    mass[i], inertia[i], mu[i], mu_f_true[i] = m, body_inertia * ms, mu_i, mu_f * mfs
    scale = mu_i * m * GRAVITY
    ok = True
    for k in range(cw.shape[1]):
        w = cw[i, k] * scale
        if not (w >= 0.0 and math.isfinite(w)):
            ok = False
        cw[i, k] = w
        cw32[i, k] = w
    bad[i] = not ok
    stick_hull(px, py, r, inv_r, cw[i], sF[i], sT[i], stick[i])
    v[i, :] = 0.0
    t[i] = 0.0
    steps[i] = 0
    forces[i] = 0.0
    done[i] = False
    cache[i, :] = 0.0


@njit(cache=True, error_model="numpy", parallel=True)
def reset_parallel(ids, keys, counters, task, preset, radius, px, py, r, inv_r, areas, vx, vy,
                   body_mass, body_inertia, mu_f, q, v, t, steps, params, forces, done, mass, inertia, mu,
                   cw, cw32, sF, sT, mu_f_true, coef, lam, cache, stick, bad):
    """:func:`_reset_env` for every env in ``ids`` (distinct)."""
    for j in prange(ids.shape[0]):
        _reset_env(ids[j], keys, counters, task, preset, radius, px, py, r, inv_r, areas, vx, vy,
                   body_mass, body_inertia, mu_f, q, v, t, steps, params, forces, done, mass, inertia, mu,
                   cw, cw32, sF, sT, mu_f_true, coef, lam, cache, stick, bad)


@njit(cache=True, error_model="numpy")
def reset_serial(ids, keys, counters, task, preset, radius, px, py, r, inv_r, areas, vx, vy,
                 body_mass, body_inertia, mu_f, q, v, t, steps, params, forces, done, mass, inertia, mu,
                 cw, cw32, sF, sT, mu_f_true, coef, lam, cache, stick, bad):
    for j in range(ids.shape[0]):
        _reset_env(ids[j], keys, counters, task, preset, radius, px, py, r, inv_r, areas, vx, vy,
                   body_mass, body_inertia, mu_f, q, v, t, steps, params, forces, done, mass, inertia, mu,
                   cw, cw32, sF, sT, mu_f_true, coef, lam, cache, stick, bad)
