from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from crowdnav_mif.agents.baselines import ORCAPolicy, StraightToGoal, make_baseline
from crowdnav_mif.agents.evaluate import run_episodes
from crowdnav_mif.agents.stats import summarize
from standin_env import Scene


def _head_on() -> Scene:
    return Scene(np.zeros(2), np.array([1.2, 0.0]), 0.0, np.array([10.0, 0.0]), 0.3, 1.2, 0.2,
                 np.array([[2.0, 0.0]]), np.array([[-1.0, 0.0]]), 0.3, (0, 12, 0, 8))


def test_orca_sidesteps_a_head_on_pedestrian():
    v = ORCAPolicy().velocity(_head_on())
    assert np.linalg.norm(v) <= 1.2 + 1e-6
    assert abs(v[1]) > 0.1 or v[0] < 0.5  # turns away or slows down


def test_orca_goes_straight_in_an_empty_scene():
    s = _head_on()
    s.ped_pos, s.ped_vel = np.zeros((0, 2)), np.zeros((0, 2))
    assert ORCAPolicy().velocity(s) == pytest.approx([1.2, 0.0], abs=1e-4)


def test_baselines_on_the_standin_env_and_unknown_name():
    env = gym.make("standin_env:StandIn-v0", config={"density": 2})
    straight = summarize([r.as_row() for r in run_episodes(env, StraightToGoal(), range(10))])
    orca = summarize([r.as_row() for r in run_episodes(env, make_baseline("orca"), range(10))])
    assert orca["collision"].value < straight["collision"].value
    msg = "unknown baseline 'rvo' \\(known: random, stay, straight, orca, mpc\\)"
    with pytest.raises(ValueError, match=msg):
        make_baseline("rvo")
