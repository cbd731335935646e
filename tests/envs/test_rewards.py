"""Reward terms against hand-computed values."""

from __future__ import annotations

import numpy as np
from crowdnav_mif.envs.rewards import (
    StepOutcome,
    compute_rewards,
    default_reward_config,
    forecast_intrusion,
    prediction_intrusion,
)


def _traj(points) -> np.ndarray:
    """One pedestrian, one trajectory, H points (1, 1, H, 2)."""
    return np.asarray(points, float)[None, None]


def test_prediction_intrusion_is_the_earliest_weighted_intrusion() -> None:
    robot = np.array([0.0, 0.0])
    # points at 2.0, 0.5, 0.3 m from the robot; contact 0.6 m: points 2 and 3 intrude
    traj = _traj([[2.0, 0.0], [0.5, 0.0], [0.0, 0.3]])
    assert prediction_intrusion(robot, traj, np.array([[1.0]]), 0.6) == 0.125  # 2^-(2+1)
    assert prediction_intrusion(robot, traj, np.array([[0.4]]), 0.6) == 0.4 * 0.125
    # point 1 intrudes: 2^-(1+1) = 0.25, whatever comes later
    traj1 = _traj([[0.1, 0.0], [3.0, 0.0], [0.0, 0.0]])
    assert prediction_intrusion(robot, traj1, np.array([[1.0]]), 0.6) == 0.25
    assert prediction_intrusion(robot, _traj([[5.0, 5.0]] * 3), np.array([[1.0]]), 0.6) == 0.0


def test_prediction_intrusion_worst_over_pedestrians_and_trajectories() -> None:
    traj = np.zeros((2, 2, 2, 2))
    traj[:] = 10.0
    traj[0, 1, 1] = [0.2, 0.0]  # ped 0, trajectory 1 (p 0.3), point 2: 0.3 * 0.125
    traj[1, 0, 0] = [0.0, 0.2]  # ped 1, trajectory 0 (p 0.1), point 1: 0.1 * 0.25
    prob = np.array([[0.7, 0.3], [0.1, 0.0]])
    assert np.isclose(prediction_intrusion(np.zeros(2), traj, prob, 0.6), 0.0375)
    assert prediction_intrusion(np.zeros(2), np.zeros((0, 3, 8, 2)), np.zeros((0, 3)), 0.6) == 0


def test_prediction_intrusion_weight_and_default_off() -> None:
    cfg = default_reward_config()
    out = StepOutcome(False, False, False, 0.0, 5.0, 5.0, prediction_intrusion=0.125)
    assert compute_rewards(out, cfg)["prediction_intrusion"] == 0.0
    cfg["prediction_intrusion"] = -20.0
    assert compute_rewards(out, cfg)["prediction_intrusion"] == -2.5


def test_forecast_intrusion_hand_computed() -> None:
    # robot at 0 moving +x at 1 m/s; forecast point at t = 1 s is at (1, 0.2): overlap 0.4 m
    traj = _traj([[5.0, 5.0], [1.0, 0.2]])
    v = forecast_intrusion(np.zeros(2), np.array([1.0, 0.0]), traj, np.array([[0.5]]),
                           np.array([0.5, 1.0]), 0.6, 0.8)
    assert np.isclose(v, 0.5 * 0.8 * 0.4)


def _standing_robot_env(track_factory, rewards, predictor):
    from crowdnav_mif.envs.crowd import ReplayCrowd
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    ped = track_factory(0, "H", 0, (15.0, 6.0), (0.2, 6.0), 1.0)
    env = CrowdNavForumEnv({"observation": {"predictor": predictor}, "spawn_clearance": 0.0,
                            "rewards": rewards}, crowd=ReplayCrowd([ped], split="all"))
    seed = 0
    while True:  # a window that starts with the pedestrian well to the right of x = 6
        env.reset(seed=seed)
        if env.scene().ped_pos[0, 0] > 10.0:
            break
        seed += 1
    env.world.reset(np.array([6.0, 6.0]))  # the robot stands on the pedestrian's line
    return env


def test_prediction_intrusion_in_the_env_oracle_control(track_factory) -> None:
    """With no forecast in the observation, the oracle-sourced term still warns ahead."""
    rewards = {"prediction_intrusion": -20.0, "prediction_source": "oracle"}
    env = _standing_robot_env(track_factory, rewards, "none")
    assert "forecast" not in env.observation_space.spaces
    vals = []
    for _ in range(40):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        vals.append(info["rewards"]["prediction_intrusion"])
        if term or trunc:
            break
    vals = np.array(vals)
    assert vals.min() == -20.0 * 0.25  # the pedestrian's next forecast point reaches it
    first = int(np.flatnonzero(vals < 0)[0])
    assert vals[first] > vals.min() and first > 0  # first seen far ahead: a small penalty
    off = _standing_robot_env(track_factory, {"prediction_intrusion": -20.0}, "none")
    _, _, _, _, info = off.step(np.zeros(2, np.float32))  # no forecast anywhere: 0
    assert info["rewards"]["prediction_intrusion"] == 0.0


def test_prediction_source_is_checked() -> None:
    import pytest
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    with pytest.raises(ValueError, match="'rewards.prediction_source' must be one of"):
        CrowdNavForumEnv({"rewards": {"prediction_source": "psychic"}}, crowd="synthetic")
