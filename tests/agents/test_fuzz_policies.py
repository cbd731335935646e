"""Fuzz test of policy loading: a hundred seeded corrupted policy zips."""

from __future__ import annotations

import fuzz_policies
import gymnasium as gym
import pytest
from crowdnav_mif.agents.artifact import META_ENTRY, PolicyLoadError, load_model, stamp_model
from fuzz_policies import standin_config
from standin_env import STANDIN


@pytest.fixture(scope="module")
def small_policy(tmp_path_factory):
    from stable_baselines3 import PPO

    d = tmp_path_factory.mktemp("policy")
    env = gym.make(STANDIN)
    model = PPO("MultiInputPolicy", env, n_steps=64, batch_size=64, seed=0,
                policy_kwargs={"net_arch": [8]})
    path = d / "small.zip"
    model.save(path)
    stamp_model(path, {"format": 1, "config": standin_config(), "seed": 0})
    path.with_suffix(".json").unlink()
    return path


def test_corrupted_policy_zips(tmp_path, small_policy):
    counts, bad = fuzz_policies.run_fuzz(tmp_path, small_policy, 0, 100, load_model,
                                         META_ENTRY, (PolicyLoadError,))
    assert counts["tried"] == 100 and bad == [], f"{counts}: {bad[:5]}"


def test_torn_policy_error_names_the_file(tmp_path, small_policy):
    from crowdnav_mif.cli import main

    torn = tmp_path / "torn.zip"
    torn.write_bytes(small_policy.read_bytes()[:2000])
    with pytest.raises(PolicyLoadError, match=f"unreadable policy zip {torn}: BadZipFile"):
        load_model(torn)
    assert main(["benchmark", "--models", str(tmp_path), "--baselines", "--episodes", "1",
                 "--out", str(tmp_path / "b")]) == 1  # not silently skipped
