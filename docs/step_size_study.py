"""Step-size study behind the default ``physics_dt`` (README "Physics", criterion (f)).

Runs the smooth 2 s open-loop episode of ``tests/test_physics.py`` for 4 presets x 6 seeds at
several physics steps and at a 10x smaller step, and prints the worst position and orientation
difference per step size::

    python docs/step_size_study.py
"""

import numpy as np

from coop_env import CoopPushCore


def smooth_episode(physics_dt: float, preset: str, seed: int) -> np.ndarray:
    core = CoopPushCore(1, preset=preset, task="circle", termination=None, physics_dt=physics_dt)
    core.reset(seed=seed)
    rng = np.random.default_rng(seed)
    phase, freq = rng.uniform(0, 2 * np.pi, (3, 2)), rng.uniform(0.5, 3.0, (3, 2))
    for k in range(200):
        a = np.sin(freq * k * core.cfg.control_dt + phase) * 0.8 - 0.2 * np.array([1.0, 0.0])
        core.step(a[None])
    return core.q[0].copy()


def main() -> None:
    print("physics_dt   worst |dp| (mm)   worst |dtheta| (rad)   (24 episodes: 4 presets x 6 seeds)")
    for h in (0.005, 0.01 / 3, 0.0025, 0.002):
        dp = dth = 0.0
        for preset in ("none", "paper", "pressure", "hard"):
            for seed in range(6):
                a, b = smooth_episode(h, preset, seed), smooth_episode(h / 10, preset, seed)
                dp = max(dp, float(np.hypot(*(a[:2] - b[:2]))) * 1000)
                dth = max(dth, float(abs(a[2] - b[2])))
        print(f"{h * 1000:8.2f} ms   {dp:14.3f}   {dth:20.4f}")


if __name__ == "__main__":
    main()
