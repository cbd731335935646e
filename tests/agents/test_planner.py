"""The forecast-driven MPC planner: avoidance of a head-on pedestrian, cost terms, cells."""

from __future__ import annotations

import json

import numpy as np
import pytest
from crowdnav_mif.agents.baselines import StraightToGoal, make_baseline
from crowdnav_mif.agents.benchmark import check_same_episodes, planner_cell, pooled_rows, run_grid
from crowdnav_mif.agents.planner import MPCPlanner
from crowdnav_mif.envs.crowd import ReplayCrowd
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

from crowdnav_mif.data.types import Track


def _head_on_env(predictor: str) -> tuple[CrowdNavForumEnv, float]:
    """A pedestrian walking -x along y = 6 at 1 m/s; the robot's start is scripted later."""
    a, b = np.array([15.0, 6.0]), np.array([0.2, 6.0])
    xy = a + (b - a) * np.linspace(0.0, 1.0, 149)[:, None]
    env = CrowdNavForumEnv(
        {"observation": {"predictor": predictor, "k_nearest": 10, "forecast_mode": "online"},
         "spawn_clearance": 0.0},
        crowd=ReplayCrowd([Track("H:P0", "H", 0, xy, 0)], split="all"),
    )
    for seed in range(200):  # a window with the pedestrian at x in (11, 13), tracked >= 1 s
        env.reset(seed=seed)
        x_ped = float(env.scene().ped_pos[0, 0])
        if 11.0 < x_ped < 13.0 and env._episode.start_rel[0] <= -10:
            return env, x_ped
    raise AssertionError("no window")


def _run(env: CrowdNavForumEnv, x_ped: float, policy) -> dict:
    env.world.reset(np.array([x_ped - 7.0, 6.0]))  # on the pedestrian's line, facing it
    env.goal = np.array([x_ped + 1.0, 6.0])  # behind the pedestrian: it must be passed
    obs, *_ = env.step(np.zeros(2, np.float32))  # observe from the scripted start
    policy.reset(env)
    for _ in range(200):
        obs, _, term, trunc, info = env.step(policy.act(obs, env))
        if term or trunc:
            return info
    raise AssertionError("no end")


@pytest.mark.parametrize("predictor", ["oracle", "cv"])
def test_mpc_avoids_a_head_on_pedestrian(predictor):
    env, x_ped = _head_on_env(predictor)
    assert _run(env, x_ped, StraightToGoal())["collision"]  # the scene is a real threat
    env, x_ped = _head_on_env(predictor)
    info = _run(env, x_ped, make_baseline("mpc"))
    assert info["success"] and not info["collision"]
    assert info["min_distance"] > 0.0


def test_costs_prefer_dodging_and_progress():
    p = MPCPlanner(horizon_s=2.0)
    p.setup(10, None, None, 1.2, 0.3, 0.6, (-100.0, -100.0, 100.0, 100.0), 0.3)
    assert len(p.times) == 20
    goal = np.array([8.0, 0.0])
    cands = np.array([[1.2, 0.0], [0.0, 1.2], [-1.2, 0.0], [0.0, 0.0]])
    # no pedestrians: full speed to the goal is best, away from it worst
    free = p.costs(cands, goal, np.zeros(2), np.zeros((0, 20, 2)), np.zeros(0))
    assert np.argmin(free) == 0 and np.argmax(free) == 2
    # a pedestrian coming head-on along the line: sidestepping beats driving into it
    ped = np.stack([np.array([2.0, 0.0]) - np.array([1.0, 0.0]) * t for t in p.times])[None]
    c = p.costs(cands, goal, np.zeros(2), ped, np.ones(1))
    assert c[1] < c[0] and c[0] > free[0] + 5.0
    # the expected cost scales with the trajectory's probability
    half = p.costs(cands, goal, np.zeros(2), ped, np.full(1, 0.5))
    assert half[0] - free[0] == pytest.approx((c[0] - free[0]) / 2)


@pytest.mark.parametrize(("mode", "expected"), [
    ("probability", [0.6, 0.3, 0.1, 1.0]), ("uniform", [1 / 3, 1 / 3, 1 / 3, 1.0]),
    ("top1", [1.0, 1.0]),
])
def test_mode_weights_weigh_a_pedestrian_s_trajectories(mode, expected):
    # two pedestrians: three forecast trajectories (0.6 / 0.3 / 0.1) and one (a lone mode)
    p = MPCPlanner(mode_weights=mode)
    p.setup(2, (2, 3, 8, 2), (np.arange(8) + 1) * 0.5, 1.2, 0.3, 0.6,
            (-100.0, -100.0, 100.0, 100.0), 0.3)
    traj = np.zeros((2, 3, 8, 2), np.float32)
    traj[0, :, :, 0] = np.arange(1, 9) * np.array([1.0, 2.0, 3.0])[:, None]
    traj[1, 0] = 5.0
    prob = np.array([[0.6, 0.3, 0.1], [1.0, 0.0, 0.0]], np.float32)
    obs = {"pedestrians": np.zeros(8, np.float32), "pedestrians_mask": np.ones(2, np.float32),
           "forecast": traj.ravel(), "forecast_prob": prob.ravel()}
    pos, w = p.futures(obs)
    assert w.tolist() == pytest.approx(expected)
    assert len(pos) == len(expected)
    if mode == "top1":  # the 0.6 trajectory of the first pedestrian, then the lone one
        assert pos[0, -1, 0] == pytest.approx(8.0) and pos[1, -1, 0] == pytest.approx(5.0)


def test_mode_weights_at_default_keep_the_stored_cell_keys():
    assert "mode_weights" not in MPCPlanner.default_config()
    assert MPCPlanner().mode_weights == "probability"
    cell = planner_cell("cv", 3, 5, mode_weights="top1")
    assert cell["policy_kwargs"]["mode_weights"] == "top1"


@pytest.mark.realdata
def test_planner_cells_on_the_forum(data_dir, tmp_path, monkeypatch):
    env = {"data": str(data_dir), "days": ["24Aug"], "observation": {"forecast_mode": "online"}}
    cells = [planner_cell(p, 1, 2, env=env) for p in ("none", "cv", "oracle")]
    assert [c["label"] for c in cells] == ["mpc + none", "mpc + cv", "mpc + oracle"]
    assert cells[1]["env"]["observation"]["predictor"] == "cv"
    assert cells[1]["env"]["split"] == "test"
    results = run_grid(cells, workers=1, progress=False, cache=tmp_path)
    assert check_same_episodes(results) and len(list(tmp_path.glob("*.json"))) == 3
    rows = pooled_rows(results)
    assert all(r["episodes"] == 2 and "at_fault" in r for r in rows)

    def no_run(cell):
        raise AssertionError("a cached cell ran again")

    monkeypatch.setattr("crowdnav_mif.agents.benchmark.run_cell", no_run)
    again = run_grid(cells, workers=1, progress=False, cache=tmp_path)
    assert json.dumps([r["records"] for r in again]) == json.dumps([r["records"] for r in results])



def test_split_cell_pools_back_into_one_row(standin_path):
    from crowdnav_mif.agents.benchmark import baseline_cell, run_cell, split_cell

    cell = baseline_cell("straight", 2, 5, standin_path, record_trajectories=1)
    parts = split_cell(cell, 2)
    assert [p["episodes"] for p in parts] == [{"start": 0, "n": 2}, {"start": 2, "n": 2},
                                             {"start": 4, "n": 1}]
    assert [p["record_trajectories"] for p in parts] == [1, 0, 0]
    whole, pieces = run_cell(cell), [run_cell(p) for p in parts]
    assert check_same_episodes([*pieces, *pieces])
    (row,) = pooled_rows(pieces)
    assert row["episodes"] == 5 and row["success"] == whole["summary"]["success"]
    assert row["success_by_seed"] == [100 * whole["summary"]["success"]]
