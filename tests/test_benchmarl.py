"""BenchMARL task coop_push/<task> (skipped without benchmarl): MAPPO and IPPO run a few iterations
from Python and from BenchMARL's command line (BenchMARL's algorithms and the shipped recipe,
coop_mappo/coop_ippo + experiment=coop_push), the metrics reach the csv logs, bad configs are refused."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("benchmarl")
pytest.importorskip("hydra")

from benchmarl.environments import task_config_registry  # noqa: E402

from coop_env import benchmarl_task as bt  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: a tiny on-policy run: 2 iterations of 200 frames (4 envs x 50 steps), 2 evaluation episodes
TINY = dict(max_n_iters=2, max_n_frames=None, on_policy_collected_frames_per_batch=200,
            on_policy_n_envs_per_worker=4, on_policy_n_minibatch_iters=1, on_policy_minibatch_size=100,
            evaluation_interval=200, evaluation_episodes=2, loggers=["csv"], render=False,
            create_json=False, checkpoint_at_end=False, checkpoint_interval=0)
LOGGED = ("collection_info_pos_err", "collection_info_max_normal", "collection_info_max_normal_max",
          "collection_fingers_info_normal_force", "collection_info_rms_pos_err", "collection_info_success",
          "collection_info_mean_max_normal", "collection_info_terminated")
#: named as coop-push evaluate's metrics, whatever the entry point
EVAL_LOGGED = ("eval_info_rms_pos_err", "eval_info_rms_theta_err", "eval_info_peak_normal",
               "eval_info_mean_max_normal", "eval_info_final_pos_err", "eval_info_success", "eval_info_return")


def _scalars(folder: Path) -> dict[str, list[float]]:
    out = {}
    for f in folder.rglob("scalars/*.csv"):
        with open(f) as fh:
            out[f.stem] = [float(row[1]) for row in csv.reader(fh) if row]
    return out


def _check_logged(folder: Path, names: tuple[str, ...], iters: int) -> dict[str, list[float]]:
    sc = _scalars(folder)
    for name in names:
        assert name in sc, f"{name} not logged; logged: {sorted(sc)}"
        assert len(sc[name]) == iters and all(math.isfinite(v) for v in sc[name]), (name, sc[name])
    return sc


def test_tasks_registered_and_bad_configs_refused():
    bt.register()
    bt.register()  # idempotent
    assert task_config_registry["coop_push/circle"] is bt.CoopPushTask.CIRCLE
    task = bt.CoopPushTask.LINE.get_from_yaml()
    assert task.config["max_cycles"] == 500 and task.group_map(None) == {"fingers": ["finger_0", "finger_1",
                                                                                    "finger_2"]}
    with pytest.raises(ValueError, match="f_max"):
        bt.CoopPushTask.LINE.get_task({"f_max": -1.0})
    with pytest.raises(ValueError, match="tsak"):
        bt.CoopPushTask.LINE.get_task({"tsak": "circle"})
    with pytest.raises(ValueError, match="'task' is not"):
        bt.CoopPushTask.LINE.get_task({"task": "circle"})
    with pytest.raises(ValueError, match="algorithm"):
        bt.make_experiment("qmx")
    with pytest.raises(TypeError, match="global_state must be a bool"):
        bt.CoopPushTask.LINE.get_task({"global_state": "yes"})


@pytest.mark.parametrize("algorithm", ["mappo", "ippo"])
def test_python_experiment_logs_finite_metrics(algorithm, tmp_path):
    # MAPPO with the global state (the task config key), IPPO with the default (no state)
    exp = bt.make_experiment(algorithm, "line", task_config={"max_cycles": 50, "global_state": algorithm == "mappo"},
                             save_folder=str(tmp_path), **{**TINY, "checkpoint_at_end": algorithm == "mappo"})
    assert exp.group_map == {"fingers": ["finger_0", "finger_1", "finger_2"]}
    if algorithm == "mappo":
        assert exp.state_spec["state"].shape == (22,)  # 16 + 2N
    else:
        assert exp.state_spec is None
    assert sum(isinstance(c, bt.CoopPushMetrics) for c in exp.callbacks) == 1
    exp.run()
    assert exp.n_iters_performed == 2 and exp.total_frames == 400
    sc = _check_logged(Path(exp.folder_name), LOGGED + EVAL_LOGGED, iters=2)
    assert all(0 < v < 0.5 for v in sc["eval_info_rms_pos_err"])
    # the episodes' lengths are those BenchMARL cuts its evaluation rollouts to
    assert sc["eval_info_length"] == pytest.approx(sc["eval_reward_episode_len_mean"])
    # the trained policy as a batched deterministic policy, live and (MAPPO) from its checkpoint
    from coop_env import CoopPushCore

    core = CoopPushCore(5, task="line", max_cycles=50)
    obs = core.reset(seed=3)
    policy = bt.BenchMARLPolicy(exp)
    act = policy.act_batch(obs, core.state())
    assert act.shape == (5, 3, 2) and np.isfinite(act).all()
    np.testing.assert_array_equal(act, policy.act_batch(obs, core.state()))
    if algorithm == "mappo":
        (ckpt,) = Path(exp.folder_name).glob("checkpoints/checkpoint_400.pt")
        np.testing.assert_allclose(bt.BenchMARLPolicy.from_checkpoint(ckpt).act_batch(obs, core.state()), act,
                                   rtol=1e-6)
    with pytest.raises(ValueError, match="checkpoint_file"):
        bt.BenchMARLPolicy.from_checkpoint(tmp_path / "missing.pt")


def _hydra_value(v) -> str:
    if v is None or isinstance(v, bool):
        return {None: "null", True: "true", False: "false"}[v]
    return "[" + ",".join(map(str, v)) + "]" if isinstance(v, list) else str(v)


#: the recipe's overrides on BenchMARL's command line (docs/ecosystem.md, "A recipe that learns")
RECIPE = ["experiment=coop_push", "model=layers/coop_push_mlp", "model@critic_model=layers/coop_push_mlp"]


def test_benchmarl_command_line(tmp_path):
    """``python -m benchmarl.run algorithm=coop_mappo task=coop_push/line experiment=coop_push ...``
    (the recipe) via the Hydra plugin: it runs and logs the tracking metrics."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    base = [sys.executable, "-m", "benchmarl.run", "algorithm=coop_mappo", "task=coop_push/line", *RECIPE]
    exp = [f"experiment.{k}={_hydra_value(v)}" for k, v in TINY.items() if k != "max_n_iters"]
    proc = subprocess.run([*base, "task.max_cycles=50", "experiment.max_n_iters=1", *exp,
                           f"experiment.save_folder={tmp_path}"], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "coopmappo_line" in " ".join(p.name for p in tmp_path.iterdir())
    _check_logged(tmp_path, LOGGED + EVAL_LOGGED, iters=1)


@pytest.mark.parametrize("algorithm", ["coop_mappo", "coop_ippo"])
def test_command_line_resolves_the_recipe(algorithm, tmp_path):
    """The names of the recipe resolve, on the command line's config path, to the recipe's algorithm
    (advantage normalisation in the loss, a state-independent Gaussian scale), batch layout and
    networks; MAPPO's critic reads the joint observations unless ``task.global_state=true``."""
    import torch
    from benchmarl.hydra_config import load_experiment_from_hydra
    from hydra import compose, initialize_config_module
    from tensordict.nn.distributions import AddStateIndependentNormalScale
    from torchrl.modules import IndependentNormal

    from coop_env.benchmarl_algorithms import ALGORITHMS

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    with initialize_config_module(config_module="benchmarl.conf", version_base=None):
        here = [f"experiment.save_folder={tmp_path}"]
        cfg = compose("config", overrides=[f"algorithm={algorithm}", "task=coop_push/line", *RECIPE,
                                           "task.max_cycles=50", *here])
        state = compose("config", overrides=[f"algorithm={algorithm}", "task=coop_push/line", *RECIPE,
                                             "task.global_state=true", *here])
        with pytest.raises(Exception, match="global_state"):
            compose("config", overrides=[f"algorithm={algorithm}", "task=coop_push/line", "task.global_state=maybe"])
    assert cfg.experiment.on_policy_collected_frames_per_batch == 4096 and cfg.experiment.lr == 1e-3
    assert list(cfg.model.num_cells) == list(cfg.critic_model.num_cells) == [128, 128]
    exp = load_experiment_from_hydra(cfg, task_name="coop_push/line")
    assert isinstance(exp.algorithm_config, ALGORITHMS[algorithm]) and exp.state_spec is None
    loss = exp.losses["fingers"]
    assert loss.normalize_advantage
    assert {m.distribution_class for m in exp.policy.modules() if hasattr(m, "distribution_class")} == {
        IndependentNormal}
    scales = [m for m in exp.policy.modules() if isinstance(m, AddStateIndependentNormalScale)]
    assert len(scales) == 1
    torch.testing.assert_close(scales[0].state_independent_scale.detach(), torch.full((2,), -0.5))
    assert list(exp.model_config.num_cells) == [128, 128]
    critic_in = loss.critic_network.in_keys
    assert ("fingers", "observation") in critic_in and "state" not in critic_in
    if algorithm == "coop_mappo":
        with_state = load_experiment_from_hydra(state, task_name="coop_push/line")
        assert "state" in with_state.losses["fingers"].critic_network.in_keys


def test_hydra_task_config_checked():
    """The command line's config path (Hydra compose + BenchMARL's loader) refuses bad values and
    unknown keys, naming the key."""
    from benchmarl.hydra_config import load_task_config_from_hydra
    from hydra import compose, initialize_config_module
    from hydra.errors import ConfigCompositionException

    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # the Hydra plugin (hydra_plugins/) of a source checkout
    with initialize_config_module(config_module="benchmarl.conf", version_base=None):
        cfg = compose("config", overrides=["algorithm=mappo", "task=coop_push/figure8", "task.quadrature=6"])
        task = load_task_config_from_hydra(cfg.task, "coop_push/figure8")
        assert task.name == "FIGURE8" and task.config["quadrature"] == 6
        bad = compose("config", overrides=["algorithm=mappo", "task=coop_push/line", "task.f_max=-3"])
        with pytest.raises(ValueError, match="f_max must be a positive"):
            load_task_config_from_hydra(bad.task, "coop_push/line")
        with pytest.raises(ConfigCompositionException, match="tsak"):
            compose("config", overrides=["algorithm=mappo", "task=coop_push/line", "task.tsak=1"])


def test_tasks_are_generated_from_the_task_registry():
    """A task registered before the import, or before ``register()`` is called again, is a BenchMARL
    task: enum member, registries, Hydra config (``task=coop_push/<task>``) and an env that steps."""
    code = f"""
import sys; sys.path.insert(0, {str(ROOT)!r})
import coop_env.trajectories as tr
tr.register_task(tr.Task("spiral", tr.TASK_REGISTRY["circle"].sample, "circle under another name"))
from benchmarl.environments import task_config_registry
from coop_env import benchmarl_task as bt
assert bt.CoopPushTask.SPIRAL is task_config_registry["coop_push/spiral"]
task = bt.CoopPushTask.SPIRAL.get_from_yaml()
assert task.task == "spiral" and task.config["max_cycles"] == 500
env = task.get_env_fun(2, True, 0, "cpu")()
assert env.cfg.task == "spiral" and env.rollout(3)["next", "episode", "length"][:, -1].tolist() == [3.0, 3.0]
tr.register_task(tr.Task("Wave", tr.TASK_REGISTRY["line"].sample, "line under another name"))
assert "coop_push/wave" not in task_config_registry
bt.register()
assert task_config_registry["coop_push/wave"] is bt.CoopPushTask.WAVE
assert bt.CoopPushTask.WAVE.get_task({{}}).task == "Wave"
from benchmarl.hydra_config import load_task_config_from_hydra
from hydra import compose, initialize_config_module
with initialize_config_module(config_module="benchmarl.conf", version_base=None):
    cfg = compose("config", overrides=["algorithm=ippo", "task=coop_push/wave", "task.max_cycles=9"])
    assert load_task_config_from_hydra(cfg.task, "coop_push/wave").config["max_cycles"] == 9
print("ok")
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.stdout.strip().endswith("ok"), proc.stderr[-3000:]
