"""One source for configuration: the EnvConfig field specs, the env flags generated from them for
every command, and TrainConfig (fields, recipes, CLI, config.json round trip)."""

from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path

import pytest

from coop_env.config import (
    DEFAULTS,
    FIELDS,
    EnvConfig,
    add_env_arguments,
    env_config_from_args,
    keyword_table,
    make_config,
)
from train.cli import build_parser
from train.config.flags import add_settings_arguments, field_docs, settings_from_args
from train.config.settings import RECIPES, TrainConfig

#: a config.json "training" entry as written before TrainConfig existed
OLD_TRAINING = {
    "timesteps": 1000000, "n_envs": 16, "n_steps": 256, "n_minibatches": 8, "n_epochs": 10,
    "learning_rate": 0.0003, "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
    "vf_coef": 0.5, "max_grad_norm": 0.5, "net_arch": [128, 128], "activation": "tanh",
    "log_std_init": -1.0, "residual_log_std_init": -1.0, "residual_scale": 0.5, "norm_obs": True,
    "norm_reward": True, "eval_freq": 50000, "eval_episodes": 16, "checkpoint_freq": 100000,
    "mode": "centralized", "residual": True, "seed": 2,
}


def test_every_keyword_has_one_spec_with_default_type_and_help():
    assert list(FIELDS) == list(DEFAULTS)
    specs = {f.metadata["keyword"].name for f in dataclasses.fields(EnvConfig) if f.metadata}
    assert specs == set(DEFAULTS)
    for k, s in FIELDS.items():
        assert s.help and s.type, k
        assert s.check(k, s.default) is not None or s.default is None or k == "render_mode"
    assert FIELDS["task"].choices and "circle" in FIELDS["task"].choices
    cfg = make_config()
    assert (cfg.task, cfg.preset, cfg.f_max, cfg.max_cycles) == (DEFAULTS["task"], DEFAULTS["preset"],
                                                                 DEFAULTS["f_max"], DEFAULTS["max_cycles"])
    table = keyword_table()
    assert all(f"`{k}`" in table for k in DEFAULTS)


def _env_parser(**kw) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    add_env_arguments(p, **kw)
    return p


def test_env_flags_only_change_what_is_typed():
    p = _env_parser()
    assert env_config_from_args(p.parse_args([])).to_dict() == make_config().to_dict()
    args = p.parse_args(["--task", "figure8", "--f-max", "none", "--action-mode", "force",
                         "--force-weight", "1.5", "--no-require-force-closure", "--termination",
                         '{"pos": 0.3}', "--max-cycles", "60"])
    cfg = env_config_from_args(args)
    assert (cfg.task, cfg.f_max, cfg.action_mode, cfg.max_cycles) == ("figure8", None, "force", 60)
    assert cfg.reward_weights["force"] == 1.5 and cfg.reward_weights["pos"] == 1.0
    assert not cfg.require_force_closure and cfg.termination["pos"] == 0.3
    # over a run's stored config: only the typed flags change it; --force-weight keeps other weights
    base = make_config(preset="paper", max_cycles=80, reward_weights={"pos": 2.0}).to_dict()
    cfg = env_config_from_args(p.parse_args(["--force-weight", "0.5"]), base=base)
    assert (cfg.preset, cfg.max_cycles) == ("paper", 80)
    assert cfg.reward_weights["pos"] == 2.0 and cfg.reward_weights["force"] == 0.5
    assert env_config_from_args(p.parse_args(["--no-termination"])).termination is None
    cfg = env_config_from_args(p.parse_args(["--config", '{"mu_f": 0.5}', "--task", "hold"]))
    assert (cfg.mu_f, cfg.task) == (0.5, "hold")
    with pytest.raises(SystemExit):
        p.parse_args(["--task", "spiral"])  # choices come from the spec
    with pytest.raises(ValueError, match="max_cycles"):
        env_config_from_args(p.parse_args(["--max-cycles", "0"]))
    sub = _env_parser(only=("task", "force_weight"))
    assert set(vars(sub.parse_args(["--task", "hold", "--force-weight", "1"]))) == {"task", "force_weight"}
    with pytest.raises(ValueError, match="allowed"):
        _env_parser(only=("bogus",))


@pytest.mark.parametrize("cmd", ["train", "evaluate", "demo", "check", "render"])
def test_every_command_takes_the_generated_env_flags(cmd):
    extra = ["--out", "x.gif"] if cmd == "render" else []
    args = build_parser(cmd).parse_args([cmd, "--task", "hold", "--preset", "paper", *extra])
    assert env_config_from_args(args).task == "hold"


def test_train_config_fields_documented_and_validated():
    docs = field_docs()
    assert set(docs) == {f.name for f in dataclasses.fields(TrainConfig)}
    assert all(len(d) > 5 for d in docs.values())
    for kw, word in (({"mode": "x"}, "mode"), ({"seed": -1}, "seed"), ({"n_envs": 0}, "n_envs"),
                     ({"gamma": 1.5}, "gamma"), ({"net_arch": []}, "net_arch"),
                     ({"action": "torque"}, "action"), ({"action": "wrench"}, "centralized"),
                     ({"activation": "gelu"}, "activation"), ({"eval_freq": -1}, "eval_freq"),
                     ({"sim_threads": 0}, "sim_threads"), ({"critic_state": "pose"}, "critic_state")):
        with pytest.raises(ValueError, match=word):
            TrainConfig(**kw)
    assert TrainConfig().log_std == -0.5 and TrainConfig(residual=True).log_std == -1.0
    assert TrainConfig(n_envs=8, n_steps=4, n_minibatches=2).batch_size(3) == 48


def test_train_config_round_trip_and_old_run_dirs():
    tc = TrainConfig(mode="ctde", residual=True, seed=7, net_arch=[32])
    assert TrainConfig.from_dict(tc.to_dict()) == dataclasses.replace(tc, log_std_init=-1.0)
    old = TrainConfig.from_dict(OLD_TRAINING)
    assert (old.mode, old.residual, old.seed, old.n_envs, old.log_std) == ("centralized", True, 2, 16, -1.0)
    assert old.action == "finger"
    assert old.critic_state == "state" and TrainConfig().critic_state == "forces"  # earlier ctde runs: the whole state
    partial = {k: v for k, v in OLD_TRAINING.items() if k not in ("n_envs", "n_epochs")}
    assert TrainConfig.from_dict(partial).n_envs == RECIPES["legacy"]["n_envs"]  # older runs: legacy
    with pytest.raises(ValueError, match="bogus"):
        TrainConfig.from_dict({**OLD_TRAINING, "bogus": 1})
    with pytest.raises(ValueError, match="recipe"):
        TrainConfig.recipe("slow")


def test_train_flags_generated_from_fields():
    p = argparse.ArgumentParser()
    add_settings_arguments(p)
    assert settings_from_args(p.parse_args([])) == TrainConfig()
    tc = settings_from_args(p.parse_args(["--mode", "centralized", "--lr", "1e-3", "--no-norm-reward",
                                              "--net-arch", "64,32", "--recipe", "legacy"]))
    assert (tc.mode, tc.learning_rate, tc.norm_reward, tc.net_arch) == ("centralized", 1e-3, False, [64, 32])
    assert (tc.n_envs, tc.n_steps) == (RECIPES["legacy"]["n_envs"], RECIPES["legacy"]["n_steps"])
    help_text = p.format_help()
    for f in dataclasses.fields(TrainConfig):
        assert "--" + f.name.replace("_", "-") in help_text


def test_readme_keyword_table_lists_every_keyword():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    table = readme[readme.index("| keyword | default | meaning |"):]
    table = table[: table.index("\n\n")]
    for k, s in FIELDS.items():
        assert f"| `{k}` |" in table, k
        if s.default is not None and not isinstance(s.default, str):
            assert f"`{s.default}`" in table.split(f"| `{k}` |")[1].split("\n")[0], k


def test_both_learners_take_the_shared_settings_under_one_spelling(capsys):
    from train.config.flags import add_training_arguments, configs_from_args
    from train.config.settings import PPOSettings, RLlibConfig

    shared = {f.name for f in dataclasses.fields(PPOSettings)}
    parsers = {}
    for fw in ("sb3", "rllib"):
        p = argparse.ArgumentParser()
        add_training_arguments(p, fw)
        parsers[fw] = p
        flags = {a.dest for a in p._actions if a.option_strings and "--" + a.dest.replace("_", "-") in a.option_strings}
        assert shared <= flags, fw
    _, tc = configs_from_args(parsers["rllib"].parse_args(["--learning-rate", "1e-4", "--n-epochs", "3"]), "rllib")
    assert isinstance(tc, RLlibConfig) and (tc.learning_rate, tc.n_epochs, tc.timesteps) == (1e-4, 3, 500_000)
    # the earlier spellings of RLlib's command still work, and say which spelling replaces them
    _, old = configs_from_args(parsers["rllib"].parse_args(["--lr", "1e-4", "--num-epochs", "3"]), "rllib")
    assert old == tc
    err = capsys.readouterr().err
    assert "--lr is deprecated; use --learning-rate" in err and "--num-epochs is deprecated; use --n-epochs" in err
    # an RLlib run's config.json of an earlier version (num_epochs, algorithm) reads back
    stored = {**{k: v for k, v in tc.to_dict().items() if k != "n_epochs"}, "num_epochs": 3, "algorithm": "PPO"}
    assert RLlibConfig.from_dict(stored) == tc
    with pytest.raises(ValueError, match="'rllib' training settings"):
        TrainConfig.from_dict(tc.to_dict())


def test_markdown_table_has_five_cells_per_row_and_matches_the_readme():
    """The README's flag table is markdown_table()'s output, and a norm's bars in a meaning are
    escaped so that no row gains a cell."""
    from train.config.flags import markdown_table

    table = markdown_table()
    for row in table.splitlines():
        assert len(re.split(r"(?<!\\)\|", row)) == 7, row
    assert table in (Path(__file__).resolve().parents[1] / "README.md").read_text()
