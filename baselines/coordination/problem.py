"""The coordination problem shared by every solver: input validation, the result type, errors.

Every solver of :mod:`baselines.coordination` takes ``(G, wrench, mu_f, f_max, torque_len)``,
validates and broadcasts it with :func:`as_batch` (``ValueError`` naming the argument), and
returns a :class:`CoordinationResult` built by :func:`make_result` (achieved wrench ``G F``,
weighted error, reachability within ``REACH_TOL``, ``max_i F_in``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

#: A wrench counts as reachable when the weighted infinity-norm error of the best reachable
#: wrench is at most ``REACH_TOL * max(1, |u_bar|_w)`` (newtons).
REACH_TOL = 1e-9

@dataclass(frozen=True)
class CoordinationResult:
    """Finger forces for a batch of B coordination decisions (eq. 37).

    Attributes:
        forces: (B, N, 2) finger forces ``[F_in, F_it]`` in the contact frames (newtons).
        max_normal: (B,) ``max_i F_in``, the paper's objective (eq. 2, 37).
        reachable: (B,) bool, True when ``G F = u_bar`` holds (within ``REACH_TOL``).
        wrench: (B, 3) the achieved world-frame wrench ``G F`` (= ``u_bar`` when reachable).
        residual: (B,) weighted infinity-norm error ``|u_bar - G F|_w`` (see :func:`wrench_error`).
    """

    forces: np.ndarray
    max_normal: np.ndarray
    reachable: np.ndarray
    wrench: np.ndarray
    residual: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        """(B, N) normal forces ``F_in``."""
        return self.forces[..., 0]

    @property
    def tangential(self) -> np.ndarray:
        """(B, N) tangential forces ``F_it``."""
        return self.forces[..., 1]

    def __len__(self) -> int:
        return int(self.forces.shape[0])


# --------------------------------------------------------------------------------------------
# input validation


def _float_array(x: Any, name: str, shape: str) -> np.ndarray:
    """``x`` as a float64 array (no copy if it already is one), else ``ValueError``."""
    if type(x) is np.ndarray and x.dtype == np.float64:
        return x
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a {shape} array of numbers, got {type(x).__name__}") from exc


def as_batch(G: Any, wrench: Any, mu_f: Any, f_max: Any, torque_len: Any
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """Validate and broadcast the inputs of every solver; returns float64 contiguous arrays
    ``G (B,3,2N), w (B,3), mu (B,), fmax (B,) or None, d (B,3)`` (weights 1, 1, 1/length)."""
    Ga = _float_array(G, "G", "(B, 3, 2N)")
    if Ga.ndim == 2:
        Ga = Ga[None]
    if Ga.ndim != 3 or Ga.shape[1] != 3 or Ga.shape[2] < 2 or Ga.shape[2] % 2:
        raise ValueError(f"G must have shape (B, 3, 2N) with N >= 1 fingers, got {np.shape(G)}")
    wa = _float_array(wrench, "wrench", "(B, 3)")
    if wa.ndim == 1:
        wa = wa[None]
    if wa.ndim != 2 or wa.shape[1] != 3:
        raise ValueError(f"wrench must have shape (B, 3), got {np.shape(wrench)}")
    B = max(Ga.shape[0], wa.shape[0])
    if Ga.shape[0] not in (1, B) or wa.shape[0] not in (1, B):
        raise ValueError(
            f"G and wrench batch sizes differ: G {Ga.shape} vs wrench {wa.shape}"
        )
    if Ga.shape[0] != B:
        Ga = np.broadcast_to(Ga, (B,) + Ga.shape[1:])
    if wa.shape[0] != B:
        wa = np.broadcast_to(wa, (B, 3))
    Ga = np.ascontiguousarray(Ga)
    wa = np.ascontiguousarray(wa)
    mu = _per_row(mu_f, "mu_f", B, allow_zero=True)
    if f_max is not None and not isinstance(f_max, (bool, np.bool_)):
        try:
            if np.all(np.isposinf(np.asarray(f_max, dtype=float))):
                f_max = None  # f_max = inf: no bound
        except (TypeError, ValueError):
            pass  # reported by _per_row
    fm = None if f_max is None else _per_row(f_max, "f_max", B, allow_zero=False)
    d = np.empty((B, 3))
    bad = _weights(Ga, wa, d)
    if bad == 1:
        raise ValueError("G must be finite (found NaN or inf)")
    if bad == 2:
        raise ValueError("wrench must be finite (found NaN or inf)")
    if torque_len is not None:
        d[:, 2] = 1.0 / _per_row(torque_len, "torque_len", B, allow_zero=False)
    return Ga, wa, mu, fm, d


@njit(cache=True)
def _weights(G, w, d):
    """Error weights (1, 1, 1 / torque_length(G)) per decision; checks G and w are finite
    (returns 1 / 2 when G / w is not)."""
    for b in range(G.shape[0]):
        for k in range(3):
            if not math.isfinite(w[b, k]):
                return 2
            for j in range(G.shape[2]):
                if not math.isfinite(G[b, k, j]):
                    return 1
        r2 = 0.0
        for i in range(G.shape[2] // 2):
            v = G[b, 2, 2 * i] ** 2 + G[b, 2, 2 * i + 1] ** 2
            if v > r2:
                r2 = v
        r = math.sqrt(r2)
        d[b, 0] = 1.0
        d[b, 1] = 1.0
        d[b, 2] = 1.0 / r if r > 1e-12 else 1.0
    return 0


def _per_row(x: Any, name: str, B: int, allow_zero: bool) -> np.ndarray:
    if isinstance(x, (bool, np.bool_)) or (isinstance(x, np.ndarray) and x.dtype == bool):
        raise ValueError(f"{name} must be a number, got the boolean {x!r}")
    if type(x) is float or type(x) is int:  # fast path for plain numbers
        if math.isfinite(x) and (x > 0 or (allow_zero and x == 0)):
            return np.full(B, float(x))
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {x!r}")
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number or a (B,) array, got {x!r}") from exc
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] not in (1, B)):
        raise ValueError(f"{name} must be a scalar or shape ({B},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {x!r}")
    if np.any(a < 0) or (not allow_zero and np.any(a == 0)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {x!r}")
    return np.ascontiguousarray(np.broadcast_to(a, (B,)), dtype=float)


def torque_length(G: np.ndarray) -> np.ndarray:
    """Characteristic length (metres) that weights torque against force in the fallback:
    the largest contact distance ``max_i |L_i|`` from the reference point, read off the torque
    row of ``G`` (``|L_i|^2 = (L_i x n_i)^2 + (L_i x t_i)^2`` for orthonormal ``n_i, t_i``;
    rotation invariant). Falls back to 1 m when all contacts sit at the origin. (B,) array."""
    G = np.asarray(G, dtype=float)
    if G.ndim == 2:
        G = G[None]
    tq = G[:, 2, :]
    r = np.sqrt(tq[:, 0::2] ** 2 + tq[:, 1::2] ** 2).max(axis=1)
    return np.where(r > 1e-12, r, 1.0)


def wrench_error(desired: np.ndarray, achieved: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Weighted infinity norm ``max(|dFx|, |dFy|, |dT| / length)`` in newtons, (B,)."""
    e = np.abs(np.asarray(desired, float) - np.asarray(achieved, float))
    return np.maximum(np.maximum(e[:, 0], e[:, 1]), e[:, 2] / np.asarray(length, float))


@njit(cache=True)
def _finish(G, w, forces, d, t_star, achieved, residual, reachable, max_normal):
    """Achieved wrench ``G F``, weighted error, reachability flag and max normal force."""
    B, N = forces.shape[0], forces.shape[1]
    for b in range(B):
        e = 0.0
        scale = 1.0
        for k in range(3):
            acc = 0.0
            for i in range(N):
                acc += G[b, k, 2 * i] * forces[b, i, 0] + G[b, k, 2 * i + 1] * forces[b, i, 1]
            achieved[b, k] = acc
            ek = abs(w[b, k] - acc) * d[b, k]
            if ek > e:
                e = ek
            sk = abs(w[b, k]) * d[b, k]
            if sk > scale:
                scale = sk
        residual[b] = e
        reachable[b] = t_star[b] <= REACH_TOL * scale
        if reachable[b]:
            for k in range(3):
                achieved[b, k] = w[b, k]
        mx = 0.0
        for i in range(N):
            if forces[b, i, 0] > mx:
                mx = forces[b, i, 0]
        max_normal[b] = mx


def make_result(G: np.ndarray, w: np.ndarray, forces: np.ndarray, d: np.ndarray,
                t_star: np.ndarray) -> CoordinationResult:
    """The result of a solve on validated arrays (from :func:`as_batch`): ``forces`` (B, N, 2) and
    the optimal weighted infinity-norm error ``t_star`` (B,) of the closest reachable wrench."""
    B = forces.shape[0]
    forces = np.ascontiguousarray(forces, dtype=float)
    achieved, residual = np.empty((B, 3)), np.empty(B)
    reachable, max_normal = np.empty(B, np.bool_), np.empty(B)
    _finish(G, w, forces, d, np.ascontiguousarray(t_star, dtype=float), achieved, residual,
            reachable, max_normal)
    return CoordinationResult(forces, max_normal, reachable, achieved, residual)
