"""Configuration validation: the same ``ValueError`` through every constructor."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import coop_env

TRI = [[0.0, 0.0], [0.2, 0.0], [0.0, 0.1]]
PAPER_TWO = [{"edge": 2, "s": 1 / 3}, {"edge": 1, "s": 2 / 3}]  # translation-only, not closure

pytestmark = pytest.mark.filterwarnings("ignore:.*not in the possible render_modes.*")

CONSTRUCTORS = {
    "parallel_env": lambda **kw: coop_env.parallel_env(**kw),
    "env": lambda **kw: coop_env.env(**kw),
    "raw_env": lambda **kw: coop_env.raw_env(**kw),
    "gymnasium.make": lambda **kw: gym.make("CoopPush-v0", **kw),
    "gymnasium.make_vec": lambda **kw: gym.make_vec("CoopPush-v0", num_envs=2, **kw),
    "CoopPushCore": lambda **kw: coop_env.CoopPushCore(num_envs=2, **kw),
}

# (keywords, words the message must contain: the argument and, where listed, the allowed values)
BAD = {
    "unknown key": ({"bogus": 1}, ["bogus", "allowed", "task", "preset", "f_max"]),
    "unknown task": ({"task": "spiral"}, ["task", "spiral", "paper", "circle", "figure8", "hold"]),
    "unknown preset": ({"preset": "x"}, ["preset", "none", "paper", "pressure", "hard"]),
    "zero f_max": ({"f_max": 0.0}, ["f_max", "positive"]),
    "negative f_max": ({"f_max": -30.0}, ["f_max", "positive"]),
    "zero control_dt": ({"control_dt": 0.0}, ["control_dt", "positive"]),
    "negative physics_dt": ({"physics_dt": -0.002}, ["physics_dt", "positive"]),
    "non-multiple periods": ({"control_dt": 0.01, "physics_dt": 0.003}, ["control_dt",
                                                                       "physics_dt"]),
    "zero mass": ({"body": {"vertices": TRI, "density": 0.0}}, ["density", "positive"]),
    "negative mass": ({"body": {"vertices": TRI, "density": -200.0}}, ["density", "positive"]),
    "degenerate body": ({"body": {"vertices": [[0, 0], [1, 0], [2, 0]], "density": 1.0}},
                        ["body"]),
    "zero mu_f": ({"mu_f": 0.0}, ["mu_f"]),
    "zero max_cycles": ({"max_cycles": 0}, ["max_cycles"]),
    "contact off edge (fraction)": ({"contacts": [{"edge": 0, "s": 1.5}, {"edge": 1, "s": 0.5},
                                                  {"edge": 2, "s": 0.5}]}, ["contacts", "s"]),
    "contact off edge (point)": ({"contacts": [[0.5, 0.5], [0.0, 0.0], [0.0, 0.0]]},
                                 ["contacts", "off the nearest edge"]),
    "contact on missing edge": ({"contacts": [{"edge": 7, "s": 0.5}]}, ["contacts", "edge"]),
    "not force-closure": ({"contacts": PAPER_TWO}, ["contacts", "force-closure",
                                                    "require_force_closure"]),
    "unknown render_mode": ({"render_mode": "video"}, ["render_mode", "human", "rgb_array"]),
    "unknown action_mode": ({"action_mode": "torque"}, ["action_mode", "normalized", "force"]),
    "unbounded normalised": ({"f_max": None}, ["f_max", "action_mode"]),
    "bad reward weight key": ({"reward_weights": {"speed": 1.0}}, ["reward_weights", "speed",
                                                                   "pos"]),
    "bad termination": ({"termination": {"pos": -1.0}}, ["termination"]),
    "bad memory option": ({"memory": {"integral_tau": -1.0}}, ["memory", "integral_tau", "positive"]),
    "unknown memory key": ({"memory": {"history": 4}}, ["memory", "history", "last_force"]),
}


@pytest.mark.parametrize("ctor", list(CONSTRUCTORS))
@pytest.mark.parametrize("case", list(BAD))
def test_bad_configuration_raises_value_error(ctor: str, case: str) -> None:
    kwargs, words = BAD[case]
    with pytest.raises(ValueError) as err:
        CONSTRUCTORS[ctor](**kwargs)
    msg = str(err.value)
    for w in words:
        assert w in msg, (w, msg)


def test_vector_env_rejects_bad_autoreset_mode() -> None:
    with pytest.raises(ValueError, match="autoreset_mode"):
        gym.make_vec("CoopPush-v0", num_envs=2, autoreset_mode="sometimes")


def test_non_closure_grasp_accepted_when_asked() -> None:
    """The paper's two-agent case controls translation only and needs the explicit option."""
    par = coop_env.parallel_env(contacts=PAPER_TWO, require_force_closure=False)
    assert par.possible_agents == ["finger_0", "finger_1"]
    obs, _ = par.reset(seed=0)
    assert obs["finger_1"].shape == (20,) and par.state().shape == (20,)
    env = gym.make("CoopPush-v0", contacts=PAPER_TWO, require_force_closure=False)
    assert env.observation_space.shape == (40,) and env.action_space.shape == (4,)


def test_custom_body_and_contacts() -> None:
    square = [[0, 0], [0.1, 0], [0.1, 0.1], [0, 0.1]]
    contacts = [{"edge": e, "s": 0.5} for e in range(4)]
    par = coop_env.parallel_env(body={"vertices": square, "density": 100.0}, contacts=contacts)
    assert len(par.possible_agents) == 4
    par.reset(seed=0)
    assert par.core.mass[0] == pytest.approx(1.0)
    out = par.step({a: np.zeros(2) for a in par.agents})
    assert out[0]["finger_3"].shape == (22,)
