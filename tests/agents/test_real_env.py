"""The agents on the real forum env (replayed Edinburgh pedestrians), CI-sized."""

from __future__ import annotations

import math

import pytest
from crowdnav_mif.agents.benchmark import baseline_cell, check_same_episodes, model_cell, run_cell
from crowdnav_mif.agents.config import load_agent_config
from crowdnav_mif.agents.evaluate import END_KEYS, evaluate_model
from crowdnav_mif.agents.train import train

pytestmark = pytest.mark.realdata


def _env(data_dir, predictor="none"):
    return {"data": str(data_dir), "days": ["24Aug"], "density": 1,
            "observation": {"predictor": predictor}}


def test_baselines_see_the_same_held_out_episodes(data_dir):
    res = [run_cell(baseline_cell(b, 1, 2, env=_env(data_dir))) for b in ("straight", "orca")]
    assert check_same_episodes(res)
    for r in res:
        assert r["cell"]["env"]["split"] == "test"
        for rec in r["records"]:
            assert set(END_KEYS) <= set(rec)
            assert rec["success"] + rec["collision"] + rec["timeout"] == 1
            assert math.isnan(rec["time_to_goal"]) != rec["success"]


def test_ci_sized_ppo_trains_saves_and_evaluates_on_the_forum(data_dir, tmp_path):
    cfg = load_agent_config("ppo_none", overrides={
        "env": _env(data_dir),
        "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 2,
                "policy_kwargs": {"net_arch": [16]}},
        "train": {"total_timesteps": 256, "n_envs": 1, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "eval_freq": 128,
                  "n_eval_episodes": 1},
    })
    res = train(cfg, out_dir=tmp_path)
    assert res.timesteps >= 256 and len(res.curve) == 2
    recs, meta = evaluate_model(res.final_model, n_episodes=2)
    assert meta["config"]["env"]["days"] == ["24Aug"] and len(recs) == 2
    cell = model_cell(res.final_model, 2)
    assert cell["env"]["split"] == "test" and cell["label"] == "PPO + none"
    base = run_cell(baseline_cell("straight", 1, 2, env=_env(data_dir)))
    assert check_same_episodes([run_cell(cell), base])


def test_forecast_subset_keeps_top_intentions_and_points(data_dir):
    import numpy as np
    from crowdnav_mif.agents.config import load_agent_config, obs_options
    from crowdnav_mif.agents.train import make_env

    cfg = load_agent_config("ppo_oracle", overrides={"env": _env(data_dir, "oracle")})
    small = make_env(cfg["env_id"], cfg["env"], **{**obs_options(cfg), "goal_frame": False})
    full = make_env(cfg["env_id"], cfg["env"])
    assert "belief" not in small.observation_space.spaces
    # the shipped setups: top 3 intentions at 0.5, 1, 1.5, 2, 3 and 4 s (ppo_forecast.yaml)
    assert small.observation_space["forecast"].shape == (6 * 3 * 6 * 2,)
    o, _ = small.reset(seed=3)
    f, _ = full.reset(seed=3)
    assert small.observation_space.contains(o)
    ref = f["forecast"].reshape(6, 3, 8, 2)[:, :3, [0, 1, 2, 3, 5, 7]].ravel()
    assert np.array_equal(o["forecast"], ref)
    assert np.array_equal(o["forecast_prob"], f["forecast_prob"].reshape(6, 3)[:, :3].ravel())
    assert small.observation_space["forecast_approach"].shape == (6 * 3 * 4,)


def test_goal_frame_constant_forward_action_is_straight_to_goal(data_dir):
    import numpy as np
    from crowdnav_mif.agents.baselines import StraightToGoal
    from crowdnav_mif.agents.train import make_env

    cfg = _env(data_dir, "oracle")
    framed = make_env("CrowdNavForum-v0", cfg, goal_frame=True, drop_observations=["belief"],
                      forecast_subset={"top_n": 2, "points": [1, 3, 5, 7]})
    raw = make_env("CrowdNavForum-v0", cfg)
    o, _ = framed.reset(seed=4)
    r, _ = raw.reset(seed=4)
    assert framed.observation_space.contains(o)
    assert np.allclose(o["robot"][:3], [r["robot"][2], 0.0, r["robot"][2]], atol=1e-5)
    dist = np.hypot(*r["pedestrians"].reshape(-1, 4)[:, :2].T)  # rotation keeps distances
    assert np.allclose(np.hypot(*o["pedestrians"].reshape(-1, 4)[:, :2].T), dist, atol=1e-4)
    straight = StraightToGoal()
    for _ in range(5):
        o, *_ = framed.step(np.array([1.0, 0.0], np.float32))
        r, *_ = raw.step(straight.act(r, raw))
        assert np.allclose(framed.unwrapped.scene().robot_pos, raw.unwrapped.scene().robot_pos,
                           atol=1e-6)
