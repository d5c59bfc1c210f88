"""Randomisation presets: the hidden support friction of each episode (Section IV; docs/design.md).

Every draw comes from the environment's own seeded generator. A preset is one :class:`Preset`
entry of ``PRESET_REGISTRY`` (data, no code): the ranges of the table friction ``mu``, of the
``paper`` preset's friction force and torque scales ``s_F``, ``s_T``, of the finger friction and
mass scales, whether the support pressure is a random smooth field and how far its centre of
pressure may sit from the centroid.

| preset | pressure | mu | other |
| --- | --- | --- | --- |
| ``none`` | uniform | 0.5 | |
| ``paper`` | uniform | 0.5 | friction force scaled by ``s_F``, torque by ``s_T``, each ~ U[0.5, 1.5] |
| ``pressure`` | random smooth field, centre under the centroid | U[0.3, 0.7] | |
| ``hard`` | random field, centre offset <= 20 % of radius | U[0.3, 0.7] | finger friction, mass x U[0.8, 1.2] |

Adding a preset is one :func:`register_preset` call (see ``docs/adding-a-task.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import Decimal

import numpy as np
from numba import njit

from .friction import fit_field, uniform_loads
from .registry import Names, register

__all__ = ["PRESETS", "PRESET_REGISTRY", "Preset", "register_preset", "draw_friction", "N_UNIFORM",
           "N_NORMAL", "COEF_SCALE", "PRESET_LEN"]


#: uniforms per episode (``u`` in :func:`draw_friction`) and normals (``z``)
N_UNIFORM = 5
N_NORMAL = 5
#: standard deviations of the log-polynomial coefficients of a random field
COEF_SCALE = np.array([1.0, 1.0, 0.7, 0.7, 0.7])
#: layout of :meth:`Preset.vector` (what the compiled reset reads)
(MU, MU_SPAN, FIELD, CENTRE_OFFSET, SF, SF_SPAN, ST, ST_SPAN, MUF, MUF_SPAN, MASS, MASS_SPAN) = range(12)
PRESET_LEN = 12


def _span(lo: float, hi: float) -> float:
    # hi - lo in decimal, so U[0.3, 0.7] draws 0.3 + 0.4 u exactly as written (0.7 - 0.3 != 0.4 in binary)
    return float(Decimal(repr(float(hi))) - Decimal(repr(float(lo))))


@dataclass(frozen=True)
class Preset:
    """One randomisation preset. Ranges are ``(low, high)`` of a uniform draw (``low == high``: fixed).

    Uniforms per episode: ``u[0]`` mu; ``u[1], u[2]`` either the centre of pressure (radius
    ``centre_offset * body radius * sqrt(u[1])``, angle ``2 pi u[2]``) or ``s_F``, ``s_T`` (a preset
    cannot randomise both: they share these uniforms); ``u[3]`` finger friction, ``u[4]`` mass.
    ``field``: the pressure is ``exp(c . phi(r)) (1 + lam . r)`` with ``c ~ N(0, COEF_SCALE^2)``
    (else uniform)."""

    name: str
    doc: str
    mu: tuple[float, float] = (0.5, 0.5)
    field: bool = False
    centre_offset: float = 0.0
    force_scale: tuple[float, float] = (1.0, 1.0)
    torque_scale: tuple[float, float] = (1.0, 1.0)
    mu_f_scale: tuple[float, float] = (1.0, 1.0)
    mass_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Preset name must be a non-empty str, got {self.name!r}")
        for key in ("mu", "force_scale", "torque_scale", "mu_f_scale", "mass_scale"):
            lo, hi = getattr(self, key)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo <= hi):
                raise ValueError(f"Preset {key} must be a range (low, high) with 0 < low <= high, "
                                 f"got {(lo, hi)!r}")
        if not (0.0 <= self.centre_offset < 1.0):
            raise ValueError(f"Preset centre_offset must be in [0, 1) (fraction of the body radius), "
                             f"got {self.centre_offset!r}")
        if self.centre_offset > 0.0 and not self.field:
            raise ValueError("Preset centre_offset > 0 needs field=True (a uniform pressure has its "
                             "centre at the centroid)")
        if self.centre_offset > 0.0 and (self.force_scale[0] != self.force_scale[1]
                                         or self.torque_scale[0] != self.torque_scale[1]):
            raise ValueError("Preset: a random centre of pressure and random force/torque scales share "
                             "the uniforms u[1], u[2]; randomise one of them")

    def vector(self) -> np.ndarray:
        """The float parameters (``PRESET_LEN``,) the compiled reset reads (layout ``MU, MU_SPAN, ...``)."""
        v = [self.mu[0], _span(*self.mu), float(self.field), self.centre_offset]
        for key in ("force_scale", "torque_scale", "mu_f_scale", "mass_scale"):
            lo, hi = getattr(self, key)
            v += [lo, _span(lo, hi)]
        return np.array(v, dtype=float)


#: name -> :class:`Preset`
PRESET_REGISTRY: dict[str, Preset] = {}
#: preset names (live view of ``PRESET_REGISTRY``)
PRESETS = Names(PRESET_REGISTRY)


def register_preset(preset: Preset, replace: bool = False) -> Preset:
    """Add ``preset`` to the registry (``make_config(preset=preset.name)`` then accepts it)."""
    return register(PRESET_REGISTRY, preset, Preset, "preset", replace)


register_preset(Preset("none", "uniform pressure, mu = 0.5"))
register_preset(Preset("paper", "uniform pressure, mu = 0.5, friction force and torque scaled by U[0.5, 1.5] "
                                "each (paper Section IV)", force_scale=(0.5, 1.5), torque_scale=(0.5, 1.5)))
register_preset(Preset("pressure", "random smooth pressure field centred under the centroid, mu ~ U[0.3, 0.7]",
                       mu=(0.3, 0.7), field=True))
register_preset(Preset("hard", "random field with its centre up to 20 % of the radius off the centroid, "
                               "mu ~ U[0.3, 0.7], finger friction and mass x U[0.8, 1.2]",
                       mu=(0.3, 0.7), field=True, centre_offset=0.2, mu_f_scale=(0.8, 1.2),
                       mass_scale=(0.8, 1.2)))


@njit(cache=True, error_model="numpy")
def draw_friction(pv, u, z, polygon, coef, lam, loads, centre):
    """One episode's hidden friction under the preset parameters ``pv`` (:meth:`Preset.vector`)
    from uniforms ``u`` (N_UNIFORM,) and standard normals ``z`` (N_NORMAL,) (the log-polynomial
    coefficients of a random field), on ``polygon = (radius, px, py, areas, vx, vy)`` (the body's
    radius, cells and vertices). Writes the field ``coef`` (5,), ``lam`` (2,), the normalised cell
    loads ``loads`` (K,) (sum 1) and the centre of pressure the field was fitted to ``centre`` (2,);
    returns ``(mu, force_scale, torque_scale, mu_f_scale, mass_scale)``."""
    radius, areas = polygon[0], polygon[3]
    mu = pv[MU] + pv[MU_SPAN] * u[0]
    sF = pv[SF] + pv[SF_SPAN] * u[1]
    sT = pv[ST] + pv[ST_SPAN] * u[2]
    mu_f_scale = pv[MUF] + pv[MUF_SPAN] * u[3]
    mass_scale = pv[MASS] + pv[MASS_SPAN] * u[4]
    centre[:] = 0.0
    if pv[FIELD] == 0.0:
        coef[:] = 0.0
        lam[:] = 0.0
        uniform_loads(areas, loads)
        return mu, sF, sT, mu_f_scale, mass_scale
    if pv[CENTRE_OFFSET] > 0.0:
        r, a = pv[CENTRE_OFFSET] * radius * math.sqrt(u[1]), 2 * math.pi * u[2]
        centre[0], centre[1] = r * math.cos(a), r * math.sin(a)
    attempt = fit_field(z * COEF_SCALE, centre, polygon, coef, lam, loads, 40, True)
    if attempt < 0:
        centre[:] = 0.0  # uniform fallback
    else:
        for _ in range(attempt // 10):
            centre *= 0.5
    return mu, sF, sT, mu_f_scale, mass_scale
