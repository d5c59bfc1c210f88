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

A preset also carries its held-out ranges (``Preset.ood``): the friction of the ``ood`` evaluation
split (``coop-push evaluate --split ood``), outside every draw of the preset. A preset that gives none
is held out on :data:`DEFAULT_OOD` (table friction and centre of pressure), provided that lies
outside its draws; otherwise asking for its ``ood`` split is a ``ValueError`` naming the preset.

| preset | held out (``ood``) |
| --- | --- |
| ``none``, ``pressure`` | :data:`DEFAULT_OOD`: ``mu`` in [0.15, 0.3] or [0.7, 0.9], centre 0.25-0.35 radii |
| ``paper`` | ``s_F``, ``s_T`` in [0.3, 0.45] or [1.6, 1.8], centre 0.25-0.35 radii (``mu`` kept) |
| ``hard`` | :data:`DEFAULT_OOD`, finger friction and mass scales in [0.65, 0.75] or [1.25, 1.35] |

Adding a preset is one :func:`register_preset` call (see ``docs/adding-a-task.md``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from dataclasses import field as _field
from decimal import Decimal
from typing import Any

import numpy as np
from numba import njit

from .friction import fit_field, uniform_loads
from .registry import Names, Registry

__all__ = ["PRESETS", "PRESET_REGISTRY", "Preset", "register_preset", "draw_friction", "N_UNIFORM",
           "N_NORMAL", "COEF_SCALE", "PRESET_LEN", "OOD_OPTIONS", "DEFAULT_OOD"]


#: uniforms per episode (``u`` in :func:`draw_friction`) and normals (``z``)
N_UNIFORM = 5
N_NORMAL = 5
#: standard deviations of the log-polynomial coefficients of a random field
COEF_SCALE = np.array([1.0, 1.0, 0.7, 0.7, 0.7])
#: layout of :meth:`Preset.vector` (what the compiled reset reads)
(MU, MU_SPAN, FIELD, CENTRE_OFFSET, SF, SF_SPAN, ST, ST_SPAN, MUF, MUF_SPAN, MASS, MASS_SPAN) = range(12)
PRESET_LEN = 12


#: the options a preset's held-out ranges may set (keys of ``CoopPushCore.reset(options=...)``) -> the
#: preset field whose draws they must avoid; ``pressure_centre`` is a fraction of the body radius
OOD_OPTIONS: dict[str, str] = {"mu": "mu", "pressure_centre": "centre_offset", "force_scale": "force_scale",
                               "torque_scale": "torque_scale", "mu_f_scale": "mu_f_scale",
                               "mass_scale": "mass_scale"}
#: the held-out ranges of a preset that gives none: option -> intervals (one is picked per episode)
DEFAULT_OOD: dict[str, tuple[tuple[float, float], ...]] = {"mu": ((0.15, 0.3), (0.7, 0.9)),
                                                           "pressure_centre": ((0.25, 0.35),)}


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
    (else uniform).

    ``ood``: the held-out ranges of the ``ood`` evaluation split, option (:data:`OOD_OPTIONS`) ->
    intervals ``((low, high), ...)``, each outside this preset's draws of that option (it may touch
    them); ``pressure_centre`` is one interval of fractions of the body radius. ``None``: the
    :data:`DEFAULT_OOD` ranges (:meth:`held_out`)."""

    name: str
    doc: str
    mu: tuple[float, float] = (0.5, 0.5)
    field: bool = False
    centre_offset: float = 0.0
    force_scale: tuple[float, float] = (1.0, 1.0)
    torque_scale: tuple[float, float] = (1.0, 1.0)
    mu_f_scale: tuple[float, float] = (1.0, 1.0)
    mass_scale: tuple[float, float] = (1.0, 1.0)
    ood: Mapping[str, Sequence[tuple[float, float]]] | None = _field(default=None, hash=False)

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
        if self.ood is not None:
            object.__setattr__(self, "ood", self._checked_ood(self.ood, "ood"))

    def _drawn(self, option: str) -> tuple[float, float]:
        """The range this preset draws ``option`` from (``pressure_centre``: its offset, radii)."""
        if option == "pressure_centre":
            return 0.0, self.centre_offset if self.field else 0.0
        return getattr(self, OOD_OPTIONS[option])

    def _checked_ood(self, ood: Any, what: str) -> dict[str, tuple[tuple[float, float], ...]]:
        """``ood`` as ``{option: ((low, high), ...)}``, each interval outside the draws, else ``ValueError``."""
        if not isinstance(ood, Mapping) or not ood:
            raise ValueError(f"Preset {self.name!r}: {what} must be a non-empty dict option -> intervals, "
                             f"options {tuple(OOD_OPTIONS)}, got {ood!r}")
        out = {}
        for option, intervals in ood.items():
            if option not in OOD_OPTIONS:
                raise ValueError(f"Preset {self.name!r}: {what} option {option!r} is not one of {tuple(OOD_OPTIONS)}")
            try:
                ivs = tuple((float(lo), float(hi)) for lo, hi in intervals)
            except (TypeError, ValueError):
                raise ValueError(f"Preset {self.name!r}: {what}[{option!r}] must be intervals ((low, high), ...), "
                                 f"got {intervals!r}") from None
            if not ivs or not all(math.isfinite(hi) and 0.0 < lo < hi for lo, hi in ivs):
                raise ValueError(f"Preset {self.name!r}: {what}[{option!r}] must be intervals 0 < low < high, "
                                 f"got {intervals!r}")
            if option == "pressure_centre" and (len(ivs) != 1 or ivs[0][1] >= 1.0):
                raise ValueError(f"Preset {self.name!r}: {what}['pressure_centre'] must be one interval of "
                                 f"fractions of the body radius below 1, got {intervals!r}")
            lo_d, hi_d = self._drawn(option)
            for lo, hi in ivs:
                if not (hi <= lo_d or lo >= hi_d):
                    raise ValueError(f"Preset {self.name!r}: {what}[{option!r}] interval [{lo:g}, {hi:g}] meets "
                                     f"the preset's own draws [{lo_d:g}, {hi_d:g}] (field "
                                     f"{OOD_OPTIONS[option]!r}); held-out values must lie outside them")
            out[option] = ivs
        return out

    def held_out(self) -> dict[str, tuple[tuple[float, float], ...]]:
        """The held-out ranges of the ``ood`` split: :attr:`ood`, or for a preset that gives none
        :data:`DEFAULT_OOD` if it lies outside the preset's draws (``ValueError`` naming the preset
        and the field to give otherwise)."""
        if self.ood is not None:
            return dict(self.ood)
        try:
            return self._checked_ood(DEFAULT_OOD, "the default held-out range (DEFAULT_OOD)")
        except ValueError as exc:
            raise ValueError(f"{exc}; give preset {self.name!r} its own held-out ranges: "
                             f"Preset(..., ood={{option: ((low, high), ...)}}) (docs/adding-a-task.md)") from None

    def vector(self) -> np.ndarray:
        """The float parameters (``PRESET_LEN``,) the compiled reset reads (layout ``MU, MU_SPAN, ...``)."""
        v = [self.mu[0], _span(*self.mu), float(self.field), self.centre_offset]
        for key in ("force_scale", "torque_scale", "mu_f_scale", "mass_scale"):
            lo, hi = getattr(self, key)
            v += [lo, _span(lo, hi)]
        return np.array(v, dtype=float)


#: name -> :class:`Preset` (reading it loads the installed plugins first: :mod:`coop_env.plugins`)
PRESET_REGISTRY: Registry[Preset] = Registry("preset", Preset)
#: preset names (live view of ``PRESET_REGISTRY``)
PRESETS = Names(PRESET_REGISTRY)


def register_preset(preset: Preset, replace: bool = False) -> Preset:
    """Add ``preset`` to the registry (``make_config(preset=preset.name)`` then accepts it, in this
    process; in every process when called by an installed plugin, :mod:`coop_env.plugins`)."""
    return PRESET_REGISTRY.register(preset, replace)


_SCALES_OUT = ((0.3, 0.45), (1.6, 1.8))  # paper's s_F, s_T held out (drawn in [0.5, 1.5])
_BODY_OUT = ((0.65, 0.75), (1.25, 1.35))  # hard's finger friction and mass scales held out ([0.8, 1.2])
register_preset(Preset("none", "uniform pressure, mu = 0.5"))
register_preset(Preset("paper", "uniform pressure, mu = 0.5, friction force and torque scaled by U[0.5, 1.5] "
                                "each (paper Section IV)", force_scale=(0.5, 1.5), torque_scale=(0.5, 1.5),
                       ood={"force_scale": _SCALES_OUT, "torque_scale": _SCALES_OUT,
                            "pressure_centre": DEFAULT_OOD["pressure_centre"]}))
register_preset(Preset("pressure", "random smooth pressure field centred under the centroid, mu ~ U[0.3, 0.7]",
                       mu=(0.3, 0.7), field=True))
register_preset(Preset("hard", "random field with its centre up to 20 % of the radius off the centroid, "
                               "mu ~ U[0.3, 0.7], finger friction and mass x U[0.8, 1.2]",
                       mu=(0.3, 0.7), field=True, centre_offset=0.2, mu_f_scale=(0.8, 1.2),
                       mass_scale=(0.8, 1.2), ood={**DEFAULT_OOD, "mu_f_scale": _BODY_OUT, "mass_scale": _BODY_OUT}))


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
