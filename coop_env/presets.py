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

from .friction import PressureField, Quadrature, random_pressure, uniform_pressure
from .geometry import Body

PRESETS = ("none", "paper", "pressure", "hard")

__all__ = ["PRESETS", "FrictionDraw", "draw_friction"]


@dataclass(frozen=True)
class FrictionDraw:
    """One episode's hidden parameters."""

    mu: float
    field: PressureField
    force_scale: float = 1.0
    torque_scale: float = 1.0
    mu_f_scale: float = 1.0
    mass_scale: float = 1.0


def draw_friction(preset: str, body: Body, quad: Quadrature, rng: np.random.Generator) -> FrictionDraw:
    """Draw the support friction for one episode under ``preset``."""
    if preset == "none":
        return FrictionDraw(0.5, uniform_pressure(body))
    if preset == "paper":
        sf, st = rng.uniform(0.5, 1.5, size=2)
        return FrictionDraw(0.5, uniform_pressure(body), float(sf), float(st))
    if preset == "pressure":
        mu = rng.uniform(0.3, 0.7)
        return FrictionDraw(float(mu), random_pressure(body, quad, rng))
    if preset == "hard":
        mu = rng.uniform(0.3, 0.7)
        r = 0.2 * body.radius * np.sqrt(rng.uniform())
        a = rng.uniform(0, 2 * np.pi)
        field = random_pressure(body, quad, rng, centre=np.array([r * np.cos(a), r * np.sin(a)]))
        muf, ms = rng.uniform(0.8, 1.2, size=2)
        return FrictionDraw(float(mu), field, mu_f_scale=float(muf), mass_scale=float(ms))
    raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
