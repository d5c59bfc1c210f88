"""``coop-push rllib``: per-runner seeding, kills at random moments, SIGTERM, resume, and the
run evaluated like any other policy (embedded local Ray on 127.0.0.1)."""

import json
import random
import signal
import time

import numpy as np
import pytest

pytest.importorskip("ray.rllib")

from conftest import TINY_RLLIB, cli, popen, stop  # noqa: E402

from coop_env import make_config  # noqa: E402
from coop_env.rllib_env import env_seed  # noqa: E402
from train.cli import main  # noqa: E402
from train.config.seeds import evaluation_seeds  # noqa: E402
from train.evaluation.protocol import METRICS, evaluate_policy_on_seeds  # noqa: E402
from train.learners.frameworks import policy_source  # noqa: E402
from train.learners.rllib.algorithm import _make_env  # noqa: E402
from train.runs.checkpoint import latest  # noqa: E402

ENV = make_config(max_cycles=50).to_dict()


class Ctx(dict):
    """Stands in for RLlib's EnvContext (a dict with ``worker_index``)."""

    def __init__(self, worker_index, **kw):
        super().__init__(kw)
        self.worker_index = worker_index


def test_env_runners_get_distinct_reproducible_streams():
    seeds = {env_seed(7, w, v) for w in range(4) for v in range(3)}
    assert len(seeds) == 12 and max(seeds) < 2**32
    assert env_seed(7, 1, 0) == env_seed(7, 1, 0) != env_seed(8, 1, 0)

    def first_obs(worker, seed=7):
        env = _make_env(Ctx(worker, env_config=ENV, seed=seed, num_envs=1))
        obs, _ = env.reset(seed=123)  # RLlib's seed is ignored: the env seeds itself
        return np.stack([obs[a] for a in env.possible_agents])

    import train.learners.rllib.algorithm as rl

    rl._INSTANCES.clear()
    a1, b1 = first_obs(1), first_obs(2)
    rl._INSTANCES.clear()
    a2, b2 = first_obs(1), first_obs(2)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(b1, b2)
    assert not np.allclose(a1, b1)


def _wait_for(pred, p, timeout):
    deadline = time.time() + timeout
    while time.time() < deadline and p.poll() is None:
        if pred():
            return True
        time.sleep(0.1)
    return pred()


def _meta(run):
    return json.loads((run / "config.json").read_text()) if (run / "config.json").exists() else None


def test_rllib_kill_sigterm_resume_and_evaluate(tmp_path, capsys):
    run = tmp_path / "indep"
    base = ["--timesteps", "100000", "--checkpoint-freq", "200", "--num-env-runners", "0",
            *TINY_RLLIB]
    # 1. killed (SIGKILL) at a random moment after its first checkpoint
    p = popen(["rllib", "--mode", "independent", "--out", run, *base])
    try:
        assert _wait_for(lambda: _meta(run) is not None, p, 150), stop(p)[1][-3000:]
        time.sleep(random.Random(2).uniform(0.0, 2.0))
    finally:
        out, err = stop(p)
    meta, d = latest(run)
    inner = json.loads((d / "config.json").read_text())
    assert inner["checkpoint"] == meta["checkpoint"] and inner["timesteps_done"] == meta["timesteps_done"]
    assert meta["training"]["framework"] == "rllib" and meta["versions"]["ray"]
    done = meta["timesteps_done"]

    # 2. resumed, then SIGTERM: checkpoint written, exit 128 + 15
    p = popen(["rllib", "--resume", run, "--quiet"])
    try:
        assert _wait_for(lambda: (_meta(run) or {}).get("timesteps_done", 0) > done, p, 150), \
            stop(p)[1][-3000:]
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=60)
    finally:
        out, err = stop(p)
    assert p.returncode == 128 + signal.SIGTERM, err[-3000:]
    meta = _meta(run)
    assert meta["interrupted"] and meta["signal"] == signal.SIGTERM and meta["timesteps_done"] > done

    # 3. evaluated on the same seeds and metrics as the planner (with the unpickling warning)
    assert main(["evaluate", "--policy", str(run), "baseline", "--episodes", "2", "--json"]) == 0
    cap = capsys.readouterr()
    assert "unpickl" in cap.err and "trust" in cap.err
    res = json.loads(cap.out)
    assert res["seeds"] == evaluation_seeds(0, 2)
    assert set(res["results"]) == {"indep", "baseline"}
    assert set(res["results"]["indep"]) == set(res["results"]["baseline"]) == set(METRICS)
    eps = evaluate_policy_on_seeds(policy_source(run), make_config(**meta["env_config"]), [5, 6],
                                   traces=False)["episodes"]
    again = evaluate_policy_on_seeds(policy_source(run), make_config(**meta["env_config"]), [5, 6],
                                     traces=False)["episodes"]
    assert eps == again  # deterministic actions


def test_rllib_checkpoints_by_wall_clock_and_resumes(tmp_path):
    """With a step interval it never reaches, a killed run still has the checkpoint written after
    ``--checkpoint-every-s`` seconds, and ``--resume`` continues from it (batched env runner)."""
    run = tmp_path / "timed"
    p = popen(["rllib", "--mode", "shared", "--out", run, "--timesteps", "1000000", "--checkpoint-freq",
               "1000000", "--checkpoint-every-s", "2", "--num-env-runners", "0", "--env-runner", "batched",
               "--num-envs-per-env-runner", "4", *TINY_RLLIB])
    try:
        assert _wait_for(lambda: _meta(run) is not None, p, 150), stop(p)[1][-3000:]
        first = _meta(run)
        assert _wait_for(lambda: _meta(run)["checkpoint"] != first["checkpoint"], p, 60), stop(p)[1][-3000:]
    finally:
        stop(p)
    meta = _meta(run)
    assert 0 < meta["timesteps_done"] < 1_000_000 and not meta["interrupted"]
    assert meta["training"]["env_runner"] == "batched" and meta["training"]["checkpoint_every_s"] == 2
    done = meta["timesteps_done"]
    rc, _, err = cli(["rllib", "--resume", run, "--timesteps", str(done + 400), "--quiet"], timeout=240)
    assert rc == 0, err[-3000:]
    assert done + 400 <= _meta(run)["timesteps_done"] < done + 400 + 400


def test_rllib_bad_input_fails_fast(tmp_path):
    t0 = time.time()
    rc, _, err = cli(["rllib", "--address", "127.0.0.1:1", "--out", tmp_path / "x"], timeout=60)
    assert rc == 2 and "127.0.0.1:1" in err, err
    assert time.time() - t0 < 30
    rc, _, err = cli(["rllib", "--resume", tmp_path], timeout=60)
    assert rc == 2 and "not a run directory" in err and "config.json" in err, err
    assert not (tmp_path / "x").exists()
