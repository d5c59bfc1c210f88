"""``coop-push render``: write a short video of a random or zero policy.

    coop-push render --task figure8 --preset hard --policy random --seconds 3 --out run.gif
    coop-push render --task hold --pressure --out hold.mp4      # mp4 needs imageio-ffmpeg

A GIF always works (Pillow); an MP4 needs the ``imageio-ffmpeg`` package
(``pip install "imageio[ffmpeg]"``). Episodes that end early are restarted (same stream).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v2 as imageio
import numpy as np

import coop_env
from coop_env.config import add_env_arguments, env_kwargs_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_env_arguments(parser, exclude=("render_pressure",))  # --pressure below
    parser.add_argument("--policy", choices=("random", "zero"), default="random",
                        help="random: uniform actions from the seeded action space; zero: all "
                             "actions 0 (half of F_max along each normal, no tangential force)")
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds")
    parser.add_argument("--out", required=True, help="output file, .gif or .mp4")
    parser.add_argument("--pressure", action="store_true",
                        help="draw the pressure distribution as a heat map")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fps", type=float, default=25.0, help="video frame rate")


def _check_writer(out: Path) -> None:
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise ValueError(f"--out must end in .gif or .mp4, got {out.name!r}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401  # imageio-ffmpeg: only for mp4, checked before rendering
        except ImportError:
            raise RuntimeError("writing .mp4 needs the imageio-ffmpeg package: "
                               "pip install 'imageio[ffmpeg]' (or write a .gif)") from None


def render_video(config: dict, out: Path, policy: str = "random", seconds: float = 3.0,
                 seed: int = 0, fps: float = 25.0, pressure: bool = False) -> int:
    """Simulate ``seconds`` under ``policy`` and write every ``1/fps`` s a frame to ``out``.
    Returns the number of frames written."""
    _check_writer(out)
    if seconds <= 0 or fps <= 0:
        raise ValueError(f"--seconds and --fps must be positive, got {seconds}, {fps}")
    env = coop_env.parallel_env(**{**config, "render_mode": "rgb_array",
                                   "render_pressure": pressure})
    dt = env.cfg.control_dt
    every = max(1, round(1.0 / (fps * dt)))
    n_steps = max(1, round(seconds / dt))
    env.reset(seed=seed)
    for i, a in enumerate(env.possible_agents):
        env.action_space(a).seed(seed + i)
    frames = [env.render()]
    for k in range(1, n_steps + 1):
        if not env.agents:
            env.reset()
        if policy == "zero":
            actions = {a: np.zeros(2, np.float32) for a in env.agents}
        else:
            actions = {a: env.action_space(a).sample() for a in env.agents}
        env.step(actions)
        if k % every == 0:
            frames.append(env.render())
    env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        imageio.mimsave(out, frames, duration=1000.0 * every * dt, loop=0)
    else:
        imageio.mimsave(out, frames, fps=1.0 / (every * dt), macro_block_size=8)  # 600 px frames
    return len(frames)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    try:
        n = render_video(env_kwargs_from_args(args), out, args.policy, args.seconds, args.seed,
                         args.fps, args.pressure)
    except (ValueError, RuntimeError) as exc:
        print(f"error: {exc}")
        return 2
    print(f"wrote {out} ({n} frames)")
    return 0
