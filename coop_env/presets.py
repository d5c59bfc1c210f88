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

import math

import numpy as np
from numba import njit

from .friction import fit_pressure

PRESETS = ("none", "paper", "pressure", "hard")

__all__ = ["PRESETS", "draw_friction", "N_UNIFORM", "N_NORMAL"]


#: uniforms per episode (``u`` in :func:`draw_friction`) and normals (``z``)
N_UNIFORM = 5
N_NORMAL = 5
COEF_SCALE = np.array([1.0, 1.0, 0.7, 0.7, 0.7])


@njit(cache=True, error_model="numpy")
def draw_friction(preset, u, z, radius, px, py, areas, vx, vy, coef, lam, loads):
    """One episode's hidden friction under ``PRESETS[preset]`` from uniforms ``u`` (N_UNIFORM,)
    and standard normals ``z`` (N_NORMAL,): ``u[0]`` mu, ``u[1:3]`` the centre offset (``hard``)
    or the force and torque scales (``paper``), ``u[3:5]`` finger friction and mass (``hard``);
    ``z`` the log-polynomial coefficients of the pressure field. Writes the field ``coef`` (5,),
    ``lam`` (2,) and the normalised cell loads ``loads`` (K,) (sum 1); returns
    ``(mu, force_scale, torque_scale, mu_f_scale, mass_scale)``."""
    mu, sF, sT, mu_f_scale, mass_scale = 0.5, 1.0, 1.0, 1.0, 1.0
    if preset <= 1:  # none, paper: uniform pressure
        coef[:] = 0.0
        lam[:] = 0.0
        tot = areas.sum()
        for k in range(areas.shape[0]):
            loads[k] = areas[k] / tot
        if preset == 1:
            sF, sT = 0.5 + u[1], 0.5 + u[2]
        return mu, sF, sT, mu_f_scale, mass_scale
    mu = 0.3 + 0.4 * u[0]
    centre = np.zeros(2)
    if preset == 3:  # hard
        r, a = 0.2 * radius * math.sqrt(u[1]), 2 * math.pi * u[2]
        centre[0], centre[1] = r * math.cos(a), r * math.sin(a)
        mu_f_scale, mass_scale = 0.8 + 0.4 * u[3], 0.8 + 0.4 * u[4]
    fit_pressure(z * COEF_SCALE, centre, radius, px, py, areas, vx, vy, coef, lam, loads)
    return mu, sF, sT, mu_f_scale, mass_scale
