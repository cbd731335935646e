from __future__ import annotations

import pytest
from crowdnav_mif.agents.config import (
    CONFIG_DIR,
    ConfigError,
    default_config,
    eval_env_config,
    heldout_env_config,
    load_agent_config,
    predictor_of,
    run_name,
)


@pytest.mark.parametrize("name,pred", [("ppo_none", "none"), ("ppo_cv", "cv"),
                                       ("ppo_mif_wlstm", "mif-wlstm"), ("ppo_oracle", "oracle"),
                                       ("ppo_mif_ilm", "mif-ilm"), ("ppo_forecast", "cv")])
def test_shipped_configs_resolve_through_their_base(name, pred):
    cfg = load_agent_config(name)
    assert cfg["name"] == name
    assert predictor_of(cfg) == pred
    assert cfg["ppo"]["policy"] == "MultiInputPolicy"
    assert cfg["env"]["split"] == "train" and cfg["eval_env"]["split"] == "train"
    assert set(cfg) == set(default_config())


def test_density_and_seed_are_parameters_not_copies():
    cfg = load_agent_config(CONFIG_DIR / "ppo_mif_wlstm.yaml",
                            assignments=["env.density=3", "seed=2", "train.n_envs=1"])
    assert cfg["env"]["density"] == 3 and cfg["train"]["n_envs"] == 1
    assert run_name(cfg) == "ppo_mif_wlstm-d3-s2"
    ev, te = eval_env_config(cfg, density=1), heldout_env_config(cfg)
    assert ev["split"] == "train" and ev["density"] == 1  # EvalCallback: held-out seeds
    assert te["split"] == "test" and te["density"] == 3  # benchmark: held-out pedestrians
    assert te["observation"]["predictor"] == "mif-wlstm"


def test_unknown_keys_raise_by_name(tmp_path):
    with pytest.raises(ConfigError, match="unknown key 'n_stepz' in agent config.ppo"):
        load_agent_config(overrides={"ppo": {"n_stepz": 5}})
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: ppo_none.yaml\ntrian: {}\n")
    with pytest.raises(ConfigError, match="config file not found"):
        load_agent_config(bad)  # its base is relative to the file: missing here
    bad.write_text(f"base: {CONFIG_DIR / 'ppo_none.yaml'}\ntrian: {{}}\n")
    with pytest.raises(ConfigError, match="unknown key 'trian' in agent config"):
        load_agent_config(bad)
    with pytest.raises(ConfigError, match="is not KEY=VALUE"):
        load_agent_config(assignments=["seed"])
    with pytest.raises(ConfigError, match="shipped configs: .*ppo_none"):
        load_agent_config("no_such_setup")


def test_env_subconfig_is_open_for_the_env_to_check():
    cfg = load_agent_config(overrides={"env": {"anything": 1}})
    assert cfg["env"] == {"anything": 1}


@pytest.mark.parametrize(("assign", "msg"), [
    ("ppo.learning_rate=.inf", "agent config 'ppo.learning_rate' must be finite, got inf"),
    ("ppo.gamma=fast", "agent config 'ppo.gamma' must be a number, got 'fast' (str)"),
    ("train.n_envs=100000", "agent config 'train.n_envs' must be an integer <= 256"),
    ("train.total_timesteps=1e6", "agent config 'train.total_timesteps' must be an integer"),
    ("train.progress_bar=maybe", "agent config 'train.progress_bar' must be true or false"),
])
def test_agent_config_values_are_checked_before_training(assign, msg):
    import re

    with pytest.raises(ConfigError, match=re.escape(msg)):
        load_agent_config("ppo_cv", assignments=[assign])


@pytest.mark.parametrize(("assign", "msg"), [
    ("env.v_max=.nan", "agent config env: env config 'v_max' must be finite, got nan"),
    ("env.days=06Sep", "agent config env: env config 'days' must be a list of day labels"),
    ("eval_env.split=val", "agent config eval_env: env config 'split' must be one of"),
    ("env.bogus=1", "unknown key 'bogus' in agent config env"),
])
def test_env_configs_are_checked_in_the_parent(tmp_path, assign, msg):
    import re

    from crowdnav_mif.agents.config import validate_env_configs
    from crowdnav_mif.agents.train import train

    cfg = load_agent_config("ppo_cv", assignments=[assign])
    with pytest.raises(ConfigError, match=re.escape(msg)):
        validate_env_configs(cfg)
    with pytest.raises(ConfigError, match=re.escape(msg)):
        train(cfg, out_dir=tmp_path)  # before any env or worker is made
    assert not (tmp_path / "ppo_cv-d1-s0").exists()


def test_shipped_configs_pass_the_checks():
    from crowdnav_mif.agents.config import CONFIG_DIR, validate_env_configs

    for f in sorted(CONFIG_DIR.glob("*.yaml")):
        validate_env_configs(load_agent_config(f))
