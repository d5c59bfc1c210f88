"""The recipes of docs/adding-a-task.md, run as written: a task, a preset (with its held-out ranges),
an analytic policy, a learned method and a benchmark peer, each then used the way the page says."""

from __future__ import annotations

import argparse
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

import coop_env
from baselines.policy import POLICY_NAMES, POLICY_REGISTRY, make_policy, policy_requirements
from coop_env.presets import PRESET_REGISTRY, Preset
from coop_env.trajectories import AMP, TASK_REGISTRY, TASKS
from train.config.flags import add_training_arguments, configs_from_args
from train.config.methods import METHODS, Method, method, method_of, register_method, run_name
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.splits import describe_held_out, ood_options

DOC = Path(__file__).resolve().parents[1] / "docs" / "adding-a-task.md"
#: the recipes that register an entry (the peer's goes into train/bench/peers.py)
REGISTERING = ("task", "preset", "policy", "method")


def recipes() -> dict[str, str]:
    """``<!-- recipe: NAME -->`` -> the python block after it, from docs/adding-a-task.md."""
    found = re.findall(r"<!-- recipe: (\w+) -->\n```python\n(.*?)```", DOC.read_text(), re.S)
    return dict(found)


def recipe_module(path: Path) -> Path:
    """The registering recipes as one module file (what a plugin package would ship)."""
    path.write_text("\n\n".join(recipes()[k] for k in REGISTERING))
    return path


@pytest.fixture(scope="module")
def registered(tmp_path_factory):
    """The registering recipes imported from a file (numba caches the task's kernel next to it), the
    entries removed afterwards."""
    path = recipe_module(tmp_path_factory.mktemp("recipes") / "doc_recipes.py")
    spec = importlib.util.spec_from_file_location("doc_recipes", path)
    module = importlib.util.module_from_spec(spec)
    before = [(reg, set(reg)) for reg in (TASK_REGISTRY, PRESET_REGISTRY, POLICY_REGISTRY, METHODS)]
    spec.loader.exec_module(module)
    yield module
    for reg, names in before:
        for name in set(reg) - names:
            del reg[name]


def test_the_page_has_every_recipe():
    assert set(recipes()) == {*REGISTERING, "peer"}


def test_task_recipe(registered):
    assert TASKS[-1] == "ellipse" and TASK_REGISTRY["ellipse"].termination == "default"
    core = coop_env.CoopPushCore(8, task="ellipse", preset="pressure")
    core.reset(seed=3)
    amp = core.params[:, 0, AMP]
    assert ((amp >= 0.1) & (amp < 0.2)).all()
    env = coop_env.parallel_env(task="ellipse")
    env.reset(seed=0)
    obs, *_ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
    assert len(obs) == 3
    assert coop_env.make_config(task="ellipse").termination == {"pos": 0.5, "theta": 1.5}


def test_preset_recipe_draws_and_holds_out_its_ranges(registered):
    cfg = coop_env.make_config(preset="slippery", max_cycles=20)
    core = coop_env.CoopPushCore(200, config=cfg)
    core.reset(seed=0)
    assert core.mu.min() >= 0.1 and core.mu.max() < 0.2
    seeds = evaluation_seeds(0, 6)
    core = coop_env.CoopPushCore(len(seeds), config=cfg)
    core.reset(seed=0, options=ood_options(cfg, seeds))
    mu = core.friction_params()["mu"]
    assert np.all(((mu >= 0.04) & (mu < 0.08)) | ((mu >= 0.25) & (mu < 0.35))) and (mu < 0.1).sum() == 3
    assert describe_held_out("slippery").startswith("`mu` in [0.04, 0.08] or [0.25, 0.35]")
    # the same draws without held-out ranges: the defaults meet them, so the split names what to give
    bare = Preset("slippery-bare", "no held-out ranges", mu=(0.1, 0.2))
    with pytest.raises(ValueError, match=r"'slippery-bare'.*mu.*ood="):
        bare.held_out()


def test_policy_recipe_tracks_like_the_planner(registered):
    assert "slow-adaptation" in POLICY_NAMES and policy_requirements("slow-adaptation").adaptive
    pol = make_policy("slow-adaptation", coop_env.make_config(), 2)
    assert pol.eta == 1.0 and pol.spec.name == "slow-adaptation"
    cfg = coop_env.make_config(task="circle", preset="none", max_cycles=300)
    seeds = evaluation_seeds(0, 3)
    res = {name: evaluate_policy_on_seeds(name, cfg, seeds, traces=False)["episodes"]
           for name in ("slow-adaptation", "baseline", "pd-lp")}
    err = {name: np.mean([e["rms_pos_err"] for e in eps]) for name, eps in res.items()}
    # less adaptation than the planner, more than none: it tracks between the two (0.5, 1.1, 2.4 cm)
    assert err["baseline"] < err["slow-adaptation"] < err["pd-lp"] and err["slow-adaptation"] < 0.02


def test_method_recipe_names_its_runs(registered):
    m = method("centralized-wide")
    assert m.settings == {"net_arch": [256, 256]} and m.command == "train"
    p = argparse.ArgumentParser()
    add_training_arguments(p, "sb3")
    for argv in (["--method", "centralized-wide"], list(m.flags)):
        cfg, tc = configs_from_args(p.parse_args([*argv, "--seed", "3"]), "sb3")
        assert tc.mode == "centralized" and tc.net_arch == [256, 256]
        assert method_of(tc) == m and method_of(json.loads(json.dumps(tc.to_dict()))) == m
    assert run_name(m, 3, "circle", "pressure") == "centralized-wide-circle-pressure-s3"
    # another flag changes one setting and keeps the method; changing what it fixes leaves it
    _, tc = configs_from_args(p.parse_args(["--method", "centralized-wide", "--learning-rate", "3e-4"]), "sb3")
    assert method_of(tc).name == "centralized-wide" and tc.learning_rate == 3e-4
    _, tc = configs_from_args(p.parse_args(["--method", "centralized-wide", "--net-arch", "64"]), "sb3")
    assert method_of(tc).name == "centralized"
    with pytest.raises(ValueError, match="trained by coop-push train"):
        pr = argparse.ArgumentParser()
        add_training_arguments(pr, "rllib")
        configs_from_args(pr.parse_args(["--method", "centralized-wide"]), "rllib")
    with pytest.raises(ValueError, match="has the settings of method 'centralized-wide'"):
        register_method(Method("sb3", "centralized", settings={"net_arch": (256, 256)}, name="wide-again"))
    with pytest.raises(ValueError, match="not settings a method fixes"):
        Method("sb3", "shared", settings={"seed": 3}, name="seeded")
    with pytest.raises(ValueError, match="defaults"):
        Method("sb3", "shared", settings={"net_arch": [128, 128]}, name="shared-same")
    with pytest.raises(ValueError, match="without settings of its own is called 'shared'"):
        Method("sb3", "shared", name="my-shared")


def test_peer_recipe_reaches_the_run_the_table_and_the_targets(monkeypatch):
    from train.bench import ours, peers, suite, table

    ns = dict(vars(peers))
    exec(recipes()["peer"], ns)  # as written, in the namespace of train/bench/peers.py
    new = ns["PEERS"][-1]
    assert ns["PEERS"][:-1] == peers.PEERS and new.key == "gymnasium_cartpole"
    monkeypatch.setattr(peers, "PEERS", ns["PEERS"])
    monkeypatch.setattr(peers, "bench_mpe2", lambda s, seed=0: {"per_s": 4000.0, "ms_per_call": 0.25, "calls": 6,
                                                                "version": "x", "scenario": "simple_spread_v3"})
    monkeypatch.setattr(peers, "bench_vmas", lambda B, s, seed=0: {"per_s": 1e6, "ms_per_call": 1.0, "calls": 6,
                                                                   "per_s_by_torch_threads": {"1": 1e6},
                                                                   "torch_threads": 1})
    fig = {"per_s": 5e5, "median_per_s": 5e5, "ms_per_call": 1.0, "calls": 6}
    for name in ("bench_parallel_env", "bench_baseline"):
        monkeypatch.setattr(ours, name, lambda *a, **k: dict(fig))
    monkeypatch.setattr(ours, "bench_core", lambda *a, **k: {**fig, "step_only": dict(fig)})
    monkeypatch.setattr(ours, "bench_coordination", lambda *a, **k: {})
    monkeypatch.setattr(ours, "bench_memory", lambda *a, **k: None)
    monkeypatch.setattr(ours, "bench_scaling", lambda *a, **k: {})
    # our vector env is the real one, measured beside the peer on the same batch
    res = suite.run_benchmarks(batch=16, seconds=0.05, peers=True, quick=True)
    cart = res["peers"]["gymnasium_cartpole"]
    assert cart is not None, res["errors"]
    assert cart["batch"] == 16 and cart["per_s"] > 0 and cart["version"]
    assert res["ratios"]["vector_env_vs_cartpole"] == pytest.approx(res["ours"]["vector_env"]["per_s"] / cart["per_s"])
    assert "gymnasium CartPole-v1 B=16" in table.format_table(res)
    monkeypatch.setattr(peers, "PEERS", (*ns["PEERS"], peers.Peer("bad", new.run, "x", new.label,
                                                                 (peers.Ratio("bad_ratio", "nonsense"),))))
    with pytest.raises(ValueError, match="'bad'.*nonsense"):
        suite.run_benchmarks(batch=16, seconds=0.05, peers=True, quick=True)
