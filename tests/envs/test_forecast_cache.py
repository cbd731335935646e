from __future__ import annotations

import numpy as np
import pytest
from crowdnav_mif.envs.crowd import DayReplay, ReplayCrowd
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv
from crowdnav_mif.envs.forecast_cache import ForecastSpec, cache_key, cache_path, load_or_build

from crowdnav_mif.predictors import make_predictor


def forecast_rollout(crowd, mode, predictor, seed=5, n=80):
    env = CrowdNavForumEnv({"density": 2, "observation": {"predictor": predictor,
                                                          "forecast_mode": mode}}, crowd=crowd)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(n):
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2))
        out.append(obs)
        if term or trunc:
            obs, _ = env.reset()
            out.append(obs)
    return out


@pytest.mark.parametrize("predictor", ["cv", "ilm"])
def test_cached_equals_online(small_crowd, predictor):
    cached = forecast_rollout(small_crowd, "cached", predictor)
    online = forecast_rollout(small_crowd, "online", predictor)
    n_forecasts = 0
    for a, b in zip(cached, online, strict=True):
        for key in ("forecast", "forecast_prob", "belief", "pedestrians"):
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)
        n_forecasts += int(a["forecast_prob"].sum() > 0)
    assert n_forecasts > 20


def test_cache_key_changes_with_data_config_and_predictor(small_tracks):
    day = DayReplay("T1", [t for t in small_tracks if t.day == "T1"])
    spec = ForecastSpec()
    k0 = cache_key(day, make_predictor("cv"), spec)
    assert cache_key(day, make_predictor("cv"), spec) == k0
    assert cache_key(day, make_predictor("cv", window=3), spec) != k0
    assert cache_key(day, make_predictor("lm"), spec) != k0
    assert cache_key(day, make_predictor("cv"), ForecastSpec(horizon=20)) != k0
    moved = [t for t in small_tracks if t.day == "T1"]
    moved[0] = type(moved[0])(moved[0].track_id, "T1", moved[0].start_step, moved[0].xy + 0.01,
                              moved[0].intention)
    assert cache_key(DayReplay("T1", moved), make_predictor("cv"), spec) != k0


def test_cache_written_atomically_and_reused(small_tracks, monkeypatch):
    day = DayReplay("T2", [t for t in small_tracks if t.day == "T2"])
    pred, spec = make_predictor("cv"), ForecastSpec(seed=11)
    path = cache_path(day, pred, spec)
    assert not path.exists()
    first = load_or_build(day, pred, spec)
    assert (path / "meta.json").is_file()
    temps = [p for p in path.parent.iterdir() if p.name.startswith(".") and p.suffix != ".lock"]
    assert not temps  # no temporary directories left behind
    import crowdnav_mif.envs.cache_store as fc

    def boom(*a, **k):
        raise AssertionError("rebuilt a cache that exists")

    monkeypatch.setattr(fc, "build_day_cache", boom)
    second = load_or_build(day, pred, spec)
    np.testing.assert_array_equal(first.traj, second.traj)
    # every present pedestrian of a forecast step has a row; probabilities sum to <= 1
    assert first.offsets[-1] == len(first.ped) > 0
    assert np.all(first.prob.sum(1) <= 1.0 + 1e-6)


def test_oracle_is_the_true_future(small_crowd):
    env = CrowdNavForumEnv({"observation": {"predictor": "oracle", "k_nearest": 3}},
                           crowd=small_crowd)
    obs, _ = env.reset(seed=2)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(2, np.float32))
    ids = env._last_near
    assert len(ids) > 0
    ep, t = env._episode, env.t
    f = obs["forecast"].reshape(env.builder.shapes["forecast"])
    robot = env.world.robot_pos.astype(np.float32)
    sub = env.spec_f.sub
    truth = ep.pos_hold[np.minimum(t + 1 + sub, len(ep.pos) - 1)][:, ids].transpose(1, 0, 2)
    np.testing.assert_allclose(f[: len(ids), 0], truth - robot, atol=1e-4)


def test_failing_predictor_raises(small_crowd):
    from crowdnav_mif.predictors import Predictor, PredictorError, register_predictor

    @register_predictor("test-broken")
    class Broken(Predictor):
        name = "test-broken"

        def _predict(self, ids, histories, horizon):
            raise RuntimeError("model exploded")

    env = CrowdNavForumEnv({"observation": {"predictor": "test-broken",
                                            "forecast_mode": "online"}}, crowd=small_crowd)
    with pytest.raises(PredictorError, match="model exploded"):
        env.reset(seed=0)
        for _ in range(20):
            env.step(np.zeros(2, np.float32))


def test_crowd_splits_are_disjoint(small_tracks):
    from crowdnav_mif.envs.crowd import SplitSpec

    train = ReplayCrowd(small_tracks, split="train", spec=SplitSpec(block_s=20.0))
    test = ReplayCrowd(small_tracks, split="test", spec=SplitSpec(block_s=20.0))
    ids = {split: {d.tracks[i].track_id for d, m in zip(c.days, c._members, strict=True)
                   for i in m} for split, c in (("train", train), ("test", test))}
    assert ids["train"] and ids["test"] and not ids["train"] & ids["test"]
    assert len(ids["train"]) + len(ids["test"]) == len(small_tracks)
    by_day = ReplayCrowd(small_tracks, split="test", spec=type(train.spec)(mode="by-day",
                                                                           test_days=("T2",)))
    assert {d.day for d, m in zip(by_day.days, by_day._members, strict=True) if len(m)} == {"T2"}


def _slots(env, n=120):
    """(label, prob) of the online source's summary rows at every forecast step."""
    env.reset(seed=3)
    rows = []
    for _ in range(n):
        _, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
        block = env.forecaster._block
        rows.append((block.label[:-1].copy(), block.prob[:-1].copy()))
        if term or trunc:
            env.reset()
    return rows


def test_forecast_slots_hold_distinct_intentions(small_crowd):
    filled = {}
    for distinct in (True, False):
        obs_cfg = {"predictor": "mif-ilm", "forecast_mode": "online",
                   "predictor_config": {"nti": 1}, "distinct_intentions": distinct}
        env = CrowdNavForumEnv({"density": 2, "observation": obs_cfg}, crowd=small_crowd)
        assert env.forecaster.predictor.config["nti"] == (3 if distinct else 1)
        filled[distinct] = 0
        for label, prob in _slots(env):
            for lab, p in zip(label, prob, strict=True):
                used = lab[p > 0]
                assert len(set(used.tolist())) == len(used)  # never one intention twice
                filled[distinct] += int(len(used) > 1)
    # nti 1 fills slots 2..3 only before the first iteration (the paper algorithm's early
    # forecast keeps all particles); distinct intentions after it too
    assert filled[True] > 2 * filled[False] > 0


def test_distinct_intentions_config_is_checked_and_leaves_other_predictors(small_crowd):
    from crowdnav_mif.envs.episode import forecast_predictor_config

    from crowdnav_mif.config import ConfigError

    with pytest.raises(ConfigError, match="'observation.distinct_intentions' must be true"):
        CrowdNavForumEnv({"observation": {"distinct_intentions": "yes"}}, crowd=small_crowd)
    o = CrowdNavForumEnv.default_config()["observation"]
    assert forecast_predictor_config({**o, "predictor": "cv"}, 3) == {}
    mif = {**o, "predictor": "mif-wlstm", "predictor_config": {"goal_slots": 1}}
    assert forecast_predictor_config(mif, 3) == {"goal_slots": 1, "nti": 3}
    assert forecast_predictor_config({**mif, "predictor_config": {"nti": 34}}, 3) == {"nti": 34}
