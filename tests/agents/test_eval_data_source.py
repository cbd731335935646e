"""A real-data policy is never silently evaluated on the synthetic crowd."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from crowdnav_mif.agents.evaluate import evaluate_model, require_training_data

from crowdnav_mif.cli import main
from crowdnav_mif.paths import DataNotFoundError

POLICY = Path(__file__).resolve().parents[2] / "agents" / "policies" / "ppo_none-d3.zip"


@pytest.fixture
def no_data(monkeypatch, tmp_path):
    monkeypatch.delenv("CROWDNAV_MIF_DATA", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))  # no default data directory either
    return tmp_path / "crowdnav-mif" / "edinburgh"


def test_real_data_policy_without_data_is_an_error(no_data, capsys):
    msg = (f"{POLICY} was trained on the Edinburgh data, but no data directory is configured "
           f"(none at {no_data}); set $CROWDNAV_MIF_DATA rather than evaluate it on the "
           "synthetic crowd")
    with pytest.raises(DataNotFoundError, match=re.escape(msg)):
        evaluate_model(POLICY, n_episodes=1)
    assert main(["evaluate", str(POLICY), "--episodes", "1"]) == 1
    assert capsys.readouterr().err.strip() == f"crowdnav-mif evaluate: error: {msg}"


def test_synthetic_trained_model_may_use_the_synthetic_crowd(no_data):
    meta = {"config": {"env_id": "CrowdNavForum-v0"}, "data_source": "synthetic"}
    require_training_data("m.zip", meta, {})
    with pytest.raises(DataNotFoundError):
        require_training_data("m.zip", {**meta, "data_source": "edinburgh"}, {})
    require_training_data("m.zip", {"config": {"env_id": "standin_env:StandIn-v0"}}, {})


@pytest.mark.realdata
def test_evaluation_records_the_crowd_it_ran_on(data_dir):
    recs, meta = evaluate_model(POLICY, n_episodes=1, env_overrides={"days": ["06Sep"],
                                                                     "density": 1})
    assert len(recs) == 1 and meta["eval_data_source"] == "edinburgh"
