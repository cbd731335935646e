"""Forecast features, the residual planner wrapper and the sharded vec env."""

from __future__ import annotations

import numpy as np
import pytest
from crowdnav_mif.agents.obs_wrappers import ForecastFeatures, closest_approach
from crowdnav_mif.agents.planner import MPCPlanner
from crowdnav_mif.agents.residual import ResidualPlanner
from crowdnav_mif.agents.rollout import make_env

ENV = "CrowdNavForum-v0"
SYNTH_CV = {"density": 1, "observation": {"predictor": "cv", "forecast_mode": "online"}}


def test_closest_approach_against_hand_values() -> None:
    times = np.array([0.0, 1.0, 2.0])
    # a pedestrian standing 4 m ahead; the robot drives at it at 1 m/s: gap 4-0.5, 3-0.5, 2-0.5
    traj = np.array([[4.0, 0.0], [4.0, 0.0], [4.0, 0.0]])
    gap, when = closest_approach(traj, np.array([1.0, 0.0]), times, contact=0.5)
    assert gap == pytest.approx(1.5) and when == 2.0
    # walking toward the robot at 2 m/s while the robot stands: overlap at t = 2
    traj = np.array([[4.0, 0.0], [2.0, 0.0], [0.0, 0.0]])
    gap, when = closest_approach(traj, np.zeros(2), times, contact=0.5)
    assert gap == pytest.approx(-0.5) and when == 2.0
    # crossing 3 m to the side: nearest now-ish point (3, 0) then (3, 3) -> t = 0, gap 2.5
    traj = np.array([[0.0, 3.0], [3.0, 3.0], [6.0, 3.0]])
    gap, when = closest_approach(traj, np.zeros(2), times, contact=0.5)
    assert gap == pytest.approx(2.5) and when == 0.0


def test_forecast_features_match_the_forecast_and_zero_padding() -> None:
    env = make_env(ENV, SYNTH_CV, forecast_features=True)
    wrapper = env.env
    assert isinstance(wrapper, ForecastFeatures)
    k, n, h = wrapper.k, wrapper.n, wrapper.h
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(10):
            obs, *_ = env.step(np.array([0.5, 0.0], np.float32))
            assert env.observation_space.contains(obs)
        feats = obs["forecast_approach"].reshape(k, n, 4)
        prob = obs["forecast_prob"].reshape(k, n)
        mask = obs["pedestrians_mask"] > 0.5
        assert np.all(feats[~mask] == 0) and np.all(feats[prob == 0] == 0)
        i = int(np.argmax(mask))
        if not mask[i]:
            continue
        now = obs["pedestrians"].reshape(k, 4)[i, :2]
        traj = np.concatenate([now[None], obs["forecast"].reshape(k, n, h, 2)[i, 0]])
        gap, when = closest_approach(traj, obs["robot"][3:5], wrapper.times, wrapper.contact)
        assert feats[i, 0, 0] == pytest.approx(np.clip(gap, -1, 5) / 5, abs=1e-5)
        assert feats[i, 0, 1] == pytest.approx(when / wrapper.times[-1], abs=1e-6)


def test_forecast_features_need_a_forecast() -> None:
    with pytest.raises(ValueError, match="forecast_features needs a forecast"):
        make_env(ENV, {"observation": {"predictor": "none"}}, forecast_features=True)


def _episode(env, act) -> tuple[list[np.ndarray], dict]:
    obs, _ = env.reset(seed=4)
    positions = []
    for _ in range(400):
        obs, _, term, trunc, info = env.step(act(obs))
        positions.append(np.asarray(env.unwrapped.scene().robot_pos, float))
        if term or trunc:
            return positions, info
    raise AssertionError("no episode end")


def test_zero_residual_is_the_planner() -> None:
    res = make_env(ENV, SYNTH_CV, residual={"scale": 0.5})
    assert isinstance(res.env, ResidualPlanner)
    got, _ = _episode(res, lambda obs: np.zeros(2, np.float32))
    plain = make_env(ENV, SYNTH_CV)
    planner = MPCPlanner()
    obs, _ = plain.reset(seed=4)
    planner.reset(plain)
    want = []
    for _ in range(len(got)):
        obs, *_ = plain.step(planner.act(obs, plain))
        want.append(np.asarray(plain.unwrapped.scene().robot_pos, float))
    np.testing.assert_allclose(np.array(got), np.array(want), atol=1e-9)


def test_residual_correction_moves_the_robot_and_stays_within_v_max() -> None:
    env = make_env(ENV, SYNTH_CV, residual={"scale": 1.0})
    obs, _ = env.reset(seed=1)
    u = env.unwrapped
    plan = obs["planner_velocity"] * u.v_max
    env.step(np.array([-1.0, -1.0], np.float32))
    v = np.asarray(u.scene().robot_vel, float)
    assert np.hypot(*v) <= u.v_max + 1e-6
    assert np.hypot(*(v - plan)) > 0.1  # the correction was applied


def test_residual_rejects_bad_scale() -> None:
    with pytest.raises(ValueError, match="residual.scale must be in"):
        make_env(ENV, SYNTH_CV, residual={"scale": 0.0})


def test_residual_policy_trains_saves_and_loads(tmp_path) -> None:
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.rollout import load_policy, run_episode
    from crowdnav_mif.agents.train import train

    cfg = load_agent_config("ppo_cv", overrides={
        "env": {"density": 1, "split": "train", "observation": {"forecast_mode": "online"}},
        "eval_env": {}, "residual": {"scale": 0.5}, "forecast_features": True,
        "features": {"type": "attention", "kwargs": {"hidden": 8, "heads": 2}},
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1,
                "policy_kwargs": {"net_arch": [8], "log_std_init": -1.0}},
        "train": {"total_timesteps": 64, "n_envs": 2, "vec_env": "dummy",
                  "progress_bar": False, "tensorboard": False, "checkpoint_freq": 0,
                  "eval_freq": 0},
    })
    res = train(cfg, out_dir=tmp_path)
    model, meta = load_model(res.final_model)
    assert "planner_velocity" in model.observation_space.spaces
    assert meta["config"]["residual"] == {"scale": 0.5}
    setup = load_policy(res.final_model, env_overrides={"split": "train"})
    env = setup.make_env()
    assert any(isinstance(w, ResidualPlanner) for w in _wrappers(env))
    rec = run_episode(env, setup.policy, seed=3)
    again = run_episode(setup.make_env(), load_policy(res.final_model, env_overrides={
        "split": "train"}).policy, seed=3)
    assert rec.steps > 0  # the reloaded policy drives the same episode
    assert (rec.steps, rec.reward_sum, rec.success) == (again.steps, again.reward_sum,
                                                        again.success)


def _wrappers(env) -> list:
    out = []
    while hasattr(env, "env"):
        out.append(env)
        env = env.env
    return out


@pytest.mark.parametrize("name", ["ppo_oracle_reward", "ppo_residual_cv", "ppo_cv",
                                  "ppo_residual_none", "ppo_residual_oracle"])
def test_ci_sized_training_run_of_each_new_setup(tmp_path, name) -> None:
    """Each shipped setup of the prediction-aware table trains and loads (synthetic crowd)."""
    from crowdnav_mif.agents.artifact import load_model
    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.train import train

    cfg = load_agent_config(name, overrides={
        "env": {"density": 1, "observation": {"forecast_mode": "online"}},
        "features": {"type": "attention", "kwargs": {"hidden": 8, "heads": 2}},
        "ppo": {"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        "train": {"total_timesteps": 64, "n_envs": 2, "progress_bar": False,
                  "tensorboard": False, "checkpoint_freq": 0, "eval_freq": 0},
    })
    res = train(cfg, out_dir=tmp_path)
    model, meta = load_model(res.final_model)
    assert res.timesteps == 64 and meta["config"]["name"] == name
    rewards = meta["config"]["env"].get("rewards", {})
    if name.startswith("ppo_residual"):
        assert "planner_velocity" in model.observation_space.spaces
    if name == "ppo_oracle_reward":
        assert rewards["prediction_source"] == "oracle"
        assert "forecast" not in model.observation_space.spaces
    elif name == "ppo_residual_none":  # no forecast to read and no prediction term
        assert rewards.get("prediction_intrusion", 0.0) == 0.0
        assert "forecast" not in model.observation_space.spaces
    else:
        assert rewards["prediction_intrusion"] == -20.0
        assert "forecast_approach" in model.observation_space.spaces


def test_table_labels_name_residual_and_reward_control() -> None:
    from crowdnav_mif.agents.benchmark import model_label

    reward = {"env": {"rewards": {"prediction_intrusion": -20.0}}}
    assert model_label(reward, "cv") == "PPO + cv"
    assert model_label({"env": {}}, "none") == "PPO + none"
    assert model_label({"residual": {"scale": 0.5}, **reward}, "mif-wlstm") == \
        "PPO residual + mif-wlstm"
    control = {"env": {"rewards": {"prediction_source": "oracle", "prediction_intrusion": -20}}}
    assert model_label(control, "none") == "PPO + none, oracle reward"
    assert model_label(control, "oracle") == "PPO + oracle"
    # the reward ablation: a forecast in the observation, no prediction-aware term
    off = {"env": {"rewards": {"prediction_intrusion": 0.0}}}
    assert model_label(off, "mif-wlstm") == "PPO + mif-wlstm, no prediction reward"
    assert model_label({"env": {}}, "cv") == "PPO + cv"  # no rewards entry: the plain label
    cloned = {"bc": {"episodes": 300}, "env": {}}
    assert model_label(cloned, "mif-wlstm") == "BC + PPO + mif-wlstm"
    assert model_label({**cloned, "residual": {"scale": 0.5}}, "cv") == "BC + PPO residual + cv"
    assert model_label({"bc": {}, "env": {}}, "cv") == "PPO + cv"  # bc off: not cloned
    assert model_label(cloned, "oracle", timesteps=0) == "BC only + oracle"  # before PPO
    assert model_label({**cloned, "residual": {"scale": 0.5}}, "cv", timesteps=0) == \
        "BC only residual + cv"
    assert model_label(cloned, "cv", timesteps=2048) == "BC + PPO + cv"


def test_gymnasium_check_env_passes_on_the_whole_wrapper_stack() -> None:
    """Every agent-side wrapper records its constructor args (check_env recreates the env)."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = make_env(ENV, SYNTH_CV, forecast_features=True, residual={"scale": 0.5},
                   goal_frame=True, forecast_subset={"top_n": 3, "points": [0, 1, 2, 3, 5, 7]})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    problems = [str(w.message) for w in caught if "wrapper applied" not in str(w.message)]
    assert problems == []
