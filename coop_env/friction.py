"""Support friction from a pressure distribution over quadrature cells (paper eq. 1; docs/design.md, "Model").

``F = -mu sum_k p_k v_k/|v_k|``, ``T = -mu sum_k p_k (r_k x v_k)/|v_k|`` with ``v_k = v + w x r_k``
at cell centres ``r_k`` and weights ``p_k`` (sum = m g). Cells come from a fan triangulation of the
convex polygon about its centroid, each triangle split into ``n^2`` similar sub-triangles
(midpoint rule). A pressure *field* is a continuous function, so a fine reference quadrature can
evaluate the same distribution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .geometry import Body, cross2

GRAVITY = 9.81

__all__ = [
    "GRAVITY",
    "Quadrature",
    "PressureField",
    "polygon_quadrature",
    "fit_pressure",
    "fit_field",
    "uniform_loads",
    "cell_weights",
    "friction_wrench",
    "max_friction_torque",
]


@dataclass(frozen=True)
class Quadrature:
    """Cell centres ``points`` (K, 2), body frame, and cell areas ``areas`` (K,)."""

    points: np.ndarray
    areas: np.ndarray

    @property
    def n_cells(self) -> int:
        return len(self.areas)


def polygon_quadrature(body: Body, n: int) -> Quadrature:
    """Midpoint quadrature of ``body`` with ``n_edges * n^2`` triangular cells."""
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"quadrature resolution must be a positive int, got {n!r}")
    pts, areas = [], []
    # barycentric sub-triangles of the reference triangle (0,0),(1,0),(0,1)
    sub = []
    for i in range(n):
        for j in range(n - i):
            sub.append(((i, j), (i + 1, j), (i, j + 1)))
            if i + j < n - 1:
                sub.append(((i + 1, j), (i + 1, j + 1), (i, j + 1)))
    sub = np.array(sub, dtype=float) / n  # (n^2, 3, 2) barycentric (s, t)
    cen = sub.mean(axis=1)  # (n^2, 2)
    for e in range(body.n_edges):
        a, b = body.edge(e)
        # point = 0 + s a + t b (fan from centroid at origin)
        pts.append(cen[:, :1] * a + cen[:, 1:] * b)
        areas.append(np.full(len(cen), 0.5 * abs(cross2(a, b)) / n**2))
    return Quadrature(np.concatenate(pts), np.concatenate(areas))


@dataclass(frozen=True)
class PressureField:
    """Pressure density ``g(r) = exp(c . phi(r)) (1 + lam . r)`` up to normalisation, with
    ``phi = (x, y, x^2, xy, y^2)/scale`` powers; ``lam`` puts the centre of pressure at ``centre``
    on the quadrature it was fitted on. ``coef = 0, lam = 0`` is uniform pressure."""

    coef: np.ndarray
    lam: np.ndarray
    scale: float

    def density(self, r: np.ndarray) -> np.ndarray:
        x, y = r[..., 0] / self.scale, r[..., 1] / self.scale
        c = self.coef
        expo = x * (c[0] + c[2] * x + c[3] * y) + y * (c[1] + c[4] * y)
        return np.exp(expo) * (1.0 + r[..., 0] * self.lam[0] + r[..., 1] * self.lam[1])


def cell_weights(field: PressureField, quad: Quadrature, total: float) -> np.ndarray:
    """Cell loads ``p_k`` (sum = ``total``, e.g. m g) of ``field`` on ``quad``."""
    p = field.density(quad.points) * quad.areas
    return p * (total / p.sum())


@njit(cache=True, error_model="numpy", fastmath=True)
def _tilt(g, centre, px, py, areas, vx, vy, lam):
    """Write to ``lam`` the tilt ``(1 + lam . r)`` that puts the centre of pressure of the cell
    densities ``g`` at ``centre``; returns whether the tilted field is positive (> 0.05) at the
    vertices and cells."""
    m0 = m1 = s00 = s01 = s10 = s11 = 0.0
    for k in range(px.shape[0]):
        w = g[k] * areas[k]
        dx, dy = px[k] - centre[0], py[k] - centre[1]
        m0 += w * dx
        m1 += w * dy
        s00 += w * dx * px[k]
        s01 += w * dx * py[k]
        s10 += w * dy * px[k]
        s11 += w * dy * py[k]
    det = s00 * s11 - s01 * s10
    lam[0] = -(s11 * m0 - s01 * m1) / det
    lam[1] = -(-s10 * m0 + s00 * m1) / det
    lo = np.inf
    for k in range(vx.shape[0]):
        lo = min(lo, 1.0 + vx[k] * lam[0] + vy[k] * lam[1])
    for k in range(px.shape[0]):
        lo = min(lo, 1.0 + px[k] * lam[0] + py[k] * lam[1])
    return lo > 0.05


@njit(cache=True, error_model="numpy")
def uniform_loads(areas, out_loads):
    """Normalised cell loads (sum 1) of uniform pressure: the cell areas over their sum."""
    tot = areas.sum()
    for k in range(areas.shape[0]):
        out_loads[k] = areas[k] / tot


@njit(cache=True, error_model="numpy")
def fit_field(coef, centre, polygon, out_coef, out_lam, out_loads, max_attempts, move_centre):
    """Fit one field ``exp(c . phi) (1 + lam . r)``: tilt ``exp(c . phi)`` (``c = coef``) by
    ``(1 + lam . r)`` so its centre of pressure is at ``centre``; if that is not positive everywhere,
    weaken ``c`` (x 0.7) and, with ``move_centre``, every 10 attempts move the centre halfway to the
    centroid; uniform pressure if ``max_attempts`` attempts fail. ``polygon = (scale, px, py, areas,
    vx, vy)``: its radius, cells and vertices. Writes the final coefficients, ``lam`` and the
    normalised cell loads (sum 1) on the cells. Returns the successful attempt (0: the field as
    given; the centre was halved ``attempt // 10`` times if moved), -1 if none was."""
    scale, px, py, areas, vx, vy = polygon
    K = px.shape[0]
    c = coef.copy()
    cen = centre.copy()
    g = np.empty(K)
    lam = np.zeros(2)
    found = -1
    for attempt in range(max_attempts):
        if attempt > 0:
            c *= 0.7
            if move_centre and attempt % 10 == 0:
                cen *= 0.5  # an offset the polygon cannot carry positively: move it in
        for k in range(K):
            x, y = px[k] / scale, py[k] / scale
            g[k] = math.exp(x * (c[0] + c[2] * x + c[3] * y) + y * (c[1] + c[4] * y))
        if _tilt(g, cen, px, py, areas, vx, vy, lam):
            found = attempt
            break
    if found < 0:
        c[:] = 0.0
        lam[:] = 0.0
        g[:] = 1.0
    tot = 0.0
    for k in range(K):
        w = g[k] * areas[k] * (1.0 + px[k] * lam[0] + py[k] * lam[1])
        out_loads[k] = w
        tot += w
    for k in range(K):
        out_loads[k] /= tot
    out_coef[:] = c
    out_lam[:] = lam
    return found


@njit(cache=True, error_model="numpy")
def fit_pressure(coef, centre, scale, px, py, areas, vx, vy, out_coef, out_lam, out_loads):
    """:func:`fit_field` as the random presets draw it: up to 40 attempts, the centre moved in
    every 10 (uniform pressure if all fail); returns the successful attempt or -1."""
    return fit_field(coef, centre, (scale, px, py, areas, vx, vy), out_coef, out_lam, out_loads, 40, True)


def friction_wrench(
    twist: np.ndarray, points: np.ndarray, weights: np.ndarray, eps: float = 0.0,
    smoothing_length: float = 0.0,
) -> np.ndarray:
    """Body-frame friction wrench ``(F_x, F_y, T)`` for body twists ``(v_x, v_y, w)``.

    ``twist`` (..., 3); ``points`` (K, 2); ``weights`` (..., K) = mu p_k. ``eps`` regularises
    ``v/|v|`` as ``v/sqrt(|v|^2 + eps^2)`` (0: exact Coulomb, zero at rest);
    ``smoothing_length`` ``l`` adds ``w^2 l^2`` under the root and the matching torque
    ``-c_k w l^2 / sqrt(...)`` (the simulator's cell-extent smoothing, ``physics.py``). Reference
    implementation in numpy; the simulator's kernel computes the same sum (``-grad D``).
    """
    twist = np.asarray(twist, float)
    vx = twist[..., 0:1] - twist[..., 2:3] * points[:, 1]
    vy = twist[..., 1:2] + twist[..., 2:3] * points[:, 0]
    w = twist[..., 2:3]
    s = np.sqrt(vx * vx + vy * vy + eps * eps + (w * smoothing_length) ** 2)
    s = np.where(s > 0, s, np.inf)
    ux, uy = vx / s, vy / s
    fx = -(weights * ux).sum(-1)
    fy = -(weights * uy).sum(-1)
    tz = -(weights * (points[:, 0] * uy - points[:, 1] * ux + w * smoothing_length**2 / s)).sum(-1)
    return np.stack([fx, fy, tz], axis=-1)


def max_friction_torque(points: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Friction torque for pure rotation about the centroid, ``sum_k mu p_k |r_k|``."""
    return (weights * np.linalg.norm(points, axis=1)).sum(-1)
