"""Planar rigid body, finger contacts and wrench matrices (paper Section II, eq. 1, 4, 38-42).

The body frame sits at the centroid (centre of mass for uniform density). A finger is a point
contact on an edge; its inward normal ``n`` and tangent ``t = z x n`` follow from the edge, and its
wrench block is ``W_i = [[n, t], [L x n, L x t]]`` (3x2, body frame).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linprog

from .layout import cone_edges

__all__ = [
    "Body",
    "Grasp",
    "paper_triangle",
    "paper_contacts",
    "make_body",
    "make_grasp",
    "wrench_matrix",
    "grasp_matrix",
    "is_force_closure",
    "force_closure_margin",
]

SQRT3 = float(np.sqrt(3.0))
#: Paper's printed contact points (eq. 39), body frame, metres; L2's y misprinted as 0.00289.
PAPER_PRINTED_CONTACTS = np.array([[-0.0167, 0.0289], [0.0500, 0.00289], [-0.0400, -0.0283]])
#: Paper's printed wrench matrices (eq. 40-42).
PAPER_PRINTED_W = np.array(
    [
        [[0.5000, 0.8660], [-0.8660, 0.5000], [0.0476, -0.0333]],
        [[-0.8660, 0.5000], [-0.5000, -0.8660], [-0.0278, 0.0481]],
        [[0.0, -1.000], [1.000, 0.0], [-0.0400, -0.0283]],
    ]
)


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the planar cross product ``a x b`` (last axis has length 2)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass(frozen=True)
class Body:
    """Convex polygon of uniform areal density; ``vertices`` are counter-clockwise, body frame
    (centroid at the origin). ``mass`` and ``inertia`` (about the centroid) are computed."""

    vertices: np.ndarray
    density: float
    area: float
    mass: float
    inertia: float
    names: tuple[str, ...] = ()

    @property
    def n_edges(self) -> int:
        return len(self.vertices)

    def edge(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices[i], self.vertices[(i + 1) % self.n_edges]

    @functools.cached_property
    def radius(self) -> float:
        """Largest distance from the centroid to a vertex."""
        return float(np.max(np.linalg.norm(self.vertices, axis=1)))

    def to_config(self) -> dict[str, Any]:
        return {"vertices": self.vertices.tolist(), "density": self.density}


def _polygon_props(v: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Signed area, centroid and polar second moment about the origin per unit density."""
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    c = x * yn - xn * y
    area = 0.5 * c.sum()
    cx = ((x + xn) * c).sum() / (6 * area)
    cy = ((y + yn) * c).sum() / (6 * area)
    j = ((x * x + x * xn + xn * xn + y * y + y * yn + yn * yn) * c).sum() / 12.0
    return float(area), np.array([cx, cy]), float(j)


def make_body(vertices: Any, density: float = 200.0, names: tuple[str, ...] = ()) -> Body:
    """Build a :class:`Body` from polygon vertices (any frame); re-centres them at the centroid.

    Raises ``ValueError`` for fewer than 3 vertices, a non-convex or degenerate polygon, or a
    non-positive density.
    """
    try:
        v = np.asarray(vertices, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"body vertices must be an (n, 2) array of numbers, got {vertices!r}") from exc
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise ValueError(f"body vertices must have shape (n>=3, 2), got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("body vertices must be finite")
    if not (isinstance(density, (int, float)) and np.isfinite(density) and density > 0):
        raise ValueError(f"body density must be a positive number, got {density!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        area, c, _ = _polygon_props(v)
    if abs(area) < 1e-12:
        raise ValueError("body polygon is degenerate (zero area)")
    if area < 0:
        v = v[::-1]
        names = tuple(reversed(names))
        area = -area
    v = v - c
    e = np.roll(v, -1, axis=0) - v
    turn = cross2(e, np.roll(e, -1, axis=0))
    if np.any(turn <= 1e-14):
        raise ValueError("body polygon must be strictly convex (vertices in order, no collinear)")
    _, _, j = _polygon_props(v)
    return Body(v, float(density), area, density * area, density * j, tuple(names))


def paper_triangle(density: float = 200.0, hypotenuse: float = 0.2) -> Body:
    """The paper's 30-60-90 triangle (Section IV, Fig. 1): AB the hypotenuse along +x at the
    bottom, angle A = 30 deg, B = 60 deg, C = 90 deg. m = 1.732 kg, I0 = 0.00385 kg m^2 for
    a = 0.2 m (the paper prints 1.7 and 0.0037)."""
    a = hypotenuse
    b = a * np.cos(np.pi / 6)
    A = np.array([0.0, 0.0])
    B = np.array([a, 0.0])
    C = A + b * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6)])
    return make_body(np.stack([A, B, C]), density, names=("A", "B", "C"))


@dataclass(frozen=True)
class Grasp:
    """Finger contacts on a body: points ``L`` (N, 2), inward normals ``n``, tangents ``t``,
    edge indices and fractions along the edge, and the body-frame wrench matrix ``W`` (3, 2N)."""

    body: Body
    points: np.ndarray
    normals: np.ndarray
    tangents: np.ndarray
    edges: tuple[int, ...]
    fractions: tuple[float, ...]
    W: np.ndarray = field(repr=False)

    @property
    def n_fingers(self) -> int:
        return len(self.points)

    def to_config(self) -> list[dict[str, float]]:
        return [{"edge": e, "s": s} for e, s in zip(self.edges, self.fractions)]


def wrench_matrix(points: np.ndarray, normals: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """Body-frame wrench matrix ``[W_1 ... W_N]`` (eq. 1, 4): column block i is
    ``[[n_i, t_i], [L_i x n_i, L_i x t_i]]``. Shapes (..., N, 2) -> (..., 3, 2N)."""
    points, normals, tangents = (np.asarray(a, dtype=float) for a in (points, normals, tangents))
    top_n = np.swapaxes(normals, -1, -2)  # (..., 2, N)
    top_t = np.swapaxes(tangents, -1, -2)
    tn = cross2(points, normals)[..., None, :]
    tt = cross2(points, tangents)[..., None, :]
    col_n = np.concatenate([top_n, tn], axis=-2)  # (..., 3, N)
    col_t = np.concatenate([top_t, tt], axis=-2)
    w = np.stack([col_n, col_t], axis=-1)  # (..., 3, N, 2)
    return w.reshape(*w.shape[:-2], -1)


def grasp_matrix(W: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """World-frame ``G(theta) = R(theta) W`` with ``R = blockdiag(rot(theta), 1)`` (eq. 4, 36).
    ``W`` (..., 3, 2N) and ``theta`` broadcastable batch -> (..., 3, 2N)."""
    theta = np.asarray(theta, dtype=float)
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    G = np.array(np.broadcast_to(W, np.broadcast_shapes(W.shape, theta.shape + W.shape[-2:])))
    fx, fy = G[..., 0, :].copy(), G[..., 1, :].copy()
    G[..., 0, :] = c * fx - s * fy
    G[..., 1, :] = s * fx + c * fy
    return G


def force_closure_margin(W: np.ndarray, mu_f: float) -> float:
    """Largest ``t`` with ``sum_j lam_j w_j = 0``, ``lam_j >= t``, ``sum lam = 1`` over the cone
    edges ``w_j``; positive (with rank 3) iff the origin is interior to their convex hull, i.e. the
    grasp is force-closure."""
    E = cone_edges(W, mu_f)  # the primitive wrenches W_i (1, +-mu_f), (3, 2N)
    k = E.shape[1]
    if np.linalg.matrix_rank(E, tol=1e-9) < 3:
        return 0.0
    # variables (lam_1..lam_k, t); maximise t
    c = np.zeros(k + 1)
    c[-1] = -1.0
    A_eq = np.zeros((4, k + 1))
    A_eq[:3, :k] = E
    A_eq[3, :k] = 1.0
    b_eq = np.array([0.0, 0.0, 0.0, 1.0])
    A_ub = np.hstack([-np.eye(k), np.ones((k, 1))])
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(k), A_eq=A_eq, b_eq=b_eq,
                  bounds=[(0, None)] * k + [(None, None)], method="highs")
    return float(res.x[-1]) if res.status == 0 else 0.0


def is_force_closure(W: np.ndarray, mu_f: float, tol: float = 1e-9) -> bool:
    """True when the fingers can resist any wrench (push-only, within friction cones)."""
    return force_closure_margin(W, mu_f) > tol


def _project_to_edge(body: Body, p: np.ndarray, tol: float) -> tuple[int, float]:
    best = (np.inf, -1, 0.0)
    for i in range(body.n_edges):
        a, b = body.edge(i)
        d = b - a
        s = float(np.clip(np.dot(p - a, d) / np.dot(d, d), 0.0, 1.0))
        dist = float(np.linalg.norm(a + s * d - p))
        if dist < best[0]:
            best = (dist, i, s)
    if best[0] > tol:
        raise ValueError(
            f"contacts: point {tuple(p)} is {best[0]:.4g} m off the nearest edge (tolerance {tol} m);"
            " give points on an edge or {'edge': i, 's': fraction}"
        )
    return best[1], best[2]


def paper_contacts() -> list[dict[str, float]]:
    """The paper's contacts (eq. 39) as edge fractions on :func:`paper_triangle`: finger 1 on AC
    (edge 2, C->A, s = 1/3), finger 2 on BC (edge 1, s = 2/3), finger 3 on AB (edge 0, at
    x = -0.04). Fingers 1 and 2 sit where the edge normal passes through the centroid, which the
    printed L1 and L2 round to; L2's y is read as 0.0289 and L3 projected onto AB (docs/design.md,
    errata 1-2)."""
    body = paper_triangle()
    a, b = body.edge(0)
    s3 = float((-0.04 - a[0]) / (b[0] - a[0]))
    return [{"edge": 2, "s": 1.0 / 3.0}, {"edge": 1, "s": 2.0 / 3.0}, {"edge": 0, "s": s3}]


def make_grasp(
    body: Body,
    contacts: Any = None,
    mu_f: float = 0.8,
    require_force_closure: bool = True,
    edge_tol: float = 1e-3,
) -> Grasp:
    """Build the finger contacts on ``body``.

    ``contacts``: ``None`` (the paper's three contacts; requires the paper triangle's edges), or a
    sequence whose items are ``{"edge": i, "s": fraction in (0, 1)}`` or a point ``(x, y)`` in the
    body frame within ``edge_tol`` of an edge (projected onto it). Raises ``ValueError`` for
    contacts off an edge, at a vertex, or a grasp that is not force-closure for ``mu_f`` unless
    ``require_force_closure=False`` (e.g. the paper's two-finger, translation-only case).
    """
    if contacts is None:
        if body.n_edges != 3:
            raise ValueError("contacts: the default (paper) contacts need a triangle; give contacts")
        contacts = paper_contacts()
    if isinstance(contacts, (str, bytes)) or not hasattr(contacts, "__len__") or len(contacts) < 1:
        raise ValueError(f"contacts must be a non-empty list of contacts, got {contacts!r}")
    edges, fracs = [], []
    for k, c in enumerate(contacts):
        if isinstance(c, dict):
            unknown = set(c) - {"edge", "s"}
            if unknown or "edge" not in c or "s" not in c:
                raise ValueError(f"contacts[{k}] must be {{'edge': int, 's': float}}, got {c!r}")
            e, s = c["edge"], c["s"]
            if not isinstance(e, (int, np.integer)) or not 0 <= int(e) < body.n_edges:
                raise ValueError(f"contacts[{k}]: edge must be an int in [0, {body.n_edges}), got {e!r}")
            if not isinstance(s, (int, float, np.floating)) or not 0.0 < float(s) < 1.0:
                raise ValueError(f"contacts[{k}]: s must be a fraction in (0, 1) (off the edge otherwise), got {s!r}")
            e, s = int(e), float(s)
        else:
            try:
                p = np.asarray(c, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"contacts[{k}] must be a point (x, y) or a dict, got {c!r}") from exc
            if p.shape != (2,) or not np.all(np.isfinite(p)):
                raise ValueError(f"contacts[{k}] must be a finite point (x, y), got {c!r}")
            e, s = _project_to_edge(body, p, edge_tol)
            if not 0.0 < s < 1.0:
                raise ValueError(f"contacts[{k}]: point {tuple(p)} lies on a vertex, not inside an edge")
        edges.append(e)
        fracs.append(s)
    pts, nrm = [], []
    for e, s in zip(edges, fracs):
        a, b = body.edge(e)
        d = (b - a) / np.linalg.norm(b - a)
        pts.append(a + s * (b - a))
        nrm.append(np.array([-d[1], d[0]]))  # inward for a CCW polygon
    points, normals = np.array(pts), np.array(nrm)
    tangents = np.stack([-normals[:, 1], normals[:, 0]], axis=1)  # t = z x n
    W = wrench_matrix(points, normals, tangents)
    if require_force_closure and not is_force_closure(W, mu_f):
        raise ValueError(
            f"contacts: the grasp {[(e, round(s, 4)) for e, s in zip(edges, fracs)]} is not "
            f"force-closure for mu_f={mu_f}; move the contacts, raise mu_f, or pass "
            "require_force_closure=False to accept a grasp that cannot resist every wrench"
        )
    return Grasp(body, points, normals, tangents, tuple(edges), tuple(fracs), W)
