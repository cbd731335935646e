"""Reactive replay: identity without a robot nearby, yielding head-on, determinism, API."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from crowdnav_mif.envs.crowd import ReplayCrowd
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv
from crowdnav_mif.envs.forecast_cache import OnlineSource, OracleSource
from crowdnav_mif.envs.reactive import (
    ReactiveForecasts,
    ReactivePedestrians,
    default_reactive_config,
)
from crowdnav_mif.envs.world import PedMotion
from test_env_api import rollout, same  # tests/envs is on sys.path (rootdir conftest)

from crowdnav_mif.config import ConfigError

REACTIVE = {"pedestrians": "reactive"}


def test_far_robot_reproduces_the_recording_exactly(small_crowd):
    rng = np.random.default_rng(0)
    ep = small_crowd.episode(small_crowd.sample_windows(rng, 3, 2, 1), 600)
    sim = ReactivePedestrians(default_reactive_config(), 0.3, 0.3, 0.1)
    obs, pos_far, motion = sim.reset(ep, 1.0e6)
    for t in range(ep.pos.shape[0]):
        sim.step(t, (1.0e4, 1.0e4), np.zeros(2))
    assert obs is not ep and ep.n > 0
    assert np.array_equal(obs.pos, ep.pos, equal_nan=True)
    assert np.array_equal(obs.vel, ep.vel)
    assert np.array_equal(pos_far, np.where(ep.present[..., None], ep.pos, 1.0e6))
    ref = PedMotion.from_positions(ep.pos, 0.1)
    for f in ("start", "disp", "vel"):
        assert np.array_equal(getattr(motion, f), getattr(ref, f), equal_nan=True)
    assert not sim.max_deviation.any()


def test_reactive_equals_replay_until_a_pedestrian_yields(small_crowd):
    # a parked robot (zero action): observations, rewards and scenes stay bit-identical to
    # replay for as long as no pedestrian has had to deviate
    obs_cfg = {"observation": {"predictor": "cv", "forecast_mode": "online"}, "density": 2}
    replay = CrowdNavForumEnv(obs_cfg, crowd=small_crowd)
    reactive = CrowdNavForumEnv({**obs_cfg, **REACTIVE}, crowd=small_crowd)
    compared = 0
    for seed in range(4):
        a, _ = replay.reset(seed=seed)
        b, _ = reactive.reset(seed=seed)
        assert same(a, b)
        for _ in range(150):
            ra = replay.step(np.zeros(2, np.float32))
            rb = reactive.step(np.zeros(2, np.float32))
            if reactive.reactive.max_deviation.any():
                break
            assert same(ra[:4], rb[:4]) and _same_info(ra[4], rb[4])
            assert same(vars(replay.scene()), vars(reactive.scene()))
            compared += 1
            if ra[2] or ra[3]:
                break
    assert compared > 200


def _same_info(a: dict, b: dict) -> bool:
    """Info dicts equal, NaN equal to NaN (``time_to_goal`` of a timeout)."""
    if a.keys() != b.keys():
        return False
    return all(_same_info(a[k], b[k]) if isinstance(a[k], dict)
               else a[k] == b[k] if isinstance(a[k], str) or a[k] is None
               else np.array_equal(a[k], b[k], equal_nan=True) for k in a)


def _head_on(track_factory, mode: str, predictor: str = "none", action=(0.0, 0.0),
             n_steps: int = 150, forecast_mode: str = "auto"):
    """A pedestrian walks along y = 6 toward x = 0 at 1 m/s; the robot starts 7 m ahead of it.

    Returns the env, the surface gaps [m] after each step and the last info.
    """
    ped = track_factory(0, "H", 0, (15.0, 6.0), (0.2, 6.0), 1.0)
    obs = {"predictor": predictor, "forecast_mode": forecast_mode}
    env = CrowdNavForumEnv({"observation": obs, "spawn_clearance": 0.0, "pedestrians": mode},
                           crowd=ReplayCrowd([ped], split="all"))
    seed = 0
    while True:  # a window that starts with the pedestrian far enough to the right
        env.reset(seed=seed)
        x_ped = env.scene().ped_pos[0, 0]
        if x_ped > 9.0:
            break
        seed += 1
    env.world.reset(np.array([x_ped - 7.0, 6.0]))  # scripted start on the pedestrian's line
    gaps, info = [], {}
    for _ in range(n_steps):
        _, _, term, trunc, info = env.step(np.asarray(action, np.float32))
        s = env.scene()
        if len(s.ped_pos):
            gaps.append(float(np.linalg.norm(s.ped_pos[0] - s.robot_pos)) - 0.6)
        if term or trunc:
            break
    return env, np.array(gaps), info


def test_pedestrian_head_on_yields_to_a_standing_robot_and_returns(track_factory):
    _, gaps, info = _head_on(track_factory, "replay")
    assert info["collision"] and gaps.min() < 0.0
    env, gaps, info = _head_on(track_factory, "reactive")
    assert not info["collision"]
    assert gaps.min() > 0.0  # never touched the robot
    assert 0.3 < env.reactive.max_deviation[0] < 2.0
    ep, rec = env._episode, env.reactive._rec
    assert not np.array_equal(ep.pos, rec, equal_nan=True)  # it did leave its path ...
    last = np.flatnonzero(ep.present[: env.t + 1, 0])[-1]
    assert np.array_equal(ep.pos[last, 0], rec[last, 0])  # ... and is back on it exactly
    assert np.array_equal(ep.pos[last - 20 : last + 1, 0], rec[last - 20 : last + 1, 0])


def test_robot_driving_into_a_pedestrian_collides_later_or_not(track_factory):
    _, g_replay, info_replay = _head_on(track_factory, "replay", action=(1.0, 0.0))
    _, g_react, _ = _head_on(track_factory, "reactive", action=(1.0, 0.0))
    assert info_replay["collision"]
    assert g_react.min() > g_replay.min()


@pytest.mark.parametrize(("mode", "source"), [("online", OnlineSource),
                                              ("auto", ReactiveForecasts)])
def test_forecasts_follow_the_observed_positions_oracle_the_recorded(track_factory, mode,
                                                                     source):
    # 30 steps in: the pedestrian is yielding (replay has not collided yet)
    rep, _, _ = _head_on(track_factory, "replay", predictor="cv", n_steps=30)
    rea, _, _ = _head_on(track_factory, "reactive", predictor="cv", n_steps=30,
                         forecast_mode=mode)
    assert type(rea.forecaster) is source
    p_rep, p_rea = rep.scene().ped_pos[0], rea.scene().ped_pos[0]
    assert abs(p_rea[1] - 6.0) > 0.1 and p_rep[1] == 6.0  # deviated off the line y = 6
    f_rep, f_rea = rep._last_forecast.traj[0, 0], rea._last_forecast.traj[0, 0]
    assert np.all(f_rep[:, 1] == pytest.approx(6.0))
    assert abs(f_rea[-1, 1] - 6.0) > abs(p_rea[1] - 6.0)  # cv extrapolates the sidestep
    orc, _, _ = _head_on(track_factory, "reactive", predictor="oracle", n_steps=30)
    assert isinstance(orc.forecaster, OracleSource) and orc.reactive.max_deviation[0] > 0.1
    t, sub = orc.t - orc.t % orc.frame_skip, orc.spec_f.sub
    future = orc.reactive._rec[t + 1 + sub, 0]
    assert np.allclose(orc._last_forecast.traj[0, 0], future, atol=1e-5)  # recorded future


@pytest.mark.parametrize("predictor", ["cv", "lm"])
def test_cache_for_pedestrians_on_their_path_equals_online(small_crowd, predictor):
    # deterministic per-pedestrian predictors: cache rows + per-pedestrian online forecasts of
    # the deviated ones give exactly the forecasts of running the predictor on everyone
    cfg = {**REACTIVE, "density": 3}
    envs = [CrowdNavForumEnv({**cfg, "observation": {"predictor": predictor,
                                                     "forecast_mode": m}}, crowd=small_crowd)
            for m in ("auto", "online")]
    assert type(envs[0].forecaster) is ReactiveForecasts
    assert type(envs[1].forecaster) is OnlineSource
    deviated = 0
    for seed in range(3):
        obs = [e.reset(seed=seed)[0] for e in envs]
        for _ in range(120):
            s = envs[0].scene()
            toward = s.ped_pos[0] if len(s.ped_pos) else s.goal  # drive into pedestrians
            a = envs[0].velocity_to_action(toward - s.robot_pos)
            out = [e.step(a) for e in envs]
            for k in obs[0]:
                assert np.array_equal(out[0][0][k], out[1][0][k]), k
            if out[0][2] or out[0][3]:
                break
        deviated += int((envs[0].reactive.max_deviation > 0).sum())
    assert deviated >= 2


def test_reactive_reset_is_deterministic(small_crowd):
    cfg = {**REACTIVE, "density": 3, "observation": {"predictor": "cv"}}
    e1 = CrowdNavForumEnv(cfg, crowd=small_crowd)
    e2 = CrowdNavForumEnv(cfg, crowd=small_crowd)
    for seed in (0, 7):
        assert same(rollout(e1, seed, n=200), rollout(e2, seed, n=200))
    obs, _ = e1.reset(seed=0)  # those rollouts include yielding pedestrians
    for a in np.random.default_rng(0).uniform(-1, 1, (60, 2)).astype(np.float32):
        e1.step(a)
    assert e1.reactive.max_deviation.max() > 0.1


def test_reactive_check_env_and_space(small_crowd):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = CrowdNavForumEnv({**REACTIVE, "density": 3}, crowd=small_crowd)
        check_env(env, skip_render_check=True)
        sb3_check_env(env, warn=True)
    obs, _ = env.reset(seed=3)
    toward = None
    for _ in range(150):
        assert env.observation_space.contains(obs)
        s = env.scene()
        toward = s.ped_pos[0] if len(s.ped_pos) else s.goal  # drive into pedestrians
        obs, _, term, trunc, _ = env.step(env.velocity_to_action(toward - s.robot_pos))
        if term or trunc:
            obs, _ = env.reset()


@pytest.mark.parametrize(
    ("cfg", "match"),
    [
        ({"pedestrians": "ghost"}, "'pedestrians' must be one of"),
        ({**REACTIVE, "reactive": {"neighbor_dist": -1.0}}, "'reactive.neighbor_dist' must be"),
        ({**REACTIVE, "reactive": {"speed": 1.0}}, "unknown key 'speed'"),
    ],
)
def test_reactive_config_errors(small_crowd, cfg, match):
    with pytest.raises(ConfigError, match=match):
        CrowdNavForumEnv(cfg, crowd=small_crowd)
