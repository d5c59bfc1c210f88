"""Batched rigid-body integration with implicit distributed friction (paper eq. 1; docs/design.md).

Per physics step ``h`` and environment, with body-frame twist ``v = (v_x, v_y, w)``, applied
body-frame wrench ``f`` (from the fingers, held over the control period) and
``M = diag(m, m, I)``::

    v* = v + h M^-1 f
    v+ = argmin_v  1/2 |v - v*|^2_{S^-1 M} + h D(v),   D(v) = sum_k c_k sqrt(|v_k|^2 + w^2 l^2 + eps^2)

with ``v_k = v + w x r_k`` the velocity of cell k, ``c_k = mu p_k``, ``S = diag(s_F, s_F, s_T)``
the ``paper`` preset's scales (1 otherwise). This is backward Euler on the friction: its optimality
condition is ``M (v+ - v) = h (f + S F(v+))`` with ``F = -grad D`` the friction wrench. The
minimiser is found by Newton's method with backtracking (a smooth strictly convex problem). For
second-order accuracy the step is the implicit midpoint rule: a backward-Euler solve over h/2 to
the midpoint twist ``u``, then ``v+ = 2u - v``, with the frame frozen at the predicted mid-step
orientation. Hence

- below the friction limit the object stays put: when the half-step lands on the stick branch
  (cell speeds below ``20 eps``) the second half is a backward-Euler step too, and a result in the
  regularised creep range (below ``2 eps``) is set to rest, as exact Coulomb friction gives;
- above it, it slides with the right deceleration (the step is exact for constant sliding);
- friction never adds energy: the work per step is ``h F(u) . u <= 0``.

``l = alpha sqrt(cell area)`` smooths ``v/|v|`` over a cell's extent near a centre of rotation
(quadrature accuracy, see ``friction.py``). Pose is advanced with the trapezoid rule. The kernel is
compiled with numba because the per-cell Newton loop is the simulator's hot spot (numpy would
allocate a (B, K) temporary per operation); the same source serves B = 1 and large batches.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import math
import os
import sys

import numba
import numpy as np
from numba import njit

from .layout import N_PASS_TERMS, WARM_PASS, WARM_TWIST, WARM_VALID
from .phase_timers import CELLS, phase_add, phase_start


def _load_tbb() -> bool:
    """Make ``libtbb.so.12`` loadable for numba's TBB layer; returns whether it is.

    The ``tbb`` wheel installs the library into ``<prefix>/lib``, which the dynamic loader does not
    search for a virtual environment's Python, so numba silently fell back to its workqueue layer
    (docs/performance.md, "Where the fixed cost went"). Loaded by path from the wheel's files, the
    library then satisfies numba's own lookup by name."""
    if not sys.platform.startswith("linux"):
        return False
    name = "libtbb.so.12"
    try:
        ctypes.CDLL(name)
        return True
    except OSError:
        pass
    try:
        files = importlib.metadata.distribution("tbb").files or []
    except importlib.metadata.PackageNotFoundError:
        return False
    for f in files:
        if f.name == name:
            try:
                ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
                return True
            except OSError:
                return False
    return False


if "NUMBA_THREADING_LAYER" not in os.environ and "NUMBA_THREADING_LAYER_PRIORITY" not in os.environ:
    # TBB (a dependency where wheels exist), else numba's workqueue; not OpenMP: numba would share
    # torch's libgomp and its spinning workers slow torch 4x on 2 cores (docs/performance.md)
    _load_tbb()
    numba.config.THREADING_LAYER_PRIORITY = ["tbb", "workqueue", "omp"]

__all__ = ["stick_hull"]

#: relative rounding error of a float32 cell sum (192 terms; ~K^0.5 x 6e-8, with margin)
F32_SUM_REL = 2e-6
#: largest body rotation per physics step, rad (faster spins split the step; criterion (f))
ROT_MAX = 0.05
#: at most this many parts (faster spins than 16 ROT_MAX per step, 400 rad/s at 2 ms, are not split further)
MAX_SPLIT = 16


@njit(cache=True, error_model="numpy", fastmath=False, inline="always")
def _solve3(H00, H01, H02, H11, H12, H22, g0, g1, g2):
    # Cholesky of a symmetric positive-definite 3x3, returns -H^-1 g
    l00 = math.sqrt(H00)
    l10 = H01 / l00
    l20 = H02 / l00
    l11 = math.sqrt(H11 - l10 * l10)
    l21 = (H12 - l20 * l10) / l11
    l22 = math.sqrt(H22 - l20 * l20 - l21 * l21)
    y0 = -g0 / l00
    y1 = (-g1 - l10 * y0) / l11
    y2 = (-g2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return x0, x1, x2


@njit(cache=True, error_model="numpy", fastmath=True)
def _dissipation_terms(x0, x1, x2, rx, ry, c, l2, eps2):
    """``D(x)``, its gradient and Hessian (upper triangle) at twist ``x`` (one pass over cells).

    The cell arrays are float32 and the pass runs in single precision with ``fastmath`` so it
    vectorises: 2.9x faster than float64 here, relative error of the sums ~1e-7 (the solve and
    the state stay float64)."""
    K = rx.shape[0]
    one = np.float32(1.0)
    X0 = np.float32(x0)
    X1 = np.float32(x1)
    X2 = np.float32(x2)
    e = np.float32(eps2 + x2 * x2 * l2)
    zl = np.float32(x2 * l2)
    L2 = np.float32(l2)
    fd = np.float32(0.0)
    g0 = np.float32(0.0)
    g1 = np.float32(0.0)
    g2 = np.float32(0.0)
    H00 = np.float32(0.0)
    H11 = np.float32(0.0)
    H22 = np.float32(0.0)
    H01 = np.float32(0.0)
    H02 = np.float32(0.0)
    H12 = np.float32(0.0)
    for k in range(K):
        ux = X0 - X2 * ry[k]
        uy = X1 + X2 * rx[k]
        a = ux * ux + uy * uy + e
        inv = one / math.sqrt(a)
        ck = c[k]
        fd += ck * (a * inv)
        iphi = ck * inv
        # gradient J^T z / phi, J = [[1, 0, -ry], [0, 1, rx], [0, 0, l]], z = J x
        gt = -ry[k] * ux + rx[k] * uy + zl
        g0 += iphi * ux
        g1 += iphi * uy
        g2 += iphi * gt
        # Hessian J^T (I/phi - z z^T / phi^3) J
        i3 = iphi * inv * inv
        H00 += iphi - i3 * ux * ux
        H11 += iphi - i3 * uy * uy
        H01 -= i3 * ux * uy
        H02 -= iphi * ry[k] + i3 * ux * gt
        H12 += iphi * rx[k] - i3 * uy * gt
        H22 += iphi * (ry[k] * ry[k] + rx[k] * rx[k] + L2) - i3 * gt * gt
    return (np.float64(fd), np.float64(g0), np.float64(g1), np.float64(g2), np.float64(H00),
            np.float64(H01), np.float64(H02), np.float64(H11), np.float64(H12), np.float64(H22))


@njit(cache=True, error_model="numpy", inline="always")
def _objective(x0, x1, x2, sx, sy, sw, mx, mw, h, dt):
    """Objective, gradient and Hessian from the dissipation terms ``dt`` at ``x``."""
    fd, g0, g1, g2, H00, H01, H02, H11, H12, H22 = dt
    f = 0.5 * (mx * ((x0 - sx) ** 2 + (x1 - sy) ** 2) + mw * (x2 - sw) ** 2) + h * fd
    return (f, mx * (x0 - sx) + h * g0, mx * (x1 - sy) + h * g1, mw * (x2 - sw) + h * g2,
            mx + h * H00, h * H01, h * H02, mx + h * H11, h * H12, mw + h * H22)


@njit(cache=True, error_model="numpy", inline="always")
def _implicit_friction(x, dterms, target, mx, mw, cells, h, limits, timers, b):
    """Newton solve of the backward-Euler friction step ``argmin 1/2 |v - v*|^2_M + h D(v)`` from
    the start twist ``x`` whose dissipation terms ``dterms`` are known, with ``target = v*``, the
    metric ``M = diag(mx, mx, mw)`` and ``cells = (r_x, r_y, c_k, l^2, eps^2)`` of ``D``, with Armijo
    backtracking; each trial point costs one pass over the cells. ``limits = (max passes, tol,
    accept_tol)``; ``timers`` (``phase_timers``) counts the cell passes of env ``b``. Returns
    ``(v+, the last evaluated point and its dissipation terms, passes)``."""
    x0, x1, x2 = x
    sx, sy, sw = target
    rx, ry, c, l2, eps2 = cells
    max_iter, tol, accept_tol = limits
    f, g0, g1, g2, H00, H01, H02, H11, H12, H22 = _objective(x0, x1, x2, sx, sy, sw, mx, mw, h,
                                                             dterms)
    it = 0
    prev = -1.0  # decrement of the full Newton step that reached x (-1: none, or damped)
    while it < max_iter:
        d0, d1, d2 = _solve3(H00, H01, H02, H11, H12, H22, g0, g1, g2)
        dec = -(g0 * d0 + g1 * d1 + g2 * d2)  # Newton decrement squared
        if dec <= tol:
            break
        if it > 0 and (dec <= accept_tol or (prev > 0.0 and dec * dec * dec <= tol * prev * prev)):
            # inside the quadratic region: the last Newton step is taken without a further cell
            # pass; its error is O(step^2), and with quadratic convergence observed over the last
            # full step (|e+| ~ |e|^2 / |e-|) the predicted decrement after it is below tol
            return x0 + d0, x1 + d1, x2 + d2, x0, x1, x2, dterms, it
        t = 1.0
        while True:
            y0 = x0 + t * d0
            y1 = x1 + t * d1
            y2 = x2 + t * d2
            t_cells = phase_start(timers)
            ydt = _dissipation_terms(y0, y1, y2, rx, ry, c, l2, eps2)
            phase_add(timers, b, CELLS, t_cells)
            r = _objective(y0, y1, y2, sx, sy, sw, mx, mw, h, ydt)
            it += 1
            # Armijo with the float32 rounding of the two dissipation sums allowed (else the
            # noise of f stalls the search near the solution, where the gradient is still exact)
            noise = F32_SUM_REL * h * (abs(dterms[0]) + abs(ydt[0]))
            if r[0] <= f - 0.25 * t * dec + noise or t < 1e-9 or it >= max_iter:
                break
            t *= 0.5
        prev = dec if t == 1.0 else -1.0
        x0, x1, x2, dterms = y0, y1, y2, ydt
        f, g0, g1, g2, H00, H01, H02, H11, H12, H22 = r
    return x0, x1, x2, x0, x1, x2, dterms, it


@njit(cache=True, error_model="numpy", inline="always")
def _sticks(fx, fy, tz, st):
    """Exact sufficient test that the applied body wrench ``f`` is inside the (scaled) limit
    set: the convex hull of the pure-translation disk ``{(F, c x F) : |F| <= F_lim}`` and the
    pure-rotation wrenches ``+-P``. ``st = (F_lim, c_x, c_y, P_x, P_y, P_t)``."""
    flim, cx, cy, px, py, pt = st[0], st[1], st[2], st[3], st[4], st[5]
    ts = tz - (cx * fy - cy * fx)  # shear the disk flat
    ps = pt - (cx * py - cy * px)
    lam = abs(ts) / ps
    if lam >= 1.0:
        return False
    sg = 1.0 if ts >= 0.0 else -1.0
    dx = (fx - sg * lam * px) / (1.0 - lam)
    dy = (fy - sg * lam * py) / (1.0 - lam)
    return dx * dx + dy * dy <= flim * flim * (1.0 - 1e-9)


@njit(cache=True, error_model="numpy", inline="always")
def _integrate_env(b, state, fr, geo, solver, out):
    """Advance env ``b``'s pose ``state.q[b]`` and world velocity ``state.v[b]`` in place over
    ``solver.n_sub`` physics steps of ``solver.h`` under the body-frame finger wrench ``out.fb[b]``
    (held over the control period), with the friction ``fr`` (cell weights ``c_k = mu p_k`` of eq. 1
    in ``fr.cw32``, the scales ``S``, the limit-set hull ``fr.stick`` for the at-rest test, see
    ``stick_hull``) on the cells of ``geo`` (``geo.cell_radius = max |r_k|``, the speed scale of
    the stick test). Writes the last step's body-frame friction wrench ``out.fric[b]``, the largest
    friction power over the substeps ``out.power[b]`` and the number of passes over the cells
    ``out.iters[b]``. ``solver.cache`` (B, WARM_START_DIM) holds Newton's warm start (flag, twist, cell-pass
    terms: the slots of ``layout.WARM_START``), zeroed when an env is reset."""
    q, v, fb = state.q, state.v, out.fb
    mass, inertia, cw, sF, sT, stick = fr.mass, fr.inertia, fr.cw32, fr.sF, fr.sT, fr.stick
    rx, ry, radius = geo.rx32, geo.ry32, geo.cell_radius
    cache, h, n_sub, l2, eps2 = solver.cache, solver.h, solver.n_sub, solver.l2, solver.eps2
    timers = solver.timers
    max_iter, tol = solver.max_iter, solver.tol
    fric, power, iters = out.fric, out.power, out.iters
    m = mass[b]
    stick_speed = 20.0 * math.sqrt(eps2)
    rest_speed = 2.0 * math.sqrt(eps2)
    accept_tol = 1e4 * tol
    inertia_b = inertia[b]
    mx = m / sF[b]
    mw = inertia_b / sT[b]
    c = cw[b]
    cells = (rx, ry, c, l2, eps2)
    limits = (max_iter, tol, accept_tol)
    pmax = -np.inf
    at_rest_inside = _sticks(fb[b, 0], fb[b, 1], fb[b, 2], stick[b])
    # Newton's start: the last evaluated twist and its cell pass, kept across control steps
    have = cache[b, WARM_VALID] > 0.0
    npass = 0
    c0, c1, c2 = cache[b, WARM_TWIST], cache[b, WARM_TWIST + 1], cache[b, WARM_TWIST + 2]
    p0 = WARM_PASS  # N_PASS_TERMS == 10 terms of _dissipation_terms
    cdt = (cache[b, p0], cache[b, p0 + 1], cache[b, p0 + 2], cache[b, p0 + 3], cache[b, p0 + 4], cache[b, p0 + 5],
           cache[b, p0 + 6], cache[b, p0 + 7], cache[b, p0 + 8], cache[b, p0 + 9])
    sub_left = n_sub
    split_left = 0
    hs = h
    while sub_left > 0:
        if split_left == 0:
            # split a physics step so the body turns at most ROT_MAX per step (fast spin)
            turn = abs(v[b, 2]) * h
            split_left = int(math.ceil(min(turn, MAX_SPLIT * ROT_MAX) / ROT_MAX)) if turn > ROT_MAX else 1
            hs = h / split_left
        split_left -= 1
        if split_left == 0:
            sub_left -= 1
        vwx, vwy, w = v[b, 0], v[b, 1], v[b, 2]
        if at_rest_inside and vwx == 0.0 and vwy == 0.0 and w == 0.0:
            # at rest under a wrench the friction can hold: exact Coulomb answer, no solve
            fric[b, 0] = -fb[b, 0]
            fric[b, 1] = -fb[b, 1]
            fric[b, 2] = -fb[b, 2]
            if pmax < 0.0:
                pmax = 0.0
            continue
        th = q[b, 2] + 0.5 * hs * w  # frozen frame at the predicted mid-step orientation
        ct = math.cos(th)
        st = math.sin(th)
        vx = ct * vwx + st * vwy
        vy = -st * vwx + ct * vwy
        hh = 0.5 * hs
        sx = vx + hh * fb[b, 0] / m
        sy = vy + hh * fb[b, 1] / m
        sw = w + hh * fb[b, 2] / inertia_b
        # implicit midpoint: backward Euler over h/2 to the midpoint u, then extrapolate.
        # Newton starts from the previous substep's midpoint, whose cell pass is cached.
        if not have:
            c0, c1, c2 = vx, vy, w
            t_cells = phase_start(timers)
            cdt = _dissipation_terms(c0, c1, c2, rx, ry, c, l2, eps2)
            phase_add(timers, b, CELLS, t_cells)
            npass += 1
        u0, u1, u2, c0, c1, c2, cdt, it = _implicit_friction((c0, c1, c2), cdt, (sx, sy, sw), mx, mw, cells, hh,
                                                             limits, timers, b)
        have = True
        fx = m * (u0 - sx) / hh
        fy = m * (u1 - sy) / hh
        tz = inertia_b * (u2 - sw) / hh
        p = fx * u0 + fy * u1 + tz * u2
        if abs(u0) + abs(u1) + abs(u2) * radius < stick_speed:
            # stuck at the midpoint: stay on the stick branch (no extrapolated reversal)
            x0, x1, x2, c0, c1, c2, cdt, it2 = _implicit_friction(
                (c0, c1, c2), cdt, (u0 + hh * fb[b, 0] / m, u1 + hh * fb[b, 1] / m, u2 + hh * fb[b, 2] / inertia_b),
                mx, mw, cells, hh, limits, timers, b)
            it += it2
            if abs(x0) + abs(x1) + abs(x2) * radius < rest_speed:
                # regularised creep below the limit: the exact Coulomb solution is rest
                x0 = 0.0
                x1 = 0.0
                x2 = 0.0
        else:
            x0 = 2.0 * u0 - vx
            x1 = 2.0 * u1 - vy
            x2 = 2.0 * u2 - w
        npass += it
        if p > pmax:
            pmax = p
        nwx = ct * x0 - st * x1
        nwy = st * x0 + ct * x1
        q[b, 0] += 0.5 * hs * (vwx + nwx)
        q[b, 1] += 0.5 * hs * (vwy + nwy)
        q[b, 2] += 0.5 * hs * (w + x2)
        v[b, 0] = nwx
        v[b, 1] = nwy
        v[b, 2] = x2
        fric[b, 0] = fx
        fric[b, 1] = fy
        fric[b, 2] = tz
    power[b] = pmax
    iters[b] = npass
    if have:
        cache[b, WARM_VALID] = 1.0
        cache[b, WARM_TWIST] = c0
        cache[b, WARM_TWIST + 1] = c1
        cache[b, WARM_TWIST + 2] = c2
        for j in range(N_PASS_TERMS):
            cache[b, WARM_PASS + j] = cdt[j]


@njit(cache=True, error_model="numpy", fastmath=True)
def stick_hull(rx, ry, r, inv_r, cw, sF, sT, out):
    """``out = (F_lim, c_x, c_y, P_x, P_y, P_t)`` of one env's scaled limit set ``S LS`` for the
    at-rest test (``_sticks``), from its cell weights ``cw`` (K,) at cells ``rx, ry`` with radii
    ``r`` and ``inv_r = 1/r`` (0 at the centroid): ``F_lim = sum c_k``, ``c`` the centre of
    pressure, ``P`` the friction wrench of pure rotation about the centroid
    (``sum c_k (-z x r_k / |r_k|, |r_k|)``)."""
    flim = cx = cy = px = py = pt = 0.0
    for k in range(rx.shape[0]):
        c = cw[k]
        flim += c
        cx += c * rx[k]
        cy += c * ry[k]
        pt += c * r[k]
        px -= c * ry[k] * inv_r[k]
        py += c * rx[k] * inv_r[k]
    ratio = sT / sF
    out[0] = sF * flim
    out[1] = cx / flim * ratio
    out[2] = cy / flim * ratio
    out[3] = sF * px
    out[4] = sF * py
    out[5] = sT * pt
