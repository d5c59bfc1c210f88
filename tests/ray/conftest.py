"""Helpers of the Ray tests: run ``coop-push`` in a subprocess with a deadline."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def pytest_configure(config):
    config.addinivalue_line("markers", "multinode: starts a two-node Ray cluster on 127.0.0.1")


def cli(args, timeout=240, **kw):
    """``coop-push ARGS`` in a subprocess (its own process group), killed after ``timeout`` s."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1", "RAY_DEDUP_LOGS": "0"}
    env.pop("RAY_ADDRESS", None)
    p = subprocess.Popen([sys.executable, "-m", "train.cli", *map(str, args)], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, **kw)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        pytest.fail(f"coop-push {' '.join(map(str, args))} did not finish in {timeout} s\n{err[-3000:]}")
    return p.returncode, out, err


def popen(args):
    """``coop-push ARGS`` started in the background (its own process group)."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("RAY_ADDRESS", None)
    return subprocess.Popen([sys.executable, "-m", "train.cli", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def stop(p):
    """Kill a background ``coop-push`` process group if it is still running."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    out, err = p.communicate()
    return out, err


#: the smallest useful RLlib and SB3 runs (flags of coop-push rllib / train)
TINY_RLLIB = ["--max-cycles", "50", "--train-batch-size", "200", "--minibatch-size", "100",
              "--n-epochs", "1", "--net-arch", "16,16", "--quiet"]
TINY_SB3 = ["--max-cycles", "50", "--n-envs", "2", "--n-steps", "50", "--n-minibatches", "2",
            "--n-epochs", "1", "--net-arch", "16,16", "--eval-freq", "0", "--no-progress", "--quiet"]
