"""The typed env config schema: one source of defaults, errors by key path, generated docs."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv
from crowdnav_mif.envs.reactive import default_reactive_config
from crowdnav_mif.envs.rewards import default_reward_config
from crowdnav_mif.envs.schema import EnvConfig, ReactiveConfig, RewardConfig, with_key_table

from crowdnav_mif.config import ConfigError
from crowdnav_mif.schema import Section, UnknownKeyError, defaults, key_table, validate

DOC = Path(__file__).resolve().parents[2] / "docs" / "env.md"


def test_env_md_key_table_is_generated_from_the_schema():
    text = DOC.read_text(encoding="utf-8")
    assert text == with_key_table(text), (
        "docs/env.md's key table is stale: run `crowdnav-mif config schema --write-docs "
        "docs/env.md`")
    for name in ("density", "observation.top_n", "rewards.collision", "reactive.pass_angle"):
        assert f"| `{name}` |" in text


def _leaves(model, prefix=""):
    for name, info in model.model_fields.items():
        if isinstance(info.annotation, type) and issubclass(info.annotation, Section):
            yield from _leaves(info.annotation, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", info


def test_every_key_has_a_description_and_every_number_a_range():
    leaves = dict(_leaves(EnvConfig))
    assert len(leaves) == len(key_table(EnvConfig)) == 54
    for name, info in leaves.items():
        assert info.description, name
        if info.annotation in (int, float):
            bounds = {type(m).__name__ for m in info.metadata}
            assert bounds & {"Ge", "Gt"} and "Le" in bounds, (name, bounds)


def test_defaults_come_from_the_schema_only():
    assert CrowdNavForumEnv.default_config() == defaults(EnvConfig)
    assert default_reward_config() == defaults(RewardConfig)
    assert default_reactive_config() == defaults(ReactiveConfig)
    # the dict is fresh each time: editing one never changes the next
    d = CrowdNavForumEnv.default_config()
    d["observation"]["modules"].append("x")
    assert CrowdNavForumEnv.default_config()["observation"]["modules"][-1] == "forecast"


def test_partial_dicts_resolve_in_full_and_numpy_numbers_become_python():
    out = validate(EnvConfig, {"density": np.int64(3), "observation": {"horizon_s": np.float32(2)}},
                   "env config")
    assert out["density"] == 3 and type(out["density"]) is int
    assert out["observation"]["horizon_s"] == 2.0 and type(out["observation"]["horizon_s"]) is float
    assert out["observation"]["top_n"] == 3 and out["rewards"]["collision"] == -20.0


@pytest.mark.parametrize(("cfg", "msg"), [
    ({"split": "val"}, "env config 'split' must be one of ('train', 'test', 'all'), got 'val'"),
    ({"pedestrians": "ghost"},
     "env config 'pedestrians' must be one of ('replay', 'reactive'), got 'ghost'"),
    ({"observation": {"n_points": 2.0}},
     "env config 'observation.n_points' must be an integer >= 1, got 2.0"),
    ({"observation": {"distinct_intentions": 1}},
     "env config 'observation.distinct_intentions' must be true or false, got 1"),
    ({"reactive": {"pass_angle": 91}},
     "env config 'reactive.pass_angle' must be <= 90 ([deg]), got 91.0"),
    ({"rewards": {"wall": 1e7}},
     "env config 'rewards.wall' must be <= 1e+06 (a weight), got 10000000.0"),
    ({"synthetic": {"config": {"arrival_rat": 1}}},
     "unknown key 'arrival_rat' in env config.synthetic.config (known keys: arrival_rate, "
     "speed_mean, speed_range, speed_std)"),
    ({"observation": {"predictor_config": []}},
     "env config 'observation.predictor_config' must be a mapping, got []"),
])
def test_errors_name_the_key_path_and_the_allowed_values(cfg, msg):
    with pytest.raises(ConfigError, match=re.escape(msg)):
        validate(EnvConfig, cfg, "env config")


def test_an_unknown_key_is_reported_before_a_bad_value():
    with pytest.raises(UnknownKeyError) as err:
        validate(EnvConfig, {"v_max": "fast", "observation": {"horizon": 3}}, "env config")
    assert err.value.key == "horizon" and err.value.path == "observation"
    assert "horizon_s" in err.value.known


def test_the_predictor_config_stays_open_for_the_predictor():
    out = validate(EnvConfig, {"observation": {"predictor_config": {"anything": [1, 2]}}},
                   "env config")
    assert out["observation"]["predictor_config"] == {"anything": [1, 2]}


def test_json_schema_carries_defaults_units_and_ranges():
    s = EnvConfig.model_json_schema()
    v = s["properties"]["v_max"]
    assert (v["default"], v["unit"], v["exclusiveMinimum"], v["maximum"]) == (1.2, "m/s", 0, 10)
    top_n = s["$defs"]["ObservationConfig"]["properties"]["top_n"]
    assert (top_n["default"], top_n["minimum"], top_n["maximum"]) == (3, 1, 34)
    assert s["additionalProperties"] is False
    json.dumps(s)  # JSON-able


def test_the_special_predictor_names_are_registry_properties():
    from crowdnav_mif.predictors import env_predictor_names, gives_forecasts, is_ground_truth

    names = env_predictor_names()
    assert names[0] == "none" and names[-1] == "oracle" and "cv" in names
    assert [n for n in names if not gives_forecasts(n)] == ["none"]
    assert [n for n in names if is_ground_truth(n)] == ["oracle"]


def test_the_env_takes_a_typed_config_too(small_crowd):
    from crowdnav_mif.envs.schema import ObservationConfig

    typed = EnvConfig(density=2, observation=ObservationConfig(predictor="none"))
    env = CrowdNavForumEnv(typed, crowd=small_crowd)
    assert env.config == CrowdNavForumEnv({"density": 2, "observation": {"predictor": "none"}},
                                          crowd=small_crowd).config
    assert env.config["density"] == 2 and "forecast" not in env.observation_space.spaces
