"""``coop-push check``: run the PettingZoo and Gymnasium API checkers on one configuration.

Prints one ``PASS``/``FAIL`` line per check and returns 0 when every check passes::

    coop-push check --task figure8 --preset hard
    coop-push check --config '{"contacts": [{"edge": 0, "s": 0.3}, ...]}'
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import re
import time
import traceback
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test

import coop_env
from coop_env.config import add_env_arguments, env_kwargs_from_args


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_env_arguments(parser)  # every keyword of coop_env.config.FIELDS
    parser.add_argument("--cycles", type=int, default=200,
                        help="steps per episode in the API tests (default 200)")
    parser.add_argument("--show", action="store_true",
                        help="open real windows for the human render mode (default: SDL dummy)")


def _checks(config: dict[str, Any], cycles: int) -> list[tuple[str, Callable[[], None]]]:
    class _Module:
        """``max_cycles_test`` wants a module; this one carries the configuration."""

        @staticmethod
        def env(**kw: Any):
            return coop_env.env(**{**config, **kw})

        @staticmethod
        def parallel_env(**kw: Any):
            return coop_env.parallel_env(**{**config, **kw})

    def render_fn(render_mode: str | None = None):
        return coop_env.env(**{**config, "render_mode": render_mode})

    return [
        ("parallel_api_test", lambda: parallel_api_test(coop_env.parallel_env(**config),
                                                        num_cycles=cycles)),
        ("api_test", lambda: api_test(coop_env.env(**config), num_cycles=cycles)),
        ("render_test", lambda: render_test(render_fn)),
        ("max_cycles_test", lambda: max_cycles_test(_Module)),
        ("gymnasium check_env", lambda: check_env(gym.make("CoopPush-v0", **config).unwrapped)),
    ]


#: warnings every configuration raises by design (unbounded observation Box)
_EXPECTED = ("infinity", "render_mode=None")


def run(args: argparse.Namespace) -> int:
    if not getattr(args, "show", False):
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    try:
        config = env_kwargs_from_args(args)
        coop_env.make_config(**config)  # configuration errors: one clear message, no checks
    except ValueError as exc:
        print(f"FAIL configuration: {exc}")
        return 2
    print(f"coop-push check: {json.dumps(config) if config else 'default configuration'}")
    failed = 0
    checks = _checks(config, args.cycles)
    for name, fn in checks:
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                with contextlib.redirect_stdout(io.StringIO()):
                    fn()
                status, detail = "PASS", ""
            except Exception as exc:  # report every checker's failure, keep going
                failed += 1
                status = "FAIL"
                detail = f": {type(exc).__name__}: {exc}"
                if os.environ.get("COOP_PUSH_DEBUG"):
                    traceback.print_exc()
        notes = sorted({re.sub(r"\x1b\[[0-9;]*m", "", str(w.message)).strip() for w in caught
                        if not any(e in str(w.message) for e in _EXPECTED)})
        print(f"{status} {name} ({time.perf_counter() - t0:.2f} s){detail}")
        for n in notes[:5]:
            print(f"     warning: {n[:200]}")
    print(f"{len(checks) - failed}/{len(checks)} checks passed")
    return 0 if failed == 0 else 1
