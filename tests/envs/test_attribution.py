"""Collision attribution: the rule on its inputs and on hand-built scenes in the env."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crowdnav_mif.envs.attribution import NO_CONTACT, REASONS, attribute, judge, judge_contacts
from crowdnav_mif.envs.crowd import ReplayCrowd
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

from crowdnav_mif.data.types import Track


@pytest.mark.parametrize(("speed", "age", "approach", "verdict"), [
    (1.2, 5.0, 1.2, (True, "robot_drove_in")),
    (1.2, 0.5, 1.2, (False, "appeared")),
    (0.2, 5.0, 0.2, (False, "stopped")),
    (1.2, 5.0, -0.5, (False, "not_approaching")),
    (1.2, 5.0, 0.29, (False, "not_approaching")),
    (0.3, 1.0, 0.3, (True, "robot_drove_in")),  # thresholds are inclusive for "at fault"
])
def test_rule_on_its_inputs(speed, age, approach, verdict):
    assert judge(speed, age, approach) == verdict
    assert verdict[1] in REASONS


def test_attribute_computes_the_inputs():
    # robot at the origin moving +x at 1 m/s; pedestrian 0.6 m ahead walking -x at 0.5 m/s
    a = attribute(np.zeros(2), np.array([1.0, 0.0]), np.array([0.6, 0.0]),
                  np.array([-0.5, 0.0]), ped_age=3.0)
    assert a.at_fault and a.reason == "robot_drove_in"
    assert (a.robot_speed, a.robot_approach, a.ped_approach) == (1.0, 1.0, 0.5)
    assert a.closing_speed == 1.5 and (a.rel_vx, a.rel_vy) == (-1.5, 0.0)
    info = a.as_info()
    assert info["at_fault"] is True and info["fault_reason"] == "robot_drove_in"
    assert set(info) == set(NO_CONTACT)
    rear = attribute(np.zeros(2), np.array([0.5, 0.0]), np.array([-0.6, 0.0]),
                     np.array([1.5, 0.0]), ped_age=3.0)
    assert judge_contacts([rear, a]) is a  # an at-fault contact decides


def _standing(k: int, xy, n: int = 600, start: int = 0, day: str = "S") -> Track:
    return Track(f"{day}:P{k}", day, start, np.tile(np.asarray(xy, float), (n, 1)), 0)


def _walking(k: int, a, b, speed: float, day: str = "S") -> Track:
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(np.linalg.norm(b - a) / (speed * 0.1)) + 1
    return Track(f"{day}:W{k}", day, 0, a + (b - a) * np.linspace(0, 1, n)[:, None], 0)


def _env(tracks) -> CrowdNavForumEnv:
    return CrowdNavForumEnv({"observation": {"predictor": "none"}, "spawn_clearance": 0.0},
                            crowd=ReplayCrowd(tracks, split="all"))


def _reset_where(env: CrowdNavForumEnv, ok) -> None:
    """Reset with the first seed whose episode satisfies ``ok(env)``."""
    for seed in range(500):
        env.reset(seed=seed)
        if ok(env):
            return
    raise AssertionError("no seed gives the scene")


def _drive(env: CrowdNavForumEnv, robot_xy, v_world, goal=(0.5, 0.5)) -> dict:
    """Place the robot, then command ``v_world`` [m/s] until the episode ends."""
    env.world.reset(np.asarray(robot_xy, float))
    env.goal = np.asarray(goal, float)
    action = env.velocity_to_action(np.asarray(v_world, float))
    for _ in range(300):
        _, _, term, trunc, info = env.step(action)
        if term or trunc:
            return info
    raise AssertionError("the episode did not end")


def test_robot_hits_a_standing_pedestrian_at_fault():
    env = _env([_standing(0, (8.0, 6.0))])
    _reset_where(env, lambda e: e._episode.start_rel[0] <= -20)  # tracked for >= 2 s
    info = _drive(env, (6.0, 6.0), (1.2, 0.0))
    assert info["collision"] and info["at_fault"]
    assert info["fault_reason"] == "robot_drove_in"
    assert info["contact_robot_speed"] == pytest.approx(1.2, abs=0.01)
    assert info["contact_ped_age"] >= 2.0 and info["contact_closing_speed"] > 1.0


def test_pedestrian_walks_into_a_standing_robot_not_at_fault():
    env = _env([_walking(0, (14.0, 6.0), (1.0, 6.0), 1.0)])
    _reset_where(env, lambda e: 9.0 < e.scene().ped_pos[0, 0] < 12.0
                 and e._episode.start_rel[0] <= -10)
    x_ped = env.scene().ped_pos[0, 0]
    info = _drive(env, (x_ped - 3.0, 6.0), (0.0, 0.0))
    assert info["collision"] and not info["at_fault"]
    assert info["fault_reason"] == "stopped" and info["contact_robot_speed"] < 0.3


def test_rear_end_while_the_robot_moves_away_not_at_fault():
    env = _env([_walking(0, (1.0, 6.0), (15.0, 6.0), 1.6)])
    _reset_where(env, lambda e: 2.0 < e.scene().ped_pos[0, 0] < 4.0
                 and e._episode.start_rel[0] <= -10)
    x_ped = env.scene().ped_pos[0, 0]
    info = _drive(env, (x_ped + 1.5, 6.0), (0.5, 0.0), goal=(15.0, 1.0))
    assert info["collision"] and not info["at_fault"]
    assert info["fault_reason"] == "not_approaching"
    assert info["contact_robot_approach"] == pytest.approx(-0.5, abs=0.05)
    assert info["contact_ped_approach"] == pytest.approx(1.6, abs=0.1)


def test_head_on_at_fault():
    env = _env([_walking(0, (14.0, 6.0), (1.0, 6.0), 1.0)])
    _reset_where(env, lambda e: 10.0 < e.scene().ped_pos[0, 0] < 13.0
                 and e._episode.start_rel[0] <= -10)
    x_ped = env.scene().ped_pos[0, 0]
    info = _drive(env, (x_ped - 4.0, 6.0), (1.2, 0.0), goal=(15.0, 1.0))
    assert info["collision"] and info["at_fault"] and info["fault_reason"] == "robot_drove_in"
    assert info["contact_closing_speed"] == pytest.approx(2.2, abs=0.1)


def test_pedestrian_appearing_next_to_the_robot_not_at_fault():
    # a far pedestrian keeps the window busy; the near one appears at step 300
    env = _env([_standing(0, (1.0, 1.0), n=900), _standing(1, (8.0, 6.0), n=300, start=300)])
    _reset_where(env, lambda e: e._episode.n == 2 and 10 <= e._episode.start_rel[1] <= 200)
    appear = int(env._episode.start_rel[1])
    env.world.reset(np.array([3.0, 10.0]))
    env.goal = np.array([0.5, 10.0])
    for _ in range(appear // env.frame_skip - 1):  # wait, out of the way
        env.step(np.zeros(2, np.float32))
    info = _drive(env, (7.1, 6.0), (1.2, 0.0), goal=(15.0, 1.0))
    assert info["collision"] and not info["at_fault"] and info["fault_reason"] == "appeared"
    assert info["contact_ped_age"] < 1.0


def test_no_collision_reports_no_verdict():
    env = _env([_standing(0, (1.0, 1.0))])
    env.reset(seed=0)
    info = _drive(env, (8.0, 6.0), (1.2, 0.0), goal=(9.0, 6.0))
    assert info["success"] and info["at_fault"] is False and info["fault_reason"] == ""
    assert math.isnan(info["contact_robot_speed"])
