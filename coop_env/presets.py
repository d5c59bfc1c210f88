"""Randomisation presets: the hidden support friction of each episode (DESIGN.md; Section IV).

Every draw comes from the environment's own seeded generator.

| preset | pressure | mu | other |
| --- | --- | --- | --- |
| ``none`` | uniform | 0.5 | |
| ``paper`` | uniform | 0.5 | friction force scaled by ``s_F``, torque by ``s_T``, each ~ U[0.5, 1.5] |
| ``pressure`` | random smooth field, centre under the centroid | U[0.3, 0.7] | |
| ``hard`` | random field, centre offset <= 20 % of radius | U[0.3, 0.7] | finger friction, mass x U[0.8, 1.2] |
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .friction import Quadrature, fit_pressures
from .geometry import Body

PRESETS = ("none", "paper", "pressure", "hard")

__all__ = ["PRESETS", "FrictionBatch", "draw_frictions", "N_UNIFORM", "N_NORMAL"]


#: uniforms per episode (columns of ``u`` in :func:`draw_frictions`) and normals (``z``)
N_UNIFORM = 5
N_NORMAL = 5
COEF_SCALE = np.array([1.0, 1.0, 0.7, 0.7, 0.7])


@dataclass
class FrictionBatch:
    """Hidden parameters of n episodes: arrays (n,) and (n, 5), (n, 2), and normalised cell
    loads ``loads`` (n, K) (sum 1 per row)."""

    mu: np.ndarray
    coef: np.ndarray
    lam: np.ndarray
    loads: np.ndarray
    force_scale: np.ndarray
    torque_scale: np.ndarray
    mu_f_scale: np.ndarray
    mass_scale: np.ndarray


def draw_frictions(preset: str, body: Body, quad: Quadrature, u: np.ndarray,
                   z: np.ndarray) -> FrictionBatch:
    """Vectorised draw under ``preset`` from uniforms ``u`` (n, N_UNIFORM) and standard normals
    ``z`` (n, N_NORMAL): ``u[:, 0]`` mu, ``u[:, 1:3]`` the centre offset (``hard``) or the force
    and torque scales (``paper``), ``u[:, 3:5]`` finger friction and mass (``hard``); ``z`` the
    log-polynomial coefficients of the pressure field."""
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
    n, K = u.shape[0], quad.n_cells
    one = np.ones(n)
    coef, lam = np.zeros((n, 5)), np.zeros((n, 2))
    loads = np.tile(quad.areas / quad.areas.sum(), (n, 1))
    out = FrictionBatch(np.full(n, 0.5), coef, lam, loads, one.copy(), one.copy(), one.copy(),
                        one.copy())
    if preset == "paper":
        out.force_scale, out.torque_scale = 0.5 + u[:, 1], 0.5 + u[:, 2]
    elif preset in ("pressure", "hard"):
        out.mu = 0.3 + 0.4 * u[:, 0]
        centres = np.zeros((n, 2))
        if preset == "hard":
            r, a = 0.2 * body.radius * np.sqrt(u[:, 1]), 2 * np.pi * u[:, 2]
            centres = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
            out.mu_f_scale, out.mass_scale = 0.8 + 0.4 * u[:, 3], 0.8 + 0.4 * u[:, 4]
        loads = np.empty((n, K))
        fit_pressures(np.ascontiguousarray(z * COEF_SCALE), centres, float(body.radius),
                      np.ascontiguousarray(quad.points[:, 0]), np.ascontiguousarray(quad.points[:, 1]),
                      quad.areas, np.ascontiguousarray(body.vertices[:, 0]),
                      np.ascontiguousarray(body.vertices[:, 1]), coef, lam, loads)
        out.loads = loads
    return out
