"""Compiled per-step task arithmetic: action mapping, reference evaluation, errors, reward,
termination and observations, fused with the physics (``physics.py``) into one numba call per
control step (each threaded call costs ~0.1 ms to start on this machine, more than the task work).

The kernels take the batched arrays as a few named bundles (namedtuples of arrays and scalars,
built once by the core): :class:`State`, :class:`Friction`, :class:`Geometry`, :class:`Solver`,
:class:`TaskSpec` and the per-call :class:`Outputs`. Each kernel has a serial and a threaded
(``prange``) twin that loop over the same per-environment body.

Written with numba because at B = 1 the ~40 small numpy operations of the same arithmetic cost
about 100 us per step, several times the physics; ``trajectories.evaluate`` and
``tests/numpy_reference.py`` hold the numpy reference these kernels are tested against.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from .friction import GRAVITY, fit_field, uniform_loads
from .jit import borrow
from .layout import (
    ERR_ENTRIES,
    OBS_BASE,
    OBS_SHARED,
    REWARD_POS_SCALE,
    REWARD_THETA_SCALE,
    action_to_force,
    clip_to_cone,
)
from .phase_timers import (
    FORCES,
    PHYSICS,
    POST,
    REFERENCE,
    RESET_DRAWS,
    RESET_FIT,
    RESET_WEIGHTS,
    phase_add,
    phase_start,
)
from .physics import _integrate_env, stick_hull
from .presets import N_NORMAL, N_UNIFORM, draw_friction
from .rng import box_muller, draw_stream
from .trajectories import AMP, C0, C1, FREQ, N_DRAWS, N_SIN, PHASE, T_BLEND, D

PI = math.pi
_ERR0, _N_ERR = ERR_ENTRIES.start, ERR_ENTRIES.stop - ERR_ENTRIES.start  # the entries err_integral integrates
#: threaded kernels from this batch size on (below it starting the pool costs more than it saves)
PARALLEL_MIN_BATCH = 64
#: envs per call of the per-env code in the threaded step and reset kernels (a call that is passed
#: the bundles reference-counts each of their arrays; ``jit.borrow``)
ENV_BLOCK = 16
RESET_BLOCK = 4

#: the batched episode state (B, ...): pose q and world velocity v (X, Y, theta), time, control
#: steps, reference parameters (B, 3, N_PARAMS), last finger forces (B, N, 2) (F_n, F_t), done
State = namedtuple("State", ["q", "v", "t", "steps", "params", "forces", "done"])
#: the memory channels' state and parameters (a configuration with ``memory`` only): the stored values
#: (B, 3) (``err_integral`` as z / tau), control_dt / tau, and the observation index of ``err_integral`` and
#: of ``last_force`` (-1: off; ``layout.obs_layout``). Its own bundle, so the default kernels' arguments are
#: those of a configuration without memory
Memory = namedtuple("Memory", ["values", "rate", "integral_at", "force_at"])
#: the hidden friction of each env: mass, inertia, table mu, true finger mu_f, scales s_F, s_T and the
#: finger-friction/mass scales (B,); cell weights c_k = mu p_k (B, K) (float64 and the float32 copy
#: the solver reads), field coefficients (B, 5), tilt (B, 2), centre of pressure (B, 2), hull (B, 6)
Friction = namedtuple("Friction", ["mass", "inertia", "mu", "mu_f_true", "sF", "sT", "mu_f_scale", "mass_scale",
                                   "cw", "cw32", "coef", "lam", "centre", "stick"])
#: cells (K,) of the body (float64 px, py and float32 rx32, ry32), their radii r and 1/r (0 at the
#: centroid), areas; polygon vertices vx, vy; body radius, largest cell radius; grasp matrix W (3, 2N);
#: per-finger observation rows Lobs (N, 4); the nominal body mass, inertia and finger mu_f
Geometry = namedtuple("Geometry", ["px", "py", "rx32", "ry32", "r", "inv_r", "areas", "vx", "vy", "body_radius",
                                   "cell_radius", "W", "Lobs", "body_mass", "body_inertia", "mu_f"])
#: physics step h, substeps per control step, smoothing l^2, regularisation eps^2, Newton's limits,
#: its warm-start cache (B, layout.WARM_START_DIM), slots named by ``layout.WARM_START``, and the phase
#: counters (None: compiled out; ``phase_timers``)
Solver = namedtuple("Solver", ["h", "n_sub", "l2", "eps2", "max_iter", "tol", "cache", "timers"])
#: action bound and mapping, control period, episode length, termination, reward weights (4,),
#: force normaliser, observation scales (5,)
TaskSpec = namedtuple("TaskSpec", ["f_max", "control_dt", "max_cycles", "use_term", "term_pos", "term_theta",
                                   "weights", "force_scale", "scales"])
#: per-call results: body wrench fb (B, 3), observations (B, N, obs_dim) float32, reward, flags, errors,
#: max normal force (B,), the reference (B, 3) x 3, friction wrench (B, 3), power (B,), cell passes (B,)
Outputs = namedtuple("Outputs", ["fb", "obs", "reward", "terminated", "truncated", "ep", "eth", "maxfn", "qd", "dqd",
                                 "ddqd", "fric", "power", "iters"])
#: per-env Philox keys (B, 2) and block counters (B,)
Streams = namedtuple("Streams", ["keys", "counters"])


@njit(cache=True, error_model="numpy", inline="always")
def _wrap(a):
    return (a + PI) % (2.0 * PI) - PI


@njit(cache=True, error_model="numpy", inline="always")
def _reference_env(params, t, b, qd, dqd, ddqd):
    """``q_d, q_d', q_d''`` of env ``b`` at its time (the family of ``trajectories.evaluate``).
    Sinusoids of zero amplitude are skipped (most tasks use one of three per axis): adding their
    zero terms would change nothing but the sign of a zero velocity (a draw of probability 2^-53)."""
    tb = t[b]
    for ax in range(3):
        p = params[b, ax]
        q = p[C0] + p[C1] * tb
        dq = p[C1]
        ddq = 0.0
        for j in range(N_SIN):
            a, w = p[AMP + j], p[FREQ + j]
            if a == 0.0:
                continue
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
def _forces_env(b, actions, normalized, state, fr, geo, task, out):
    """Finger forces ``(F_in, F_it)`` from the actions, ``F_n`` clipped to [0, F_max] and ``F_t`` to
    the true friction cone ``|F_t| <= mu_f F_n``, and their object-frame wrench ``fb = W f``
    (paper eq. 4 before the rotation to the world frame)."""
    forces, fb, W, mu_f_true = state.forces, out.fb, geo.W, fr.mu_f_true
    f_max, mu_f = task.f_max, geo.mu_f
    N = actions.shape[1]
    fb[b, 0] = 0.0
    fb[b, 1] = 0.0
    fb[b, 2] = 0.0
    for i in range(N):
        fn, ft = action_to_force(actions[b, i, 0], actions[b, i, 1], normalized, f_max, mu_f)
        ft = clip_to_cone(fn, ft, mu_f_true[b])
        forces[b, i, 0] = fn
        forces[b, i, 1] = ft
        for r in range(3):
            fb[b, r] += W[r, 2 * i] * fn + W[r, 2 * i + 1] * ft


@njit(cache=True, error_model="numpy", inline="always")
def _post_env(b, state, geo, task, out, timers):
    """Reference, errors, reward, termination and observations of env ``b`` after its step."""
    q, v, forces, steps = state.q, state.v, state.forces, state.steps
    qd, dqd, ddqd, obs = out.qd, out.dqd, out.ddqd, out.obs
    weights, scales, Lobs = task.weights, task.scales, geo.Lobs
    t0 = phase_start(timers)
    _reference_env(state.params, state.t, b, qd, dqd, ddqd)
    phase_add(timers, b, REFERENCE, t0)
    t0 = phase_start(timers)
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
    if task.use_term and (e > task.term_pos or abs(et) > task.term_theta):
        term = True
    r = (weights[0] * math.exp(-e / REWARD_POS_SCALE) + weights[1] * math.exp(-abs(et) / REWARD_THETA_SCALE)
         - weights[2] * m / task.force_scale)
    if term:
        r -= weights[3]
    out.ep[b] = e
    out.eth[b] = et
    out.maxfn[b] = m
    out.reward[b] = r
    out.terminated[b] = term
    out.truncated[b] = (steps[b] >= task.max_cycles) and not term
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
        for k in range(OBS_BASE - OBS_SHARED):  # contact point and normal of agent i
            o[OBS_SHARED + k] = Lobs[i, k]
        for k in range(N):  # one-hot agent index
            o[OBS_BASE + k] = 1.0 if k == i else 0.0
    phase_add(timers, b, POST, t0)


@njit(cache=True, error_model="numpy")
def _post_envs(lo, hi, ids, state, geo, task, out):
    """:func:`_post_env` for the envs ``ids[lo:hi]`` (bundles borrowed, as in :func:`_step_envs`)."""
    ids, state, geo, task, out = borrow(ids), borrow(state), borrow(geo), borrow(task), borrow(out)
    for j in range(lo, hi):
        _post_env(ids[j], state, geo, task, out, None)


@njit(cache=True, error_model="numpy", inline="always")
def _memory_env(b, advance, mem, state, task, out):
    """The memory channels of env ``b``'s observations (``layout.MEMORY_CHANNELS``), after
    :func:`_post_env`: ``err_integral`` (advanced one control period when ``advance``:
    ``z <- z + dt (e - z / tau)`` on the observed ``pos_err``, ``theta_err``, kept as ``z / tau``) and
    every finger's own ``last_force`` ``(F_n, F_t) / F_scale``."""
    obs, ia, fa = out.obs, mem.integral_at, mem.force_at
    N = obs.shape[1]
    if ia >= 0:
        m, e, rate = mem.values[b], obs[b, 0], mem.rate
        for k in range(_N_ERR):
            if advance:
                m[k] += rate * (e[_ERR0 + k] - m[k])
            for i in range(N):
                obs[b, i, ia + k] = m[k]
    if fa >= 0:
        forces, fs = state.forces, task.force_scale
        for i in range(N):
            obs[b, i, fa] = forces[b, i, 0] / fs
            obs[b, i, fa + 1] = forces[b, i, 1] / fs


@njit(cache=True, error_model="numpy", parallel=True)
def post_parallel(ids, state, geo, task, out):
    """:func:`_post_env` for the envs ``ids`` (threaded over blocks of ``ENV_BLOCK``)."""
    n = ids.shape[0]
    for k in prange((n + ENV_BLOCK - 1) // ENV_BLOCK):
        _post_envs(k * ENV_BLOCK, min(n, (k + 1) * ENV_BLOCK), ids, state, geo, task, out)


@njit(cache=True, error_model="numpy")
def post_serial(ids, state, geo, task, out):
    _post_envs(0, ids.shape[0], ids, state, geo, task, out)


@njit(cache=True, error_model="numpy", inline="always")
def _step_env(b, actions, normalized, state, fr, geo, solver, task, out):
    """One control step of env ``b``: finger forces and their wrench, the physics over the control
    period, time, then reference, reward and observations."""
    timers = solver.timers
    t0 = phase_start(timers)
    _forces_env(b, actions, normalized, state, fr, geo, task, out)
    phase_add(timers, b, FORCES, t0)
    t0 = phase_start(timers)
    _integrate_env(b, state, fr, geo, solver, out)
    phase_add(timers, b, PHYSICS, t0)
    state.t[b] += task.control_dt
    state.steps[b] += 1
    _post_env(b, state, geo, task, out, timers)


@njit(cache=True, error_model="numpy")
def _step_envs(lo, hi, actions, normalized, state, fr, geo, solver, task, out):
    """:func:`_step_env` for the envs ``lo <= b < hi``: one call per block of envs, so the bundles'
    arrays are passed once per block, not once per env, and borrowed (``jit.borrow``)."""
    actions, state, fr, geo, solver = borrow(actions), borrow(state), borrow(fr), borrow(geo), borrow(solver)
    task, out = borrow(task), borrow(out)
    for b in range(lo, hi):
        _step_env(b, actions, normalized, state, fr, geo, solver, task, out)


@njit(cache=True, error_model="numpy", parallel=True)
def step_parallel(actions, normalized, state, fr, geo, solver, task, out):
    """One control step of every env (threaded over blocks of ``ENV_BLOCK`` envs): finger wrench
    (eq. 4), the dynamics of eq. 1 with the distributed friction (``physics``), time, reference,
    reward, observations."""
    B = actions.shape[0]
    for j in prange((B + ENV_BLOCK - 1) // ENV_BLOCK):
        _step_envs(j * ENV_BLOCK, min(B, (j + 1) * ENV_BLOCK), actions, normalized, state, fr, geo, solver, task, out)


@njit(cache=True, error_model="numpy")
def step_serial(actions, normalized, state, fr, geo, solver, task, out):
    _step_envs(0, actions.shape[0], actions, normalized, state, fr, geo, solver, task, out)


# the twins with the memory channels (a configuration with ``memory``): the step and post kernels above plus
# :func:`_memory_env`, so the default configuration runs the kernels above unchanged. Threaded over blocks
# like them: the per-env code must not be inlined into a ``prange`` body (the inlined physics then races)
@njit(cache=True, error_model="numpy")
def _post_memory_envs(lo, hi, ids, state, geo, task, out, mem):
    ids, state, geo, task, out, mem = borrow(ids), borrow(state), borrow(geo), borrow(task), borrow(out), borrow(mem)
    for j in range(lo, hi):
        _post_env(ids[j], state, geo, task, out, None)
        _memory_env(ids[j], False, mem, state, task, out)


@njit(cache=True, error_model="numpy", parallel=True)
def post_memory_parallel(ids, state, geo, task, out, mem):
    n = ids.shape[0]
    for k in prange((n + ENV_BLOCK - 1) // ENV_BLOCK):
        _post_memory_envs(k * ENV_BLOCK, min(n, (k + 1) * ENV_BLOCK), ids, state, geo, task, out, mem)


@njit(cache=True, error_model="numpy")
def post_memory_serial(ids, state, geo, task, out, mem):
    _post_memory_envs(0, ids.shape[0], ids, state, geo, task, out, mem)


@njit(cache=True, error_model="numpy")
def _step_memory_envs(lo, hi, actions, normalized, state, fr, geo, solver, task, out, mem):
    actions, state, fr, geo, solver = borrow(actions), borrow(state), borrow(fr), borrow(geo), borrow(solver)
    task, out, mem = borrow(task), borrow(out), borrow(mem)
    for b in range(lo, hi):
        _step_env(b, actions, normalized, state, fr, geo, solver, task, out)
        _memory_env(b, True, mem, state, task, out)


@njit(cache=True, error_model="numpy", parallel=True)
def step_memory_parallel(actions, normalized, state, fr, geo, solver, task, out, mem):
    B = actions.shape[0]
    for j in prange((B + ENV_BLOCK - 1) // ENV_BLOCK):
        _step_memory_envs(j * ENV_BLOCK, min(B, (j + 1) * ENV_BLOCK), actions, normalized, state, fr, geo, solver,
                          task, out, mem)


@njit(cache=True, error_model="numpy")
def step_memory_serial(actions, normalized, state, fr, geo, solver, task, out, mem):
    _step_memory_envs(0, actions.shape[0], actions, normalized, state, fr, geo, solver, task, out, mem)


@njit(cache=True, error_model="numpy")
def reset_memory(ids, mem):
    """The memory channels of the envs ``ids`` at the start of their episodes: zero."""
    for j in range(ids.shape[0]):
        mem.values[ids[j], :] = 0.0


#: stream layout of one reset: trajectory and friction uniforms, then Box-Muller pairs for the normals
N_U = N_DRAWS + N_UNIFORM
N_BLOCKS = -(-(N_U + 2 * ((N_NORMAL + 1) // 2)) // 4)  # Philox blocks of 4 uniforms


@njit(cache=True, error_model="numpy")
def apply_friction(i, mu_i, sF_i, sT_i, mfs, ms, geo, fr):
    """Env ``i``'s friction from its normalised cell loads ``fr.cw[i]`` (sum 1), replaced by the cell
    weights ``c_k = mu p_k`` (sum ``mu m g``, eq. 1), with mu, the scales and the limit-set hull;
    returns whether every weight is finite and non-negative."""
    m = geo.body_mass * ms
    fr.mass[i], fr.inertia[i], fr.mu[i], fr.mu_f_true[i] = m, geo.body_inertia * ms, mu_i, geo.mu_f * mfs
    fr.sF[i], fr.sT[i], fr.mu_f_scale[i], fr.mass_scale[i] = sF_i, sT_i, mfs, ms
    scale = mu_i * m * GRAVITY
    cw, cw32 = fr.cw, fr.cw32
    ok = True
    for k in range(cw.shape[1]):
        w = cw[i, k] * scale
        if not (w >= 0.0 and math.isfinite(w)):
            ok = False
        cw[i, k] = w
        cw32[i, k] = w
    stick_hull(geo.px, geo.py, geo.r, geo.inv_r, cw[i], fr.sF[i], fr.sT[i], fr.stick[i])
    return ok


@njit(cache=True, error_model="numpy", inline="always")
def _reset_env(j, i, rng, pv, geo, state, fr, solver, u_traj, bad):
    """Start a new episode in env ``i`` (``j``-th of the batch): draw its block of ``N_BLOCKS`` from
    its stream, keep the trajectory uniforms ``u_traj[j]`` (the task samples from them), draw the
    hidden friction under the preset parameters ``pv`` (``presets``) and reset the state."""
    timers = solver.timers
    t0 = phase_start(timers)
    u = np.empty(4 * N_BLOCKS)
    draw_stream(i, rng.keys, rng.counters, N_BLOCKS, u)
    z = np.empty(N_NORMAL)
    box_muller(u[N_U:], z)
    u_traj[j, :] = u[:N_DRAWS]
    phase_add(timers, i, RESET_DRAWS, t0)
    t0 = phase_start(timers)
    polygon = (geo.body_radius, geo.px, geo.py, geo.areas, geo.vx, geo.vy)
    mu_i, sF_i, sT_i, mfs, ms = draw_friction(pv, u[N_DRAWS:N_U], z, polygon, fr.coef[i], fr.lam[i], fr.cw[i],
                                               fr.centre[i])
    phase_add(timers, i, RESET_FIT, t0)
    t0 = phase_start(timers)
    bad[i] = not apply_friction(i, mu_i, sF_i, sT_i, mfs, ms, geo, fr)
    phase_add(timers, i, RESET_WEIGHTS, t0)
    state.v[i, :] = 0.0
    state.t[i] = 0.0
    state.steps[i] = 0
    state.forces[i] = 0.0
    state.done[i] = False
    solver.cache[i, :] = 0.0


@njit(cache=True, error_model="numpy")
def _reset_envs(lo, hi, ids, rng, pv, geo, state, fr, solver, u_traj, bad):
    """:func:`_reset_env` for the ``j``-th reset envs, ``lo <= j < hi`` (bundles borrowed, as in
    :func:`_step_envs`)."""
    ids, rng, pv, geo, state, fr, solver = borrow(ids), borrow(rng), borrow(pv), borrow(geo), borrow(state), \
        borrow(fr), borrow(solver)
    u_traj, bad = borrow(u_traj), borrow(bad)
    for j in range(lo, hi):
        _reset_env(j, ids[j], rng, pv, geo, state, fr, solver, u_traj, bad)


@njit(cache=True, error_model="numpy", parallel=True)
def reset_parallel(ids, rng, pv, geo, state, fr, solver, u_traj, bad):
    """:func:`_reset_env` for every env in ``ids`` (distinct; threaded over blocks of ``RESET_BLOCK``)."""
    n = ids.shape[0]
    for k in prange((n + RESET_BLOCK - 1) // RESET_BLOCK):
        _reset_envs(k * RESET_BLOCK, min(n, (k + 1) * RESET_BLOCK), ids, rng, pv, geo, state, fr, solver, u_traj, bad)


@njit(cache=True, error_model="numpy")
def reset_serial(ids, rng, pv, geo, state, fr, solver, u_traj, bad):
    _reset_envs(0, ids.shape[0], ids, rng, pv, geo, state, fr, solver, u_traj, bad)


@njit(cache=True, error_model="numpy")
def fit_fields(coef, centre, exact, geo, out_coef, out_lam, out_loads):
    """Fields of given coefficients ``coef`` (n, 5) and centres of pressure ``centre`` (n, 2) (the
    centre is never moved): with ``exact[j]`` the coefficients are kept as given, else weakened as
    the presets do until the field is positive. Zero coefficients and centre give uniform pressure.
    Returns the successful attempt per row (-1: no positive field has that centre)."""
    n = coef.shape[0]
    att = np.empty(n, dtype=np.int64)
    for j in range(n):
        if (coef[j, 0] == 0.0 and coef[j, 1] == 0.0 and coef[j, 2] == 0.0 and coef[j, 3] == 0.0
                and coef[j, 4] == 0.0 and centre[j, 0] == 0.0 and centre[j, 1] == 0.0):
            out_coef[j, :] = 0.0
            out_lam[j, :] = 0.0
            uniform_loads(geo.areas, out_loads[j])
            att[j] = 0
        else:
            polygon = (geo.body_radius, geo.px, geo.py, geo.areas, geo.vx, geo.vy)
            att[j] = fit_field(coef[j], centre[j], polygon, out_coef[j], out_lam[j], out_loads[j],
                               1 if exact[j] else 40, False)
    return att


@njit(cache=True, error_model="numpy")
def set_friction(ids, vals, loads, coef, lam, geo, fr, bad):
    """Give envs ``ids`` the friction ``vals`` (n, 7): ``mu, s_F, s_T, mu_f scale, mass scale,
    centre (2)``, with the fitted loads, coefficients and tilts of :func:`fit_fields`."""
    for j in range(ids.shape[0]):
        i = ids[j]
        fr.cw[i, :] = loads[j]
        fr.coef[i, :] = coef[j]
        fr.lam[i, :] = lam[j]
        fr.centre[i, 0], fr.centre[i, 1] = vals[j, 5], vals[j, 6]
        bad[i] = not apply_friction(i, vals[j, 0], vals[j, 1], vals[j, 2], vals[j, 3], vals[j, 4], geo, fr)
