"""The typed agent and planner config schemas: defaults from one place, keys unchanged."""

from __future__ import annotations

import re

import pytest
from crowdnav_mif.agents.benchmark import cell_key, planner_cell
from crowdnav_mif.agents.config import default_config, density_of, env_density, load_agent_config
from crowdnav_mif.agents.planner import MPCPlanner
from crowdnav_mif.agents.schema import AgentConfig, PlannerConfig
from crowdnav_mif.envs.schema import EnvConfig

from crowdnav_mif.config import ConfigError
from crowdnav_mif.schema import defaults


def test_agent_defaults_are_the_schema_s():
    assert default_config() == defaults(AgentConfig)
    assert load_agent_config() == defaults(AgentConfig)


def test_the_density_default_is_read_from_the_env_schema():
    assert EnvConfig.model_fields["density"].default == 1
    assert density_of({}) == density_of({"env": {}}) == env_density({}) == 1
    assert density_of({"env": {"density": 6}}) == 6


def test_planner_cells_keep_their_keys_for_the_env_sources():
    # "none" and "oracle" have no predictor behind them: the key is the cell alone, as
    # computed with the planner's signature defaults before the schema (stored cells found)
    from crowdnav_mif.io import stable_hash

    for name in ("none", "oracle"):
        cell = planner_cell(name, 3, 5)
        assert cell_key(cell) == stable_hash(dict(cell), None)[:24]
    assert {**MPCPlanner.default_config(), "mode_weights": "probability"} == defaults(PlannerConfig)


def test_a_changed_predictor_default_misses_the_cell_cache(monkeypatch):
    # built-in predictors key on their resolved forecast-cache key: a new default (here the
    # tuned MIF's anchor) must not reuse cells computed with the old one
    from crowdnav_mif.agents import benchmark

    from crowdnav_mif.predictors import mif

    cell = planner_cell("mif-wlstm", 1, 50, seed_start=100)
    before = cell_key(cell)
    assert cell_key(planner_cell("mif-wlstm", 1, 50, seed_start=100)) == before
    tuned = {**mif.ALGORITHMS["tuned"], "anchor_steps": mif.ALGORITHMS["tuned"]["anchor_steps"] + 1}
    monkeypatch.setitem(mif.ALGORITHMS, "tuned", tuned)
    benchmark.builtin_predictor_key.cache_clear()
    try:
        assert cell_key(cell) != before
    finally:
        benchmark.builtin_predictor_key.cache_clear()
    # an explicit predictor config is part of the cell and of the resolved key alike
    one = planner_cell("cv", 3, 5)
    other = planner_cell("cv", 3, 5, env={"observation": {"predictor_config": {"window": 4}}})
    assert cell_key(one) != cell_key(other)


@pytest.mark.parametrize(("kwargs", "msg"), [
    ({"horizon": 3.0}, "unknown key 'horizon' in mpc planner config (known keys: comfort, "),
    ({"n_headings": 0}, "mpc planner config 'n_headings' must be an integer >= 1, got 0"),
    ({"comfort": 0.0}, "mpc planner config 'comfort' must be > 0, got 0.0"),
    ({"w_smooth": float("nan")}, "mpc planner config 'w_smooth' must be finite, got nan"),
    ({"speeds": []}, "mpc planner config 'speeds' list should have at least 1 item"),
])
def test_planner_config_errors_name_the_key(kwargs, msg):
    with pytest.raises(ConfigError, match=re.escape(msg)):
        MPCPlanner(**kwargs)


def test_planner_takes_its_config_as_keywords():
    p = MPCPlanner(horizon_s=2, speeds=(0.5, 1.0), n_headings=8)
    assert p.horizon_s == 2.0 and p.n_headings == 8 and list(p.speeds) == [0.5, 1.0]


@pytest.mark.parametrize(("assign", "msg"), [
    ("ppo.lr_schedule=cosine", "agent config 'ppo.lr_schedule' must be one of ('constant', "
                               "'linear'), got 'cosine'"),
    ("train.vec_env=ray", "agent config 'train.vec_env' must be one of ('subproc', 'dummy', "
                          "'sharded'), got 'ray'"),
    ("drop_observations=belief", "agent config 'drop_observations' must be a list of names, "
                                 "got 'belief'"),
    ("goal_frame=1", "agent config 'goal_frame' must be true or false, got 1"),
    ("features.typ=flat", "unknown key 'typ' in agent config.features (known keys: kwargs, "
                          "type)"),
])
def test_set_overrides_go_through_the_schema(assign, msg):
    with pytest.raises(ConfigError, match=re.escape(msg)):
        load_agent_config("ppo_cv", assignments=[assign])
