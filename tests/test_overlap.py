"""``overlap``: rollouts collected in a worker process while the learner updates (train/learners/sb3/overlap.py)."""

import copy
import json
import multiprocessing as mp
import shutil

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from coop_env import make_config
from train.config.settings import TrainConfig
from train.learners.sb3.layout import SlotLayout
from train.learners.sb3.networks import build_sb3_policy
from train.learners.sb3.training import train

CFG = make_config(task="circle", preset="pressure", max_cycles=60)


def tiny(mode="centralized", **kw):
    # 4.5 rollouts: learn() collects 5, the last one prefetched like the others
    return TrainConfig(**{**dict(mode=mode, seed=3, timesteps=5 * 8 * 16 - 64, n_envs=8, n_steps=16,
                                 n_minibatches=2, n_epochs=3, eval_freq=0, checkpoint_freq=10_000,
                                 net_arch=[16, 16], overlap=True), **kw})


class Record(BaseCallback):
    """At each rollout's end (before its update): the weights, and the buffer's data."""

    def __init__(self):
        super().__init__()
        self.rollouts = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        rb = self.model.rollout_buffer
        self.rollouts.append({"weights": copy.deepcopy(self.model.policy.state_dict()),
                              "obs": rb.observations.copy(), "actions": rb.actions.copy(),
                              "log_probs": rb.log_probs.copy(), "values": rb.values.copy(),
                              "spaces": (self.model.observation_space, self.model.action_space)})


def _log_prob_and_value(spaces, weights, obs, actions):
    tc = tiny()
    layout = SlotLayout(tc.mode, CFG.n_fingers)
    assert (layout.observation_space, layout.action_space) == spaces
    p = build_sb3_policy(tc, layout)
    p.load_state_dict(weights)
    with th.no_grad():
        v, lp, _ = p.evaluate_actions(th.as_tensor(obs.reshape(-1, obs.shape[-1])),
                                      th.as_tensor(actions.reshape(-1, actions.shape[-1])))
    return lp.numpy().reshape(obs.shape[:2]), v.numpy().reshape(obs.shape[:2])


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("overlap")
    recs = []
    for k in range(2):
        rec = Record()
        train(CFG, tiny(), root / f"run{k}", progress_bar=False, verbose=0, callbacks=[rec])
        recs.append(rec)
    return root, recs


def test_each_update_learns_from_the_rollout_of_the_weights_before_the_last_update(two_runs):
    rollouts = two_runs[1][0].rollouts
    assert len(rollouts) == 5
    for k, r in enumerate(rollouts):
        behaviour = rollouts[max(k - 1, 0)]["weights"]  # rollout k >= 1 ran on the weights of k-1
        lp, _ = _log_prob_and_value(r["spaces"], behaviour, r["obs"], r["actions"])
        np.testing.assert_allclose(r["log_probs"], lp, rtol=1e-4, atol=1e-4)
        # the values GAE used come from the current critic, not the behaviour one
        _, v = _log_prob_and_value(r["spaces"], r["weights"], r["obs"], r["actions"])
        np.testing.assert_allclose(r["values"], v, rtol=1e-4, atol=1e-5)
        if k >= 1:
            lp_now, _ = _log_prob_and_value(r["spaces"], r["weights"], r["obs"], r["actions"])
            assert np.abs(lp_now - r["log_probs"]).max() > 1e-3  # the update changed the policy


def test_overlap_run_is_deterministic_and_complete(two_runs):
    root, recs = two_runs
    for a, b in zip(recs[0].rollouts, recs[1].rollouts, strict=True):
        np.testing.assert_array_equal(a["obs"], b["obs"])
        for key in a["weights"]:
            assert th.equal(a["weights"][key], b["weights"][key]), key
    meta = json.loads((root / "run0" / "config.json").read_text())
    assert meta["timesteps_done"] == 5 * 8 * 16 and meta["training"]["overlap"] is True
    assert meta["worker_rollout_s"] > 0
    assert not mp.active_children()  # the worker stopped with the training


def test_worker_stops_when_the_training_fails(tmp_path):
    class Boom(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= 8 * 16 * 2:
                raise RuntimeError("boom")
            return True

    with pytest.raises(RuntimeError, match="boom"):
        train(CFG, tiny(), tmp_path / "run", progress_bar=False, verbose=0, callbacks=[Boom()])
    assert not mp.active_children()


def test_overlap_must_be_a_bool():
    with pytest.raises(ValueError, match="overlap must be True or False"):
        TrainConfig(overlap="yes")


def test_resume_continues_the_normalization_statistics_in_the_worker(two_runs, tmp_path):
    d = tmp_path / "run"
    shutil.copytree(two_runs[0] / "run0", d)
    with np.load(d / "normalization.npz") as z:
        count0 = float(z["obs_count"])
    first = json.loads((d / "config.json").read_text())
    meta = train(CFG, {**first["training"], "timesteps": 7 * 8 * 16}, d, resume=True,
                 progress_bar=False, verbose=0)
    assert meta["timesteps_done"] == 7 * 8 * 16
    with np.load(d / "normalization.npz") as z:
        # the worker started from the stored statistics: 2 more rollouts of 8 envs x 16 steps
        assert float(z["obs_count"]) == pytest.approx(count0 + 2 * 8 * 16, abs=8)
    assert not mp.active_children()
