"""Golden rollouts: the batched core reproduces recorded rollouts bit for bit.

``tests/data/golden.npz`` holds short random-action rollouts of every task and preset (B = 4,
serial kernels; one B = 70 rollout for the threaded ones), with episode ends reset in place, as the
code produced them when the file was written. A refactoring that keeps the arithmetic must keep
every recorded number. Regenerate (only after an intended change of behaviour, saying why) with
``python tests/test_golden.py --write``.

The numbers depend on the compiled float32 cell sums (``fastmath``), so a machine with other SIMD
widths may round differently: on the recorded CPU (``cpu`` in the file, LLVM's host CPU name) the
check is exact; on another CPU the discrete outcomes (episode-end flags) must match exactly and the
numbers to float32 rounding of a 50-step rollout.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import llvmlite.binding as llvm
import numpy as np
import pytest

from coop_env import CoopPushCore

DATA = Path(__file__).parent / "data" / "golden.npz"
TASKS = ("paper", "circle", "figure8", "line", "random", "hold")
PRESETS = ("none", "paper", "pressure", "hard")
STEPS = 50
CASES = [(task, preset, 4) for task in TASKS for preset in PRESETS] + [("circle", "hard", 70)]


def _case_name(task: str, preset: str, B: int) -> str:
    return f"{task}-{preset}-{B}"


def rollout(task: str, preset: str, B: int) -> dict[str, np.ndarray]:
    """Random-action rollout with in-place resets of finished envs; returns the recorded arrays:
    per-step rewards and flags, the friction draws after the first reset, a subsample of the
    observations and states, and a SHA-256 of every observation, state and info array."""
    seed = (TASKS.index(task) * 10 + PRESETS.index(preset)) * 7 + B
    core = CoopPushCore(B, task=task, preset=preset, max_cycles=20,
                        termination={"pos": 0.15, "theta": 1.0})
    rng = np.random.default_rng(seed)
    h = hashlib.sha256()
    obs = core.reset(seed=seed)
    h.update(obs.tobytes())
    fric = np.concatenate([core.mu, core.sF, core.sT, core.mu_f_true, core.mass, core.inertia,
                           core.cw[:, ::7].ravel()])
    rew, flags, obs_sub, state_sub = [], [], [], []
    for k in range(STEPS):
        obs, r, term, trunc, info = core.step(rng.uniform(-1.2, 1.2, (B, 3, 2)))
        st = core.state()
        h.update(obs.tobytes())
        h.update(st.tobytes())
        for key in sorted(info):
            h.update(np.ascontiguousarray(info[key]).tobytes())
        rew.append(r.copy())
        flags.append(term.astype(np.int8) + 2 * trunc.astype(np.int8))
        if k % 10 == 9:
            obs_sub.append(obs[:4].copy())
            state_sub.append(st[:4].copy())
        done = term | trunc
        if done.any():
            obs = core.reset(env_ids=done)
            h.update(obs.tobytes())
    return {"rew": np.array(rew)[:, :4], "flags": np.array(flags)[:, :4], "fric": fric[:200],
            "obs": np.array(obs_sub), "state": np.array(state_sub),
            "sha": np.frombuffer(h.digest(), dtype=np.uint8)}


def _write() -> None:
    out = {}
    for case in CASES:
        for key, val in rollout(*case).items():
            out[f"{_case_name(*case)}/{key}"] = val
    out["cpu"] = np.array(llvm.get_host_cpu_name())
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **out)
    print(f"wrote {DATA} ({DATA.stat().st_size} bytes)")


@pytest.fixture(scope="module")
def golden():
    with np.load(DATA) as f:
        return dict(f)


@pytest.mark.parametrize("case", CASES, ids=[_case_name(*c) for c in CASES])
def test_rollout_reproduces_the_recorded_one_bit_for_bit(case, golden):
    got = rollout(*case)
    name = _case_name(*case)
    if str(golden["cpu"]) != llvm.get_host_cpu_name():  # other SIMD rounding: same outcomes, close numbers
        np.testing.assert_array_equal(got["flags"], golden[f"{name}/flags"], err_msg=f"{name}: flags")
        for key in ("fric", "rew", "obs", "state"):
            np.testing.assert_allclose(got[key], golden[f"{name}/{key}"], rtol=1e-4, atol=1e-4,
                                       err_msg=f"{name}: {key}")
        return
    for key in ("fric", "rew", "flags", "obs", "state"):
        np.testing.assert_array_equal(got[key], golden[f"{name}/{key}"], err_msg=f"{name}: {key}")
    assert bytes(got["sha"]) == bytes(golden[f"{name}/sha"]), f"{name}: observations/states/infos differ"


def test_rollouts_end_episodes_and_differ_between_cases(golden):
    # the recording exercises terminations, truncations and partial resets
    flags = np.concatenate([golden[f"{_case_name(*c)}/flags"].ravel() for c in CASES])
    assert (flags == 1).any() and (flags == 2).any()
    shas = {bytes(golden[f"{_case_name(*c)}/sha"]) for c in CASES}
    assert len(shas) == len(CASES)


if __name__ == "__main__":
    if "--write" in sys.argv:
        _write()
