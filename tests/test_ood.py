"""The held-out friction split of ``coop-push evaluate`` / ``compare`` (train/evaluation/splits.py)."""

import json

import numpy as np
import pytest

from coop_env import CoopPushCore, make_config
from coop_env.presets import PRESET_REGISTRY, Preset, register_preset
from train.cli import main
from train.config.seeds import evaluation_seeds
from train.evaluation.protocol import evaluate_policy_on_seeds
from train.evaluation.splits import ood_options, split_options
from train.evaluation.statistics import generalisation_gap
from train.reports.compare import compare

SEEDS = evaluation_seeds(0, 6)


@pytest.mark.parametrize("preset", ["pressure", "paper", "hard"])
def test_ood_values_lie_outside_the_training_draws(preset):
    cfg = make_config(preset=preset)
    o = ood_options(cfg, SEEDS)
    core = CoopPushCore(len(SEEDS), config=cfg)
    core.reset(seed=0, options=o)
    fp = core.friction_params()
    off = np.linalg.norm(fp["pressure_centre"], axis=1) / cfg.body.radius
    assert np.all((off > 0.24) & (off < 0.36))  # training: 0, or <= 0.2 on hard
    if preset == "paper":
        s = np.concatenate([fp["force_scale"], fp["torque_scale"]])
        assert np.all((s < 0.5) | (s > 1.5)) and np.all(fp["mu"] == 0.5)
    else:
        assert np.all((fp["mu"] < 0.3) | (fp["mu"] > 0.7))
        assert (fp["mu"] < 0.3).sum() == 3  # low and high alternate
    if preset == "hard":
        s = np.concatenate([fp["mu_f_scale"], fp["mass_scale"]])
        assert np.all((s < 0.8) | (s > 1.2))
    # an episode's held-out values depend on its own seed only
    one = ood_options(cfg, SEEDS[4:5])
    assert all(np.array_equal(one[k][0], o[k][4]) for k in o)
    assert split_options("id", cfg, SEEDS) is None
    with pytest.raises(ValueError, match="split must be one of"):
        split_options("test", cfg, SEEDS)


def test_the_built_in_presets_hold_out_what_the_split_always_did():
    """The held-out ranges the presets carry are, option for option and in order, the split's table
    before the presets held them (so the ``ood`` episodes are bit for bit those of earlier reports)."""
    centre, scales, body = ((0.25, 0.35),), ((0.3, 0.45), (1.6, 1.8)), ((0.65, 0.75), (1.25, 1.35))
    mu = ((0.15, 0.3), (0.7, 0.9))
    before = {"none": {"mu": mu, "pressure_centre": centre}, "pressure": {"mu": mu, "pressure_centre": centre},
              "paper": {"force_scale": scales, "torque_scale": scales, "pressure_centre": centre},
              "hard": {"mu": mu, "pressure_centre": centre, "mu_f_scale": body, "mass_scale": body}}
    for preset, ranges in before.items():
        held = PRESET_REGISTRY[preset].held_out()
        assert list(held.items()) == list(ranges.items()), preset
        o = ood_options(make_config(preset=preset), SEEDS)
        assert list(o) == [*ranges, "pressure_coef"]


def test_ood_split_of_a_registered_preset_uses_its_ranges():
    register_preset(Preset("heavy", "mass x U[1.0, 1.5]", mass_scale=(1.0, 1.5),
                           ood={"mass_scale": ((1.7, 2.0),)}))
    try:
        o = ood_options(make_config(preset="heavy"), SEEDS)
        assert list(o) == ["mass_scale"] and np.all((o["mass_scale"] >= 1.7) & (o["mass_scale"] < 2.0))
    finally:
        del PRESET_REGISTRY["heavy"]
    register_preset(Preset("low-mu", "mu ~ U[0.1, 0.2]", mu=(0.1, 0.2)))
    try:
        with pytest.raises(ValueError, match="give preset 'low-mu' its own held-out ranges"):
            ood_options(make_config(preset="low-mu"), SEEDS)
    finally:
        del PRESET_REGISTRY["low-mu"]


def test_ood_episodes_use_the_options_and_keep_the_reference():
    cfg = make_config(max_cycles=30)
    ids = evaluate_policy_on_seeds("baseline", cfg, SEEDS[:3])
    ood = evaluate_policy_on_seeds("baseline", cfg, SEEDS[:3], options=ood_options(cfg, SEEDS[:3]))
    assert ids["episodes"] != ood["episodes"]
    # the reference trajectory is the id episode's; only the friction changed
    core = CoopPushCore(3, config=cfg)
    core.seed_envs(SEEDS[:3])
    core.reset(options=ood_options(cfg, SEEDS[:3]))
    assert np.allclose(core.state()[:, 6:9], evaluate_ref(cfg, SEEDS[:3]))
    gap = generalisation_gap({m: {"iqm": 1.0, "mean": 1.0} for m in ids["episodes"][0] if m != "seed"},
                             {m: {"iqm": 1.5, "mean": 0.5} for m in ids["episodes"][0] if m != "seed"})
    assert gap["rms_pos_err"]["gap"] == 0.5 and gap["success"]["gap"] == -0.5


def evaluate_ref(cfg, seeds):
    core = CoopPushCore(len(seeds), config=cfg)
    core.seed_envs(seeds)
    core.reset()
    return core.state()[:, 6:9]


def test_cli_split_both_reports_the_gap(capsys, tmp_path):
    assert main(["evaluate", "--policy", "baseline", "--split", "both", "--episodes", "2",
                 "--max-cycles", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["splits"]) == {"id", "ood"} and out["results"] == out["splits"]["id"]
    assert out["generalisation_gap"]["baseline"]["rms_pos_err"]["ood"] == pytest.approx(
        out["splits"]["ood"]["baseline"]["rms_pos_err"]["iqm"])
    with pytest.raises(ValueError, match="split must be one of"):
        compare([], tmp_path, split="train", verbose=False)
