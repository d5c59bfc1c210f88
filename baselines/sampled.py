"""Sampled-data stability of the NN-H-infinity loop (docs/design.md, erratum 8).

The controller (:mod:`baselines.hinf`) runs every ``h`` seconds with the wrench held in between.
:func:`sampled_closed_loop` is the exact zero-order-hold discretisation of the linear error dynamics
(a double integrator per axis in error coordinates) under the sampled feedback, with the
Euler-integrated adaptation (eq. 28) appended; :func:`gain_margin`, :func:`is_sampled_stable`,
:func:`max_stable_period` and :func:`min_stable_rho` decide which ``(rho, h)`` pairs are stable, and
:func:`check_sampling` refuses the others with a ``ValueError`` naming rho and the period.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .hinf import PAPER_K1, PAPER_K2, PAPER_Q, HinfDesign, hinf_design

__all__ = ["sampled_closed_loop", "sampled_spectral_radius", "gain_margin", "is_sampled_stable",
           "max_stable_period", "min_stable_rho", "check_sampling"]


def sampled_closed_loop(design: HinfDesign, h: float, gain: float = 1.0, eta: float = 0.0,
                        xi_norm2: float = 17.0) -> np.ndarray:
    """Transition matrix of the sampled-data error loop over one control period ``h``.

    Between samples the commanded acceleration is held (zero-order hold), so in error coordinates
    each axis is a double integrator: ``e(k+1) = Ad e(k) + Bd a(k)`` with ``Ad = [[I, hI], [0, I]]``
    and ``Bd = [[h^2/2 I], [h I]]`` (exact). The controller (eq. 27, 29) commands
    ``a(k) = -g (total_gain e(k) + z(k))`` where ``g`` (``gain``) scales the whole loop (e.g.
    nominal over true mass) and ``z`` is the friction-estimate error. With ``eta > 0`` the
    Euler-integrated adaptation (eq. 28) ``z(k+1) = z(k) + h eta |xi|^2 B^T P e(k)`` is appended
    (``xi_norm2`` bounds ``|xi_k|^2``, the number of neurons per axis). Returns (6, 6) or (9, 9)."""
    I3 = np.eye(3)
    Ad = np.block([[I3, h * I3], [np.zeros((3, 3)), I3]])
    Bd = np.vstack([0.5 * h * h * I3, h * I3])
    Phi = Ad - gain * Bd @ design.total_gain
    if eta <= 0:
        return Phi
    top = np.hstack([Phi, -gain * Bd])
    bottom = np.hstack([h * eta * xi_norm2 * design.B.T @ design.P, I3])
    return np.vstack([top, bottom])


def sampled_spectral_radius(design: HinfDesign, h: float, gain: float = 1.0, eta: float = 0.0,
                            xi_norm2: float = 17.0) -> float:
    """Largest eigenvalue modulus of :func:`sampled_closed_loop` (< 1: stable)."""
    return float(np.max(np.abs(np.linalg.eigvals(
        sampled_closed_loop(design, h, gain, eta, xi_norm2)))))


def gain_margin(design: HinfDesign, h: float, eta: float = 0.0, xi_norm2: float = 17.0,
                g_max: float = 64.0) -> float:
    """Upper gain margin: the largest ``g >= 1`` such that the sampled loop is stable for every
    loop-gain scale in ``[1, g]`` (geometric grid from 1, refined by bisection); 0.0 when the
    nominal loop is unstable, ``g_max`` if it never becomes unstable below ``g_max``."""
    def stable(g):
        return sampled_spectral_radius(design, h, g, eta, xi_norm2) < 1.0 - 1e-12
    if not stable(1.0):
        return 0.0
    lo = 1.0
    for g in np.geomspace(1.0, g_max, 97)[1:]:
        if not stable(g):
            hi = g
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if stable(mid) else (lo, mid)
            return float(lo)
        lo = g
    return float(g_max)


def is_sampled_stable(design: HinfDesign, h: float, margin: float = 1.0, eta: float = 0.0,
                      xi_norm2: float = 17.0) -> bool:
    """True when the sampled-data loop at period ``h`` stays stable for every loop-gain scale
    ``g`` in ``[1/margin, margin]`` (a two-sided gain margin; ``margin = 1``: just stable at the
    nominal gain), checked at 25 geometric points including both ends. With ``eta > 0`` it must
    hold both with the adaptation running and with it frozen (the anti-windup of
    :mod:`baselines.policy` may freeze it at any step)."""
    if margin < 1.0:
        raise ValueError(f"margin must be >= 1, got {margin!r}")
    gains = [1.0] if margin == 1.0 else np.geomspace(1.0 / margin, margin, 25)
    etas = (eta, 0.0) if eta > 0 else (0.0,)
    return all(sampled_spectral_radius(design, h, g, e, xi_norm2) < 1.0 - 1e-12
               for e in etas for g in gains)


def max_stable_period(rho: float, margin: float = 1.0, eta: float = 0.0, K1: Any = PAPER_K1,
                      K2: Any = PAPER_K2, Q: Any = PAPER_Q, R: Any = None,
                      xi_norm2: float = 17.0) -> float:
    """Longest control period (s) at which the design for ``rho`` is sampled-stable with gain
    margin ``margin`` (bisection on ``log h``; stability is lost once, as ``h`` grows)."""
    d = hinf_design(rho, K1, K2, Q, R)
    lo, hi = 1e-7, 1e-7
    if not is_sampled_stable(d, lo, margin, eta, xi_norm2):
        raise ValueError(f"rho={rho}: not stable with margin {margin} even at h={lo} s")
    while is_sampled_stable(d, hi, margin, eta, xi_norm2):
        lo, hi = hi, 2 * hi
        if hi > 100.0:
            return float("inf")
    for _ in range(50):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if is_sampled_stable(d, mid, margin, eta, xi_norm2) else (lo, mid)
    return float(lo)


def min_stable_rho(h: float, margin: float = 1.0, eta: float = 0.0, K1: Any = PAPER_K1,
                   K2: Any = PAPER_K2, Q: Any = PAPER_Q, xi_norm2: float = 17.0) -> float:
    """Smallest ``rho`` (with ``R = rho^2 I``) whose design is sampled-stable at period ``h``
    with gain margin ``margin`` (bisection on ``log rho``: a smaller rho means larger gains,
    erratum 8). Raises ``ValueError`` if even ``rho = 1e3`` is not."""
    if not (isinstance(h, (int, float, np.floating)) and np.isfinite(h) and h > 0):
        raise ValueError(f"period h must be a positive number, got {h!r}")

    def ok(r):
        return is_sampled_stable(hinf_design(r, K1, K2, Q), h, margin, eta, xi_norm2)
    # A smaller rho means larger gains (erratum 8); with adaptation a very large rho can also be
    # unstable (the integral action outruns the weak proportional loop), so scan up from
    # rho = 1e-4 for the first stable value and bisect the boundary below it.
    grid = np.geomspace(1e-4, 100.0, 49)
    if ok(grid[0]):
        return float(grid[0])
    for k in range(1, len(grid)):
        lo, hi = grid[k - 1], grid[k]
        if ok(hi):
            break
    else:
        raise ValueError(f"no rho <= {grid[-1]:g} is stable at period {h} s with gain margin "
                         f"{margin}: K1, K2 themselves are too fast for this period")
    for _ in range(60):
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return float(hi)


def check_sampling(design: HinfDesign, h: float, eta: float = 0.0, margin: float = 1.0,
                   xi_norm2: float = 17.0) -> None:
    """Raise ``ValueError`` naming rho and the period when the sampled loop is not stable
    (erratum 8)."""
    if is_sampled_stable(design, h, margin, eta, xi_norm2):
        return
    radius = sampled_spectral_radius(design, h, 1.0, eta, xi_norm2)
    try:
        r_min = min_stable_rho(h, margin, eta, design.K1, design.K2, design.Q, xi_norm2)
        hint = f"; the smallest rho this period holds is {r_min:.4g}"
    except ValueError:
        hint = ""
    try:
        h_max = max_stable_period(design.rho, margin, eta, design.K1, design.K2, design.Q,
                                  design.R, xi_norm2)
        hint += f"; rho={design.rho:g} needs a control period below {h_max * 1e3:.4g} ms"
    except ValueError:
        pass
    raise ValueError(
        f"rho={design.rho:g} is not stable at the control period {h * 1e3:g} ms (control_dt={h}):"
        f" the sampled-data loop has spectral radius {radius:.4g} (gain margin required "
        f"{margin:g}; docs/design.md, erratum 8){hint}")
