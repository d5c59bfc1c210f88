"""Accuracy against cost of the friction quadrature (eq. 1), per quadrature level.

Sliding-and-turning pushes: random constant finger forces on the paper's three contacts that apply a
body force of 1.05-1.4 times the friction limit mu m g in a random direction and a torque of up to 0.3
mu m g x 4 cm, held for ``--push`` s and then released for ``--coast`` s so the body slides, turns and
stops, each on its own random pressure field (the
``hard`` preset's draw: field, centre of pressure off the centroid, mu, mass). Every quadrature level
integrates the same pushes on the same fields (coefficients and centre of pressure given exactly
with ``reset(options=...)``; each level fits the field's tilt on its own cells), at the default
physics step. The reference is quadrature ``--ref`` at a ``--ref-substeps`` times smaller step; a
second, finer one (``--check`` cells, twice as many substeps) bounds the reference's own error.

Printed per level: cells, the displacement error |dp| and turn error |dtheta| of the final pose
against the reference (mean and max over the pushes; the pose is taken relative to the start), the
turn error relative to the turn, and the cost: CPU microseconds per env-step of the serial kernel
under random actions with resets (as ``coop-push bench`` steps the core, one thread, B = 256).
Used by docs/performance.md ("Accuracy against cost")::

    python docs/quadrature_accuracy.py                  # 64 pushes, seed 0
    python docs/quadrature_accuracy.py --json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import coop_env.core as core_module
from coop_env import CoopPushCore

LEVELS = (2, 3, 4, 6, 8, 12, 16, 24)
#: a push's body wrench: force FORCE x mu m g in a random direction, torque within TORQUE x mu m g x 4 cm
FORCE = (1.05, 1.4)
TORQUE = 0.3


def pushes(n: int, seed: int, friction: dict[str, np.ndarray]) -> np.ndarray:
    """``n`` constant pushes (n, N, 2) of finger forces (F_n, F_t) that apply a random body wrench
    (force ``FORCE`` x mu m g in a random direction, torque within ``TORQUE`` x mu m g x 4 cm) for the
    friction ``friction`` of each push: the planner's minimax distribution (eq. 37) of that wrench
    inside 95 % of each push's true finger-friction cone."""
    from baselines import minimax_distribution

    core = CoopPushCore(1)
    rng = np.random.default_rng(seed)
    mg = friction["mu"] * core.cfg.body.mass * friction["mass_scale"] * 9.81
    ang = rng.uniform(0, 2 * np.pi, n)
    force = rng.uniform(*FORCE, n) * mg
    wrench = np.stack([np.cos(ang) * force, np.sin(ang) * force, rng.uniform(-TORQUE, TORQUE, n) * mg * 0.04], 1)
    res = minimax_distribution(core.W, wrench, 0.95 * core.cfg.mu_f * friction["mu_f_scale"])
    if not res.reachable.all():
        raise RuntimeError("a push wrench is not reachable by the grasp")
    return res.forces


def fields(n: int, seed: int, quadratures: list[int]) -> dict[str, np.ndarray]:
    """The hidden friction of ``n`` ``hard``-preset draws (seeded) that every level in ``quadratures``
    can carry (a field whose tilt is positive on its cells; drawn until ``n`` are found)."""
    cores = {q: CoopPushCore(1, preset="hard", quadrature=q) for q in quadratures}
    draw = CoopPushCore(4 * n, preset="hard", quadrature=max(quadratures))
    draw.reset(seed=seed)
    cand = draw.friction_params()
    keep = []
    for j in range(4 * n):
        row = {k: v[j] for k, v in cand.items()}
        try:
            for c in cores.values():
                c.reset(seed=0, options=row)
        except ValueError:  # not positive on some level's cells: skipped
            continue
        keep.append(j)
        if len(keep) == n:
            break
    if len(keep) < n:
        raise RuntimeError(f"only {len(keep)} of {4 * n} drawn fields fit every level")
    return {k: v[keep] for k, v in cand.items()}


def run(quadrature: int, forces: np.ndarray, friction: dict[str, np.ndarray], seed: int, push_s: float,
        coast_s: float, substeps: int | None = None) -> np.ndarray:
    """Final pose change (n, 3) (displacement x, y and turn) of every push at ``quadrature``."""
    n = forces.shape[0]
    kw = {} if substeps is None else {"physics_dt": 0.01 / substeps}
    c = CoopPushCore(n, preset="hard", quadrature=quadrature, termination=None, max_cycles=10**6, **kw)
    c.reset(seed=seed, options=friction)
    q0 = c.q.copy()
    steps_push, steps_coast = round(push_s / c.cfg.control_dt), round(coast_s / c.cfg.control_dt)
    zero = np.zeros_like(forces)
    for k in range(steps_push + steps_coast):
        c.step_forces(forces if k < steps_push else zero)
    return c.q - q0


def cost_us(quadrature: int, B: int = 256, steps: int = 60) -> float:
    """CPU microseconds per env-step of the serial step kernel (random actions, done envs reset)."""
    old = core_module.PARALLEL_MIN_BATCH
    core_module.PARALLEL_MIN_BATCH = 10**9  # serial kernels: one thread, a CPU-time figure
    try:
        c = CoopPushCore(B, quadrature=quadrature)
        c.reset(seed=0)
        rng = np.random.default_rng(0)
        pool = [rng.uniform(-1, 1, (B, c.n_fingers, 2)) for _ in range(8)]
        for i in range(10):
            c.step(pool[i % 8])
            c.reset(env_ids=np.flatnonzero(c.done))
        times = []
        for i in range(steps):
            t0 = time.thread_time()
            c.step(pool[i % 8])
            times.append(time.thread_time() - t0)
            c.reset(env_ids=np.flatnonzero(c.done))
        return float(np.median(times)) * 1e6 / B
    finally:
        core_module.PARALLEL_MIN_BATCH = old


def errors(dq: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    dp = np.hypot(dq[:, 0] - ref[:, 0], dq[:, 1] - ref[:, 1]) * 1e3
    dth = np.abs(dq[:, 2] - ref[:, 2]) * 1e3
    rel = dth / np.maximum(np.abs(ref[:, 2]) * 1e3, 1e-9) * 100
    return {"dp_mean_mm": float(dp.mean()), "dp_max_mm": float(dp.max()), "dtheta_mean_mrad": float(dth.mean()),
            "dtheta_max_mrad": float(dth.max()), "dtheta_rel_mean_percent": float(rel.mean())}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pushes", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--push", type=float, default=1.5, help="seconds of pushing")
    p.add_argument("--coast", type=float, default=0.5, help="seconds of coasting after the push")
    p.add_argument("--ref", type=int, default=32, help="quadrature of the reference (3 ref^2 cells)")
    p.add_argument("--ref-substeps", type=int, default=50, help="physics steps per 10 ms control step")
    p.add_argument("--check", type=int, default=48, help="quadrature of the finer check of the reference")
    p.add_argument("--levels", type=int, nargs="*", default=list(LEVELS))
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    friction = fields(a.pushes, a.seed, [*a.levels, a.ref, a.check])
    forces = pushes(a.pushes, a.seed, friction)
    ref = run(a.ref, forces, friction, a.seed, a.push, a.coast, a.ref_substeps)
    check = run(a.check, forces, friction, a.seed, a.push, a.coast, 2 * a.ref_substeps)
    out = {"pushes": a.pushes, "seed": a.seed, "push_s": a.push, "coast_s": a.coast,
           "reference": {"quadrature": a.ref, "cells": 3 * a.ref**2, "substeps": a.ref_substeps},
           "check": {"quadrature": a.check, "cells": 3 * a.check**2, "substeps": 2 * a.ref_substeps,
                     **errors(ref, check)},
           "displacement_mean_mm": float(np.hypot(ref[:, 0], ref[:, 1]).mean() * 1e3),
           "turn_mean_rad": float(np.abs(ref[:, 2]).mean()), "levels": []}
    for q in a.levels:
        dq = run(q, forces, friction, a.seed, a.push, a.coast)
        out["levels"].append({"quadrature": q, "cells": 3 * q * q, **errors(dq, ref), "cost_us": cost_us(q)})
    if a.json:
        print(json.dumps(out, indent=1))
        return
    r, c = out["reference"], out["check"]
    print(f"{a.pushes} pushes (seed {a.seed}): mean displacement {out['displacement_mean_mm']:.0f} mm, mean turn "
          f"{out['turn_mean_rad']:.2f} rad; reference quadrature {r['quadrature']} ({r['cells']} cells, "
          f"{r['substeps']} substeps); its distance to quadrature {c['quadrature']} ({c['cells']} cells, "
          f"{c['substeps']} substeps): {c['dp_max_mm']:.3f} mm, {c['dtheta_max_mrad']:.3f} mrad (max)")
    print(f"{'quadrature':>10} {'cells':>6} {'|dp| mean':>10} {'max':>7} {'|dth| mean':>11} {'max':>7} "
          f"{'turn err':>9} {'us/env-step':>12}")
    for lv in out["levels"]:
        print(f"{lv['quadrature']:>10} {lv['cells']:>6} {lv['dp_mean_mm']:>8.2f}mm {lv['dp_max_mm']:>7.2f} "
              f"{lv['dtheta_mean_mrad']:>8.2f}mrd {lv['dtheta_max_mrad']:>7.2f} {lv['dtheta_rel_mean_percent']:>8.2f}% "
              f"{lv['cost_us']:>12.2f}")


if __name__ == "__main__":
    main()
