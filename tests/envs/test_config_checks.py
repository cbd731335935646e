"""Nothing silent in the env config: values, asked-for data, overlaid windows."""

from __future__ import annotations

import re

import numpy as np
import pytest
from crowdnav_mif.envs.crowd import ReplayCrowd, SplitSpec
from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

from crowdnav_mif.config import ConfigError
from crowdnav_mif.paths import DataNotFoundError

BAD_VALUES = [
    ({"v_max": float("inf")}, "env config 'v_max' must be finite, got inf"),
    ({"dt": float("inf")}, "env config 'dt' must be finite, got inf"),
    ({"rewards": {"success": float("nan")}},
     "env config 'rewards.success' must be finite, got nan"),
    ({"v_max": "fast"}, "env config 'v_max' must be a number, got 'fast' (str)"),
    ({"v_max": True}, "env config 'v_max' must be a number, got True (bool)"),
    ({"days": "06Sep"}, "env config 'days' must be a list of day labels such as ['06Sep'], "
                        "not the string '06Sep'"),
    ({"test_days": []}, "env config 'test_days' must be a non-empty list of day labels, got []"),
    ({"time_limit_factor": 1e9}, "env config 'time_limit_factor' must be <= 100 "
                                 "(x straight-line time), got 1000000000.0"),
    ({"robot_radius": 100}, "env config 'robot_radius' must be <= 2 ([m]; the forum is "
                            "15.8 m x 11.9 m), got 100.0"),
    ({"frame_skip": 1e6}, "env config 'frame_skip' must be an integer >= 1, got 1000000.0"),
    ({"frame_skip": 10**6}, "env config 'frame_skip' must be an integer <= 100 "
                            "(physics steps per action), got 1000000"),
    ({"density": 0}, "env config 'density' must be an integer >= 1, got 0"),
    ({"ped_radius": -0.3}, "env config 'ped_radius' must be > 0, got -0.3"),
    ({"observation": {"top_n": 35}}, "env config 'observation.top_n' must be an integer <= 34"),
    ({"observation": {"horizon_s": float("nan")}},
     "env config 'observation.horizon_s' must be finite, got nan"),
    ({"synthetic": {"seed": -1}}, "env config 'synthetic.seed' must be an integer >= 0, got -1"),
    ({"rewards": {"progress_gamma": 2.0}}, "env config 'rewards.progress_gamma' must be <= 1"),
    ({"data": 5}, "env config 'data' must be a directory path, got 5"),
    ({"v_max": 0.01, "time_limit_factor": 50.0},
     "env config: a time limit of 99000 s at dt 0.1 s is 990000 physics steps, more than "
     "100000; lower 'time_limit_factor' or 'min_time_limit', or raise 'v_max' or 'dt'"),
]


@pytest.mark.parametrize(("cfg", "msg"), BAD_VALUES, ids=[str(c) for c, _ in BAD_VALUES])
def test_bad_values_name_key_and_reason_before_allocation(small_crowd, cfg, msg):
    with pytest.raises(ConfigError, match=re.escape(msg)):
        CrowdNavForumEnv(cfg, crowd=small_crowd)


def test_numpy_numbers_are_accepted(small_crowd):
    env = CrowdNavForumEnv({"v_max": np.float32(1.0), "density": np.int64(1),
                            "observation": {"predictor": "none"}}, crowd=small_crowd)
    assert env.v_max == 1.0


def test_asked_for_data_directory_must_exist(monkeypatch, tmp_path):
    with pytest.raises(DataNotFoundError,
                       match=re.escape("env config 'data' asks for real data: no Edinburgh "
                                       "track files (tracks.DDMon.txt) in /nonexistent")):
        CrowdNavForumEnv({"data": "/nonexistent"})
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(tmp_path / "gone"))
    with pytest.raises(DataNotFoundError, match=re.escape(
            f"$CROWDNAV_MIF_DATA asks for real data: no Edinburgh track files "
            f"(tracks.DDMon.txt) in {tmp_path / 'gone'}")):
        CrowdNavForumEnv()


def test_synthetic_fallback_only_when_nothing_is_asked_for_and_recorded(monkeypatch, tmp_path):
    monkeypatch.delenv("CROWDNAV_MIF_DATA", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    env = CrowdNavForumEnv({"synthetic": {"duration_s": 120.0},
                            "observation": {"predictor": "none"}})
    _, info = env.reset(seed=0)
    assert env.data_source == "synthetic" and info["data_source"] == "synthetic"


def test_overlaid_windows_never_share_a_pedestrian(small_tracks):
    crowd = ReplayCrowd(small_tracks, split="all", spec=SplitSpec(block_s=60.0))
    length = 300
    for seed in range(100):
        rng = np.random.default_rng(seed)
        wins = crowd.sample_windows(rng, 10, 2, 1, separation=length)
        ep = crowd.episode(wins, length)
        ids = [ep.track(i).track_id for i in range(ep.n)]
        assert len(ids) == len(set(ids)), f"seed {seed}: a pedestrian replayed twice"


def test_windows_never_overlap_even_past_twenty_draws(small_tracks):
    # one day, windows of 300 steps nearly filling it: 20 random draws often all collide
    crowd = ReplayCrowd(small_tracks[:60], split="all", spec=SplitSpec(block_s=60.0))
    placed = 0
    for seed in range(100):
        try:
            wins = crowd.sample_windows(np.random.default_rng(seed), 7, 2, 1, separation=300)
        except ValueError as exc:  # greedy placement left no room: said, not overlapped
            assert "without overlap" in str(exc)
            continue
        placed += 1
        for i, (d, t0) in enumerate(wins):
            assert all(d != d2 or abs(t0 - t2) >= 300 for d2, t2 in wins[:i]), seed
    assert placed > 50


def test_too_many_windows_is_an_error(small_tracks):
    crowd = ReplayCrowd(small_tracks[:3], split="all", spec=SplitSpec(block_s=60.0))
    with pytest.raises(ValueError, match=re.escape(
            "cannot replay 10 windows of 300 steps without overlap: the 'all' split has room "
            "for ")):
        crowd.sample_windows(np.random.default_rng(0), 10, 2, 1, separation=300)
