from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

import crowdnav_mif
from crowdnav_mif.config import ConfigError

FAST = {"synthetic": {"duration_s": 120.0}, "days": ["06Sep"]}  # small day / short crowd
END_KEYS = {"success", "collision", "timeout", "time_to_goal", "path_length", "min_distance",
            "intrusion_ratio", "mean_jerk"}


def rollout(env, seed, n=60, policy_seed=0):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(policy_seed)
    out = [obs]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append((obs, r, term, trunc, sorted(info)))
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


def same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("env_id", sorted(crowdnav_mif.ENV_IDS))
def test_check_env_every_registered_id(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, config=FAST, render_mode="rgb_array")
        check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env.unwrapped, warn=True)
        env.close()


def test_check_env_unicycle_and_no_predictor(small_crowd):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    cfg = {"action_type": "unicycle", "observation": {"predictor": "none"}}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = CrowdNavForumEnv(cfg, crowd=small_crowd)
        assert "forecast" not in env.observation_space.spaces
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)


@pytest.mark.parametrize("predictor", ["cv", "oracle"])
def test_seeded_determinism(small_crowd, predictor):
    cfg = {"observation": {"predictor": predictor}}
    a = rollout(CrowdNavForumEnv(cfg, crowd=small_crowd), seed=3)
    b = rollout(CrowdNavForumEnv(cfg, crowd=small_crowd), seed=3)
    c = rollout(CrowdNavForumEnv(cfg, crowd=small_crowd), seed=4)
    assert same(a, b)
    assert not same(a, c)


@pytest.mark.parametrize("predictor", ["none", "cv", "oracle", "ilm", "mif-ilm"])
@pytest.mark.parametrize("action_type", ["holonomic", "unicycle"])
def test_observations_in_space(small_crowd, predictor, action_type):
    if predictor.startswith("mif"):
        pytest.importorskip("crowdnav_mif.predictors.mif")
    mode = "online" if predictor.startswith("mif") else "auto"  # a MIF cache takes seconds
    cfg = {"action_type": action_type, "density": 2,
           "observation": {"predictor": predictor, "k_nearest": 4, "forecast_mode": mode}}
    env = CrowdNavForumEnv(cfg, crowd=small_crowd)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    seen = 0
    for _ in range(150 if predictor != "mif-ilm" else 40):
        assert env.observation_space.contains(obs), {k: v.dtype for k, v in obs.items()}
        seen += int(obs["pedestrians_mask"].sum() > 0)
        obs, r, term, trunc, info = env.step(rng.uniform(-1.5, 1.5, 2))
        assert np.isfinite(r)
        assert abs(r - sum(info["rewards"].values())) < 1e-9
        if term or trunc:
            assert END_KEYS <= set(info)
            obs, _ = env.reset()
    assert seen > 0
    if predictor in ("cv", "oracle", "ilm"):
        f = obs["forecast_prob"].reshape(env.builder.shapes["forecast_prob"])
        f = f[obs["pedestrians_mask"] > 0]
        assert np.all(f[:, 0] > 0) or len(f) == 0


def test_nan_action_raises(small_crowd):
    env = CrowdNavForumEnv(crowd=small_crowd)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0.0, np.inf]))


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({"bogus": 1}, "unknown key 'bogus' in env config"),
        ({"observation": {"horizon": 3}}, "unknown key 'horizon' in env config.observation"),
        ({"rewards": {"sucess": 1.0}}, "unknown key 'sucess' in env config.rewards"),
        ({"action_type": "tank"}, "'action_type' must be one of"),
        ({"density": 0}, "'density' must be an integer >= 1"),
        ({"observation": {"predictor": "nope"}},
         "'observation.predictor': unknown predictor 'nope'"),
        ({"observation": {"forecast_mode": "x"}}, "'observation.forecast_mode' must be one of"),
    ],
)
def test_config_errors_name_the_key(small_crowd, cfg, match):
    with pytest.raises(ConfigError, match=match):
        CrowdNavForumEnv(cfg, crowd=small_crowd)


def test_episode_end_info_and_time_limit(small_crowd):
    env = CrowdNavForumEnv({"observation": {"predictor": "none"}}, crowd=small_crowd)
    env.reset(seed=1)
    assert env.max_steps * env.dt_action >= 30.0
    for _ in range(env.max_steps):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        if term or trunc:
            break
    assert END_KEYS <= set(info)
    if trunc:
        assert info["timeout"] and not info["success"] and np.isnan(info["time_to_goal"])


@pytest.mark.parametrize("action_type", ["holonomic", "unicycle"])
def test_straight_to_goal_succeeds_on_empty_floor(track_factory, action_type):
    from crowdnav_mif.envs.crowd import ReplayCrowd

    far = [track_factory(0, "E", 0, (0.5, 0.5), (0.6, 0.6), 0.01)]  # one idle, in a corner
    env = CrowdNavForumEnv({"observation": {"predictor": "cv"}, "spawn_clearance": 0.0,
                            "action_type": action_type}, crowd=ReplayCrowd(far, split="all"))
    env.reset(seed=0)
    for _ in range(env.max_steps):
        s = env.unwrapped.scene()
        d = s.goal - s.robot_pos
        assert s.action_type == action_type and s.ped_pos.shape == s.ped_vel.shape
        speed = min(s.v_max, np.linalg.norm(d) / s.dt_action)
        a = env.velocity_to_action(d / max(np.linalg.norm(d), 1e-9) * speed)
        assert env.action_space.contains(a)
        _, r, term, trunc, info = env.step(a)
        if term or trunc:
            break
    assert info["success"] and not info["collision"]
    assert info["time_to_goal"] > 0 and info["path_length"] >= 8.0 - 0.6
    assert info["rewards"]["success"] == 10.0


def test_vector_envs(small_tracks):
    from stable_baselines3.common.vec_env import DummyVecEnv

    def make():
        return gym.make("CrowdNavForumSynthetic-v0", config=FAST)

    venv = DummyVecEnv([make, make])
    venv.seed(0)
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((2, 2), np.float32))
    venv.close()
    genv = gym.make_vec("CrowdNavForumSynthetic-v0", num_envs=2, vectorization_mode="sync",
                        config=FAST)
    genv.reset(seed=0)
    genv.step(np.zeros((2, 2), np.float32))
    genv.close()


@pytest.mark.slow
def test_subproc_vec_env():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    def make():
        import crowdnav_mif  # noqa: F401

        return gym.make("CrowdNavForumSynthetic-v0", config=FAST)

    venv = SubprocVecEnv([make, make])
    venv.reset()
    venv.step(np.zeros((2, 2), np.float32))
    venv.close()


def test_reset_leaves_nothing_from_the_previous_episode():
    # pymunk keeps solver state (bias velocity, cached contact impulses) in the robot body;
    # reusing it let a wall contact of one episode move the robot in the next (4 in 300
    # seeds failed this check before the robot body was renewed at every reset)
    from gymnasium.utils.env_checker import check_step_determinism

    env = gym.make("CrowdNavForumSynthetic-v0", config=FAST).unwrapped
    for seed in range(200):
        check_step_determinism(env, seed=seed)


def test_step_after_the_end_asks_for_reset(small_crowd):
    env = CrowdNavForumEnv({"observation": {"predictor": "none"}, "min_time_limit": 1.0},
                           crowd=small_crowd)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset"):
        for _ in range(1000):
            env.step(np.zeros(2, np.float32))
    env.reset()
    env.step(np.zeros(2, np.float32))
