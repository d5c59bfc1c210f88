"""The LSTM policies (``recurrent``, sb3-contrib's RecurrentPPO): the settings they refuse, training,
checkpoint and resume, the trained policy against ``RecurrentPPO.predict``, evaluate and compare."""

import json

import numpy as np
import pytest

from coop_env import CoopPushCore, make_config
from train.cli import main
from train.config.methods import method, method_of
from train.config.settings import TrainConfig
from train.learners.frameworks import load_policy
from train.learners.process import training_threads
from train.learners.sb3.checkpoint import MODEL, VECNORMALIZE
from train.learners.sb3.trained import RecurrentTrainedPolicy
from train.learners.sb3.training import train
from train.learners.sb3.vec_env import CoopPushVecEnv

#: short episodes, so that a test window holds several and every LSTM state is reset a few times
CFG = dict(task="circle", preset="pressure", max_cycles=24)
TINY = dict(seed=2, timesteps=256, n_envs=2, n_steps=32, n_minibatches=2, n_epochs=2, eval_freq=128,
            eval_episodes=2, checkpoint_freq=128, net_arch=[16, 16], lstm_hidden_size=8)


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """One torch thread, as the trainings run (on a busy machine more threads stall the LSTM's passes)."""
    with training_threads(1, 1):
        yield


def tiny(name, **kw):
    return TrainConfig(**{**method(name).fields(), **TINY, **kw})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """shared-lstm through ``train``, centralized-lstm through ``coop-push train --method``, then
    resumed to twice its steps."""
    root = tmp_path_factory.mktemp("recurrent")
    out = {"shared": root / "shared-lstm"}
    train(make_config(**CFG), tiny("shared-lstm"), out["shared"], progress_bar=False, verbose=0)
    out["ctde"] = root / "ctde-lstm"
    train(make_config(**CFG), tiny("ctde-lstm"), out["ctde"], progress_bar=False, verbose=0)
    out["centralized"] = root / "centralized-lstm"
    flags = ["--max-cycles", "24", "--n-envs", "2", "--n-steps", "32", "--n-minibatches", "2", "--n-epochs", "2",
             "--net-arch", "16,16", "--lstm-hidden-size", "8", "--eval-freq", "128", "--eval-episodes", "2",
             "--checkpoint-freq", "128", "--no-progress", "--quiet"]
    assert main(["train", "--method", "centralized-lstm", "--seed", "2", "--timesteps", "256", *flags,
                 "--out", str(out["centralized"])]) == 0
    out["rows_before_resume"] = (out["centralized"] / "eval_log.csv").read_text().splitlines()
    assert main(["train", "--resume", str(out["centralized"]), "--timesteps", "512", "--no-progress",
                 "--quiet"]) == 0
    return out


@pytest.mark.parametrize("bad, name", [(dict(mode="independent"), "mode"), (dict(residual=True), "residual"),
                                       (dict(mode="centralized", action="wrench"), "action"),
                                       (dict(overlap=True), "overlap"), (dict(fast_update=True), "fast_update"),
                                       (dict(lstm_hidden_size=0), "lstm_hidden_size")])
def test_recurrent_refuses_what_it_cannot_do(bad, name):
    with pytest.raises(ValueError, match=name):
        TrainConfig(**{"recurrent": True, "fast_update": False, **bad})
    assert not TrainConfig().recurrent  # off by default


def test_methods_name_the_recurrent_runs(runs):
    for mode in ("shared", "ctde", "centralized"):
        m = method(f"{mode}-lstm")
        assert m.fields() == {"mode": mode, "action": "finger", "residual": False, "recurrent": True,
                              "fast_update": False}
        assert "--recurrent" in m.flags and "--no-fast-update" in m.flags
        meta = json.loads((runs[mode] / "config.json").read_text())
        assert meta["training"]["recurrent"] and meta["training"]["lstm_hidden_size"] == 8
        assert method_of(meta["training"]).name == f"{mode}-lstm"
        assert meta["versions"]["sb3_contrib"]
    assert method_of(TrainConfig(mode="centralized").to_dict()).name == "centralized"


def test_checkpoint_and_resume(runs):
    d = runs["centralized"]
    meta = json.loads((d / "config.json").read_text())
    assert meta["timesteps_done"] >= 512 and not meta["interrupted"]
    rows, before = (d / "eval_log.csv").read_text().splitlines(), runs["rows_before_resume"]
    assert rows[: len(before)] == before and len(rows) > len(before)  # the log kept and continued
    steps = [int(r.split(",")[0]) for r in rows[1:]]
    assert steps == sorted(steps) and steps[-1] >= 512
    assert [p.name for p in (d / "tb").iterdir()] == ["PPO_1"]  # the same TensorBoard run


def test_lstm_policy_runs_sequences_as_sb3_contrib_does():
    """LstmPolicy's one LSTM call per sequence gives sb3-contrib's outputs, states and gradients
    (its loop over the steps) on the minibatches of a rollout with episode starts inside."""
    import torch as th
    from sb3_contrib.ppo_recurrent import MlpLstmPolicy

    from train.learners.sb3.networks import LstmPolicy, policy_class, policy_kwargs
    from train.learners.sb3.recurrent import RecurrentLeanPPO
    from train.learners.sb3.venvs import build_training_venv

    tc = tiny("centralized-lstm", n_envs=4)
    venv0, venv = build_training_venv(make_config(**{**CFG, "max_cycles": 10}), tc, 3)
    model = RecurrentLeanPPO(policy_class(venv0.layout, True), venv, n_steps=32, batch_size=40, n_epochs=1,
                             policy_kwargs=policy_kwargs(tc, venv0.layout), device="cpu", seed=3)
    assert isinstance(model.policy, LstmPolicy)
    model.learn(128)
    lstm, compared = model.policy.lstm_actor, 0
    for batch in model.rollout_buffer.get(40):
        x = model.policy.extract_features(batch.observations)
        out = []
        for run in (LstmPolicy._process_sequence, MlpLstmPolicy._process_sequence):
            lstm.zero_grad()
            y, (h, c) = run(x, batch.lstm_states.pi, batch.episode_starts, lstm)
            (y.square().sum() + h.sum() + c.sum()).backward()
            out.append([y.detach(), h.detach(), c.detach(), *(p.grad.clone() for p in lstm.parameters())])
        for a, b in zip(*out):
            th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
        compared += bool(batch.episode_starts.any())
    assert compared >= 2  # sb3-contrib took its loop on these


def _predict_reference(d, mode, B, T):
    """Actions of sb3-contrib's ``RecurrentPPO.predict`` (loaded with its own pickles, independently of
    our loader), the LSTM state carried and ``episode_start`` set after every episode end, next to
    the actions of our loaded policy on the same steps; and the ends of the episodes."""
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = make_config(**CFG)
    venv = CoopPushVecEnv(B, config=cfg, mode=mode, seed=11)
    raw = venv.reset()
    vn = VecNormalize.load(str(d / VECNORMALIZE), venv)
    vn.training = False
    model = RecurrentPPO.load(d / MODEL, device="cpu")
    pol = load_policy(d, cfg, num_envs=B)
    assert isinstance(pol, RecurrentTrainedPolicy)
    pol.reset()
    state, start = None, np.ones(venv.num_envs, dtype=bool)
    ref, got, ends = [], [], []
    for _ in range(T):
        a, state = model.predict(vn.normalize_obs(raw), state=state, episode_start=start, deterministic=True)
        ref.append(np.clip(a, -1, 1).reshape(B, 3, 2))
        got.append(pol.act_batch(venv.core.observations(), venv.core.state()))
        raw, _, start, _ = venv.step(a)
        done = np.flatnonzero(start.reshape(B, -1).any(axis=1))
        pol.reset(done)
        ends.append(done)
    return np.array(ref), np.array(got), ends


@pytest.mark.parametrize("mode", ["shared", "ctde", "centralized"])
def test_trained_policy_acts_as_recurrent_ppo_predict(runs, mode):
    """Over several episodes in a row (each env resets on its own), the loaded policy's actions are
    ``RecurrentPPO.predict``'s with the state carried and ``episode_start``."""
    B, T = 2, 3 * CFG["max_cycles"] + 5
    ref, got, ends = _predict_reference(runs[mode], mode, B, T)
    assert sum(len(e) for e in ends) >= 2 * B  # episodes ended and the states were reset
    np.testing.assert_allclose(got, ref, atol=1e-6)
    # the state matters: a memoryless step (state zeroed before each act) acts otherwise
    pol = load_policy(runs[mode], make_config(**CFG), num_envs=B)
    core = CoopPushCore(B, config=make_config(**CFG))
    obs = core.reset(seed=3)
    first = pol.act_batch(obs, core.state())
    second = pol.act_batch(obs, core.state())
    assert not np.allclose(first, second)


def test_ctde_actor_reads_its_own_observation_and_the_critic_the_state(runs):
    """Recurrent MAPPO: the actor's LSTM is sized by the own observation and its actions do not
    change with the critic's part of the slot observation; the critic's values do."""
    import torch as th

    from train.learners.sb3.networks import CTDELstmPolicy

    pol = load_policy(runs["ctde"], make_config(**CFG), num_envs=2)
    net, L = pol.net, pol.layout
    assert isinstance(net, CTDELstmPolicy) and L.critic_state_dim == 6
    assert net.lstm_actor.input_size == L.actor_obs_dim == L.obs_dim
    assert net.lstm_critic.input_size == L.slot_obs_dim == L.obs_dim + 6
    x = th.as_tensor(np.random.default_rng(0).normal(size=(6, L.slot_obs_dim)), dtype=th.float32)
    y = x.clone()
    y[:, L.actor_obs_dim:] += 3.0
    zeros = (th.zeros(1, 6, net.lstm_actor.hidden_size), th.zeros(1, 6, net.lstm_actor.hidden_size))
    starts = th.ones(6)
    with th.no_grad():
        a = [net._predict(z, zeros, starts, deterministic=True)[0] for z in (x, y)]
        v = [net.predict_values(z, zeros, starts) for z in (x, y)]
    th.testing.assert_close(a[0], a[1])
    assert not th.allclose(v[0], v[1])


def episode(pol, steps=10, seed=5):
    """The actions of ``pol`` over ``steps`` steps of two fresh environments (``seed``)."""
    core = CoopPushCore(2, config=pol.config)
    obs = core.reset(seed=seed)
    out = []
    for _ in range(steps):
        a = pol.act_batch(obs, core.state())
        out.append(a)
        obs = core.step(a)[0]
    return np.array(out)


def test_reset_starts_a_fresh_episode(runs):
    """Two episodes in a row with one policy equal two fresh policies' episodes; ``reset(env_ids)``
    resets only those environments' states (in shared mode: every finger's)."""
    cfg = make_config(**CFG)
    for mode in ("shared", "centralized"):
        pol = load_policy(runs[mode], cfg, num_envs=2)
        first = episode(pol)
        pol.reset()
        again = episode(pol)
        np.testing.assert_array_equal(again, first)
        np.testing.assert_array_equal(first, episode(load_policy(runs[mode], cfg, num_envs=2)))
        # env 1 reset alone: env 0 carries on (acts as without the reset), env 1 starts afresh
        pol.reset()
        episode(pol, steps=4)
        carried = [x.clone() for x in pol.lstm_state]
        pol.reset([1])
        spe = pol.layout.slots_per_env
        for before, now in zip(carried, pol.lstm_state):
            np.testing.assert_array_equal(now[:, :spe].numpy(), before[:, :spe].numpy())
            assert not now[:, spe:].any() and before[:, spe:].any()
        with pytest.raises(ValueError, match="environments"):
            pol.act_batch(np.zeros((3, 3, pol.layout.obs_dim)), np.zeros((3, 22)))


def test_evaluate_and_compare_recurrent_runs(runs, tmp_path, capsys):
    d = [str(runs["shared"]), str(runs["centralized"])]
    assert main(["evaluate", "--policy", *d, "--max-cycles", "24", "--episodes", "2", "--json"]) == 0
    assert main(["compare", *d, "--analytic", "oracle", "--episodes", "2", "--bootstrap", "20",
                 "--out", str(tmp_path / "cmp")]) == 0
    md = (tmp_path / "cmp" / "report.md").read_text()
    assert "| shared-lstm | 1 |" in md and "| centralized-lstm | 1 |" in md and "oracle" in md
