"""PPO training (train/learners/sb3/training.py) and loading runs back as policies (train/learners/)."""

import json
import os
import signal

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

from coop_env import CoopPushCore, make_config
from train.cli import main
from train.config.settings import TrainConfig
from train.learners.frameworks import load_policy
from train.learners.sb3.training import train
from train.runs.run_dir import config_diff

CFG = dict(task="circle", preset="pressure", max_cycles=60)


def tiny(mode, residual=False, **kw):
    return TrainConfig(**{**dict(mode=mode, residual=residual, seed=1, timesteps=512, n_envs=2,
                                 n_steps=64, n_minibatches=2, n_epochs=2, eval_freq=256,
                                 eval_episodes=2, checkpoint_freq=256, net_arch=[16, 16]), **kw})


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    cfg = make_config(**CFG)
    out = {}
    import numba
    import torch

    threads = numba.get_num_threads(), torch.get_num_threads()
    for name, mode, res in (("shared", "shared", False), ("ctde", "ctde", False),
                            ("residual", "shared", True)):
        out[name] = root / name
        train(cfg, tiny(mode, res), out[name], progress_bar=False, verbose=0)
    # train() runs on its own thread settings (sim_threads, torch_threads) and restores the caller's
    assert (numba.get_num_threads(), torch.get_num_threads()) == threads
    # centralized through the command line
    out["centralized"] = root / "centralized"
    rc = main(["train", "--mode", "centralized", "--timesteps", "512", "--seed", "1",
               "--n-envs", "2", "--n-steps", "64", "--n-minibatches", "2", "--n-epochs", "2",
               "--max-cycles", "60", "--net-arch", "16,16", "--eval-freq", "256",
               "--eval-episodes", "2", "--out", str(out["centralized"]), "--no-progress",
               "--quiet"])
    assert rc == 0
    return out


@pytest.mark.parametrize("name", ["shared", "centralized", "ctde", "residual"])
def test_run_writes_loadable_checkpoint(runs, name):
    d = runs[name]
    for f in ("model.zip", "vecnormalize.pkl", "normalization.npz", "config.json",
              "eval_log.csv", "evaluations.npz"):
        assert (d / f).is_file(), f
    assert any((d / "tb").iterdir())
    with open(d / "config.json") as f:
        meta = json.load(f)  # plain JSON
    assert meta["timesteps_done"] >= 512 and not meta["interrupted"]
    assert meta["env_config"] == make_config(**CFG).to_dict() or not config_diff(
        meta["env_config"], make_config(**CFG).to_dict())
    assert meta["versions"]["coop_push"]
    assert meta["training"]["mode"] == ("shared" if name == "residual" else name)
    B = 3
    core = CoopPushCore(B, config=make_config(**CFG))
    obs = core.reset(seed=4)
    pol = load_policy(d, make_config(**CFG), num_envs=B, core=core)
    pol.reset()
    a1 = pol.act_batch(obs, core.state())
    pol.reset()  # the residual's base (the planner) adapts between calls
    a2 = pol.act_batch(obs, core.state())
    assert a1.shape == (B, 3, 2) and np.all(np.abs(a1) <= 1)
    np.testing.assert_array_equal(a1, a2)  # deterministic


@pytest.mark.parametrize("name", ["shared", "ctde", "centralized"])
def test_safe_loading_matches_sb3_loading(runs, name):
    """Our pickle-free loader gives the same actions as SB3's PPO.load + VecNormalize.load."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from train.learners.sb3.vec_env import CoopPushVecEnv

    d = runs[name]
    cfg = make_config(**CFG)
    venv = CoopPushVecEnv(2, config=cfg, mode=name, seed=8)
    raw = venv.reset()
    vn = VecNormalize.load(str(d / "vecnormalize.pkl"), venv)
    model = PPO.load(d / "model.zip", device="cpu")
    ref, _ = model.predict(vn.normalize_obs(raw), deterministic=True)
    ref = np.clip(ref, -1, 1).reshape(2, 3, 2)
    pol = load_policy(d, cfg, num_envs=2)
    got = pol.act_batch(venv.core.observations(), venv.core.state())
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_loading_refuses_other_env_config(runs):
    with pytest.raises(ValueError, match=r"preset"):
        load_policy(runs["shared"], make_config(**{**CFG, "preset": "paper"}))
    with pytest.raises(ValueError, match=r"f_max.*max_cycles|max_cycles"):
        load_policy(runs["shared"], make_config(**{**CFG, "max_cycles": 61, "f_max": 20.0}))
    other_reward = make_config(**CFG, reward_weights={"force": 1.0})
    with pytest.raises(ValueError, match=r"reward_weights"):
        load_policy(runs["shared"], other_reward)
    assert load_policy(runs["shared"], other_reward, ignore_reward=True).config is other_reward
    rc = main(["evaluate", "--policy", str(runs["shared"]), "--preset", "paper",
               "--episodes", "1"])
    assert rc == 2


def test_evaluate_accepts_other_reward_weights_only_when_allowed(runs, capsys):
    """``coop-push evaluate --allow-reward-difference`` evaluates a run under other reward weights
    (the flags' reward defines the return); without the flag the run is refused naming them."""
    args = ["evaluate", "--policy", str(runs["shared"]), "--reward-weights", '{"force": 1.0}',
            "--episodes", "1", "--json"]
    assert main(args) == 2
    assert "reward_weights" in capsys.readouterr().err
    assert main(args + ["--allow-reward-difference"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env_config"]["reward_weights"]["force"] == 1.0
    assert main(args + ["--allow-reward-difference", "--preset", "paper"]) == 2
    assert "preset" in capsys.readouterr().err


class SignalAt(BaseCallback):
    """Sends SIGINT to this process once SB3 has counted ``at`` timesteps."""

    def __init__(self, at):
        super().__init__()
        self.at, self.sent = at, False

    def _on_step(self):
        if not self.sent and self.num_timesteps >= self.at:
            self.sent = True
            os.kill(os.getpid(), signal.SIGINT)
        return True


def test_signal_writes_checkpoint_and_resume_reaches_total(tmp_path):
    cfg = make_config(**CFG)
    tc = tiny("shared", timesteps=1024)
    d = tmp_path / "run"
    before = signal.getsignal(signal.SIGINT)
    meta = train(cfg, tc, d, progress_bar=False, verbose=0, callbacks=[SignalAt(3 * 300)])
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored
    assert meta["interrupted"]
    assert 256 <= meta["timesteps_done"] < 1024
    rows = (d / "eval_log.csv").read_text().splitlines()
    assert len(rows) >= 2  # header + an evaluation before the signal
    # resumable: loads as a policy now
    load_policy(d, cfg)
    meta2 = train(cfg, meta["training"], d, resume=True, progress_bar=False, verbose=0)
    assert not meta2["interrupted"]
    rollout = tc.n_envs * tc.n_steps
    assert 1024 <= meta2["timesteps_done"] < 1024 + rollout
    rows2 = (d / "eval_log.csv").read_text().splitlines()
    assert rows2[: len(rows)] == rows and len(rows2) > len(rows)  # log kept and continued
    assert [p.name for p in (d / "tb").iterdir()] == ["PPO_1"]  # the same TensorBoard run
    steps = [int(r.split(",")[0]) for r in rows2[1:]]
    assert steps == sorted(steps)
    # resuming a finished run is a no-op
    meta3 = train(cfg, meta2["training"], d, resume=True, progress_bar=False, verbose=0)
    assert meta3["timesteps_done"] == meta2["timesteps_done"]


def test_train_rejects_bad_config(tmp_path):
    with pytest.raises(ValueError, match="seed"):
        tiny("shared", seed=-1)
    with pytest.raises(ValueError, match="mode"):
        tiny("nope")
    bad = tiny("shared").to_dict()
    bad["seed"] = -1
    with pytest.raises(ValueError, match="seed"):
        train(make_config(**CFG), bad, tmp_path / "x", verbose=0)


def test_ctde_actor_reads_only_own_observation(runs):
    import torch as th

    from train.learners.sb3.networks import CTDEPolicy

    pol = load_policy(runs["ctde"], make_config(**CFG))
    net = pol.net
    assert isinstance(net, CTDEPolicy) and not net.share_features_extractor
    assert pol.layout.critic_state == "forces" and pol.layout.slot_obs_dim == 21 + 6
    x = th.randn(5, 21 + 6)
    y = x.clone()
    y[:, 21:] += 3.0  # change the global-state part only
    with th.no_grad():
        np.testing.assert_array_equal(net._predict(x, deterministic=True).numpy(),
                                      net._predict(y, deterministic=True).numpy())
        assert not th.allclose(net.predict_values(x), net.predict_values(y))  # critic sees it


def test_lean_rollouts_equal_sb3_rollouts():
    """LeanPPO's vectorised rollout collection (batched time-limit bootstrap) fills the rollout
    buffer exactly as SB3's PPO does, truncations included."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from train.learners.sb3.lean_ppo import LeanPPO
    from train.learners.sb3.vec_env import CoopPushVecEnv

    cfg = make_config(**{**CFG, "max_cycles": 10, "termination": None})
    buffers = []
    for cls in (PPO, LeanPPO):
        venv = VecNormalize(VecMonitor(CoopPushVecEnv(4, config=cfg, mode="shared", seed=3)))
        model = cls("MlpPolicy", venv, n_steps=25, batch_size=50, seed=3, device="cpu",
                    policy_kwargs=dict(net_arch=[8]))
        model._setup_learn(100, CallbackList([]))
        cb = CallbackList([])
        cb.init_callback(model)
        assert model.collect_rollouts(model.env, cb, model.rollout_buffer, 25)
        buffers.append(model.rollout_buffer)
        assert len(model.ep_info_buffer) == 4 * 3 * 2  # 2 episodes of 10 steps in 25, per slot
    a, b = buffers
    for k in ("observations", "actions", "values", "log_probs", "episode_starts"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    # the bootstrapped values come from one batched forward pass instead of one per slot: the
    # same numbers up to float32 rounding of the matrix products
    for k in ("rewards", "returns", "advantages"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-5, atol=1e-6, err_msg=k)
    assert a.episode_starts[10].all() and a.episode_starts[20].all()  # two time-limit truncations



def _optimizer_lr(run_dir) -> float:
    """The learning rate in the optimizer state of a run's last checkpoint."""
    import io
    import zipfile

    import torch

    from train.learners.sb3.checkpoint import MODEL
    from train.runs.checkpoint import latest

    with zipfile.ZipFile(latest(run_dir)[1] / MODEL) as z:
        state = torch.load(io.BytesIO(z.read("policy.optimizer.pth")), weights_only=False)
    return state["param_groups"][0]["lr"]


def test_linear_lr_schedule_decays_to_zero_over_the_run(runs, tmp_path):
    """``--lr-schedule linear`` takes the learning rate from ``learning_rate`` down towards 0 at the
    run's timesteps; the default keeps it; another name is refused naming the setting."""
    from train.learners.sb3.training import learning_rate

    schedule = learning_rate(TrainConfig(learning_rate=1e-3, lr_schedule="linear"))
    assert schedule(1.0) == pytest.approx(1e-3) and schedule(0.25) == pytest.approx(2.5e-4)
    assert schedule(0.0) == 0.0
    assert learning_rate(TrainConfig(learning_rate=1e-3)) == 1e-3
    assert _optimizer_lr(runs["shared"]) == pytest.approx(TrainConfig().learning_rate)
    out = tmp_path / "linear"
    assert main(["train", "--mode", "shared", "--task", "circle", "--preset", "pressure", "--max-cycles",
                 "60", "--timesteps", "512", "--n-envs", "2", "--n-steps", "64", "--n-minibatches", "2",
                 "--n-epochs", "2", "--eval-freq", "0", "--net-arch", "16,16", "--lr-schedule", "linear",
                 "--out", str(out), "--quiet"]) == 0
    assert json.load(open(out / "config.json"))["training"]["lr_schedule"] == "linear"
    assert _optimizer_lr(out) == 0.0  # the last update is at progress 0
    lstm = tmp_path / "linear-lstm"  # sb3-contrib's RecurrentPPO takes the same schedule
    train(make_config(**CFG), tiny("shared", recurrent=True, fast_update=False, lstm_hidden_size=8,
                                   eval_freq=0, lr_schedule="linear"), lstm, progress_bar=False, verbose=0)
    assert _optimizer_lr(lstm) == 0.0
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(lr_schedule="cosine")
