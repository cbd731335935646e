from __future__ import annotations

import numpy as np
from crowdnav_mif.envs.crowd import ReplayCrowd
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv
from crowdnav_mif.envs.world import PedMotion, World

from crowdnav_mif import forum


def test_head_on_collision_detected_by_pymunk():
    world = World(forum.FLOOR, 0.3, 0.3, 0.1)
    world.reset(np.array([4.0, 6.0]))
    # one pedestrian walking at 1 m/s toward the robot, which drives at 1.2 m/s
    t = np.arange(60)
    pos = np.stack([12.0 - 1.0 * 0.1 * t, np.full(60, 6.0)], axis=1)[:, None, :]
    motion = PedMotion.from_positions(pos, 0.1)
    hit = None
    for k in range(59):
        contacts = world.step((1.2, 0.0), motion, k)
        if contacts.peds:
            hit = k
            break
    assert hit is not None and contacts.peds == {0}
    gap = abs(pos[hit + 1, 0, 0] - world.robot_pos[0]) - 0.6
    assert -0.25 < gap < 0.0  # first overlap, not earlier or much later
    # the closing speed is 2.2 m/s over 8 m - 0.6 m of gap: 3.36 s
    assert hit + 1 == int(np.ceil((8.0 - 0.6) / 2.2 / 0.1))


def test_no_contact_when_passing_clear():
    world = World(forum.FLOOR, 0.3, 0.3, 0.1)
    world.reset(np.array([4.0, 6.0]))
    t = np.arange(60)
    pos = np.stack([12.0 - 0.1 * t, np.full(60, 6.7)], axis=1)[:, None, :]  # 0.1 m clear
    motion = PedMotion.from_positions(pos, 0.1)
    for k in range(59):
        assert not world.step((1.2, 0.0), motion, k).peds


def test_walls_keep_the_robot_on_the_floor():
    world = World(forum.FLOOR, 0.3, 0.3, 0.1)
    world.reset(np.array([1.0, 1.0]))
    motion = PedMotion.from_positions(np.full((40, 0, 2), np.nan), 0.1)
    walls = 0
    for k in range(39):
        walls += world.step((-1.2, -1.2), motion, k).wall
    assert walls > 0
    assert np.allclose(world.robot_pos, [0.3, 0.3], atol=1e-6)


def test_env_head_on_collision_terminates(track_factory):
    # a pedestrian walks along y = 6 toward x = 0; the robot drives straight at it
    ped = track_factory(0, "H", 0, (15.0, 6.0), (0.2, 6.0), 1.0)
    env = CrowdNavForumEnv({"observation": {"predictor": "none"}, "spawn_clearance": 0.0},
                           crowd=ReplayCrowd([ped], split="all"))
    seed = 0
    while True:  # a window that starts with the pedestrian far enough to the right
        env.reset(seed=seed)
        x_ped = env.scene().ped_pos[0, 0]
        if x_ped > 7.0:
            break
        seed += 1
    env.world.reset(np.array([x_ped - 5.0, 6.0]))  # scripted start on the pedestrian's line
    for _ in range(100):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc:
            break
    assert term and info["collision"] and not info["success"]
    assert info["rewards"]["collision"] == -20.0
    assert info["min_distance"] < 0.0
