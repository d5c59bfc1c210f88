"""docs/held_out_factors.py: the held-out split's overrides one at a time, on the same episodes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from coop_env import CoopPushCore, make_config
from train.config.seeds import evaluation_seeds
from train.evaluation.splits import ood_options

SPEC = importlib.util.spec_from_file_location("held_out_factors_script",
                                              Path(__file__).resolve().parents[1] / "docs" / "held_out_factors.py")
script = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(script)


def test_each_factor_overrides_only_its_own_draw():
    cfg = make_config(task="circle", preset="pressure", max_cycles=20)
    seeds = evaluation_seeds(0, 6)
    factors = script.held_out_factors(cfg, seeds)
    names = [f[0] for f in factors]
    assert names[0] == "id" and names[-1] == "ood (all)"
    assert names[1:-1] == ["mu in [0.15, 0.3]", "mu in [0.7, 0.9]", "pressure_centre 0.25-0.35 radii"]
    full = ood_options(cfg, seeds)
    assert factors[0][1] is None and set(factors[-1][1]) == set(full)
    np.testing.assert_array_equal(factors[-1][1]["pressure_coef"], full["pressure_coef"])
    assert set(factors[1][1]) == {"mu"} and set(factors[3][1]) == {"pressure_centre", "pressure_coef"}
    np.testing.assert_array_equal(factors[1][2], [True, False] * 3)  # mu alternates its intervals
    np.testing.assert_array_equal(factors[2][2], [False, True] * 3)
    # mu's factor draws the held-out mu, the centre's keeps the preset's draws of it
    core = CoopPushCore(len(seeds), config=cfg)
    core.seed_envs(seeds)
    core.reset(options=factors[3][1])
    assert np.all((core.mu >= 0.3) & (core.mu <= 0.7))
    core.seed_envs(seeds)
    core.reset(options=factors[1][1])
    np.testing.assert_allclose(core.mu, full["mu"])

def test_script_prints_a_table_per_factor_and_refuses_bad_input(capsys):
    assert script.main(["--policy", "baseline", "oracle", "--episodes", "4", "--max-cycles", "40"]) == 0
    out = capsys.readouterr().out
    for head in ("id (4 episodes)", "mu in [0.15, 0.3] (2 episodes)", "mu in [0.7, 0.9] (2 episodes)",
                 "pressure_centre 0.25-0.35 radii (4 episodes)", "ood (all) (4 episodes)"):
        assert head in out
    assert out.count("| oracle |") == 5
    assert script.main(["--policy", "baseline", "--episodes", "0"]) == 2
    assert "episodes" in capsys.readouterr().err
