"""The one method table (train/config/methods.py): a method's name, its flags, its run directories,
its name in reports; the framework tables of config and learners agree."""

from __future__ import annotations

import argparse

import pytest

from coop_env import make_config
from train.config.flags import add_training_arguments, configs_from_args
from train.config.methods import FRAMEWORKS, METHODS, method, method_of, run_name
from train.config.settings import ACTIVATIONS
from train.runs.run_dir import default_run_dir


def _parse(framework: str, argv: list[str]):
    p = argparse.ArgumentParser()
    add_training_arguments(p, framework)
    return configs_from_args(p.parse_args(argv), framework)


@pytest.mark.parametrize("name", list(METHODS))
def test_a_methods_flags_select_it_and_its_run_dir_bears_its_name(name):
    m = METHODS[name]
    cfg, tc = _parse(m.framework, [*m.flags, "--seed", "4", "--preset", "paper"])
    assert method_of(tc) == m and method_of(tc.to_dict()) == m  # flags -> settings -> config.json -> method
    assert tc.framework == m.framework and FRAMEWORKS[m.framework].settings is type(tc)
    assert str(default_run_dir(m, cfg, tc.seed)) == f"runs/{name}-circle-paper-s4"
    assert run_name(m, 4, force_weight=0.5) == f"{name}-f0.5-s4"
    assert m.label(cfg.to_dict()) == name
    assert m.label(make_config(reward_weights={"force": 1.0}).to_dict()) == f"{name}-f1"
    mem = make_config(reward_weights={"force": 1.0}, memory={"last_force": True}).to_dict()
    assert m.label(mem) == f"{name}-f1-mem"  # runs that differ only in memory do not share a label
    assert m.label(make_config(memory={"integral_tau": 0.5}).to_dict()) == f"{name}-mem"
    heading = make_config(reward_weights={"force": 0.5, "theta": 1.0}).to_dict()
    assert m.label(heading) == f"{name}-f0.5-theta1"  # a heavier heading term does not share a label


def test_the_table_holds_every_learned_method_once():
    assert list(METHODS)[:8] == ["shared", "shared-residual", "centralized", "centralized-residual",
                                 "centralized-wrench", "centralized-wrench-residual", "ctde", "ctde-residual"]
    assert [n for n, m in METHODS.items() if m.framework == "rllib"] == ["rllib-shared", "rllib-independent"]
    assert method_of({"mode": "shared", "framework": "rllib"}).name == "rllib-shared"
    with pytest.raises(ValueError, match="method must be one of"):
        method("ppo-shared")
    with pytest.raises(ValueError, match="framework must be one of"):
        method_of({"mode": "shared", "framework": "jax"})


def test_the_learners_table_covers_every_framework():
    from train.learners.frameworks import LEARNERS
    from train.learners.sb3.networks import ACTIVATION_MODULES

    assert set(LEARNERS) == set(FRAMEWORKS)
    assert tuple(ACTIVATION_MODULES) == ACTIVATIONS


def test_a_benchmarl_run_is_named_after_its_algorithm_and_is_not_in_the_table():
    from train.config.settings import BenchMARLSettings

    for algo in ("coop_mappo", "coop_ippo", "masac"):
        m = method_of(BenchMARLSettings(mode=algo, seed=2).to_dict())
        assert (m.name, m.framework, m.command) == (f"benchmarl-{algo}", "benchmarl", None)
        assert m.name not in METHODS
    s = BenchMARLSettings(mode="coop_ippo", seed=7, timesteps=800, eval_episodes=2, algorithm_config={"lmbda": 0.9})
    assert BenchMARLSettings.from_dict(s.to_dict()) == s
    with pytest.raises(ValueError, match="mode must be the name of a BenchMARL algorithm"):
        BenchMARLSettings(mode="coop mappo")
    with pytest.raises(ValueError, match="unknown training configuration keys"):
        BenchMARLSettings.from_dict({**s.to_dict(), "n_envs": 4})
    with pytest.raises(ValueError, match="expected 'benchmarl'"):
        BenchMARLSettings.from_dict({"framework": "rllib", "mode": "shared"})
