"""The synthetic forum crowd: contract, determinism and statistics."""

from __future__ import annotations

import logging
import subprocess
import sys

import numpy as np
import pytest

from crowdnav_mif import forum
from crowdnav_mif.config import ConfigError
from crowdnav_mif.data.synthetic import (
    crowd_stats,
    default_config,
    generate_day,
    intention_change_tracks,
    ring_distance,
)
from crowdnav_mif.data.types import Dataset, DayReport, Track


@pytest.fixture(scope="module")
def day() -> Dataset:
    """One default 10-minute day (about 2 s to generate)."""
    return generate_day(seed=0, duration_s=600.0)


def _mean_speeds(ds: Dataset) -> np.ndarray:
    lengths = [np.linalg.norm(np.diff(t.xy, axis=0), axis=1).sum() for t in ds.tracks]
    return np.array([d / ((t.n - 1) * ds.dt) for d, t in zip(lengths, ds.tracks, strict=True)])


def test_dataset_contract(day: Dataset) -> None:
    assert day.source == "synthetic" and day.dt == pytest.approx(0.1)
    assert day.days == ["synthetic"]
    assert len(day.reports) == 1 and isinstance(day.reports[0], DayReport)
    rep = day.reports[0]
    assert rep.day == "synthetic" and rep.kept == len(day.tracks)
    assert rep.raw == rep.kept + sum(rep.dropped.values())
    assert rep.labelled == len(day.labelled())
    ids = [t.track_id for t in day.tracks]
    assert len(set(ids)) == len(ids) and all(i.startswith("syn0:") for i in ids)
    for t in day.tracks:
        assert isinstance(t, Track) and t.day == "synthetic"
        assert t.xy.dtype == np.float64 and t.xy.ndim == 2 and t.xy.shape[1] == 2 and t.n >= 2
        assert isinstance(t.start_step, int) and t.start_step >= 0
        assert t.intention == int(forum.region_of(t.xy[-1]))
        if t.change_step < 0:
            assert t.change_step == -1 and t.first_intention == t.intention
    lo, hi = np.array(forum.FLOOR[:2]), np.array(forum.FLOOR[2:])
    allxy = np.concatenate([t.xy for t in day.tracks])
    assert (allxy > lo - 0.2).all() and (allxy < hi + 0.2).all()


def test_same_seed_is_bit_identical_and_seeds_differ() -> None:
    a, b = generate_day(seed=7, duration_s=60.0), generate_day(seed=7, duration_s=60.0)
    assert [t.track_id for t in a.tracks] == [t.track_id for t in b.tracks]
    for ta, tb in zip(a.tracks, b.tracks, strict=True):
        assert ta.start_step == tb.start_step and np.array_equal(ta.xy, tb.xy)
        assert (ta.intention, ta.change_step, ta.first_intention) == (
            tb.intention, tb.change_step, tb.first_intention
        )
    c = generate_day(seed=8, duration_s=60.0)
    assert len(c.tracks) != len(a.tracks) or not np.array_equal(c.tracks[0].xy, a.tracks[0].xy)


def test_arrivals_follow_the_configured_rate(day: Dataset) -> None:
    rate = default_config()["arrival_rate"]
    expected = rate * 600.0
    assert abs(day.reports[0].raw - expected) < 4.0 * np.sqrt(expected)
    starts = np.array([t.start_step for t in day.tracks]) * day.dt
    assert starts.min() < 30.0 and starts.max() > 570.0
    fixed = generate_day(3, 120.0, {"n_people": 40})
    assert fixed.reports[0].raw == 40


def test_speed_distribution(day: Dataset) -> None:
    speeds = _mean_speeds(day)
    assert np.mean((speeds >= 0.8) & (speeds <= 1.6)) >= 0.97
    assert 1.1 <= speeds.mean() <= 1.4
    assert 0.08 <= speeds.std() <= 0.3  # a spread of walkers, not one speed
    slow = generate_day(0, 120.0, {"speed_mean": 0.9, "speed_range": [0.8, 1.0]})
    assert _mean_speeds(slow).mean() < 0.95


def test_tracks_start_and_end_in_goal_regions(day: Dataset) -> None:
    stats = crowd_stats(day)
    assert stats["share_in_region"] >= 0.95
    starts = forum.region_of(np.array([t.xy[0] for t in day.tracks]))
    assert np.mean(starts >= 0) >= 0.99
    # entry and goal are different regions, a few apart around the ring
    ok = [(s, t) for s, t in zip(starts, day.tracks, strict=True) if s >= 0 and t.change_step < 0]
    assert all(ring_distance(s, t.intention) >= 2 for s, t in ok if t.intention >= 0)


def test_paths_curve_but_head_for_the_goal(day: Dataset) -> None:
    ratio = []
    for t in day.tracks:
        xy = t.xy[::10]  # 1 s sampling, as for the real-data figure
        length = np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()
        ratio.append(np.linalg.norm(xy[-1] - xy[0]) / length)
    ratio = np.array(ratio)
    assert 0.9 < np.median(ratio) < 0.995  # real days (13 days, 1 s sampling): 0.968
    assert np.percentile(ratio, 10) < 0.9  # some clearly curved paths


def test_labelled_intention_changes(day: Dataset) -> None:
    changed = [t for t in day.tracks if t.change_step >= 0]
    share = len(changed) / len(day.tracks)
    assert abs(share - default_config()["change_share"]) < 0.05
    for t in changed:
        assert 0 < t.change_step < t.n - 1
        assert t.first_intention != t.intention
        assert ring_distance(t.first_intention, t.intention) >= 4
        # after the change the person walks towards the new goal
        goal = forum.REGION_CENTRES[t.intention]
        before = np.linalg.norm(t.xy[t.change_step] - goal)
        assert np.linalg.norm(t.xy[-1] - goal) < before
    more = generate_day(1, 300.0, {"change_share": 0.4})
    share = crowd_stats(more)["share_changed"]
    assert 0.3 < share < 0.5


def test_concurrent_people(day: Dataset) -> None:
    stats = crowd_stats(day, window=(60.0, 600.0))
    assert 3 <= stats["present_median"] <= 10
    assert stats["present_max"] <= 20 and stats["present_p95"] <= 14


def test_finish_tracks_false_cuts_at_the_end() -> None:
    ds = generate_day(2, 60.0, {"finish_tracks": False})
    assert max(t.end_step for t in ds.tracks) <= 600
    assert any(not t.labelled for t in ds.tracks)  # people still walking at the cut


def test_unknown_config_key_raises_with_the_key_named() -> None:
    with pytest.raises(ConfigError, match="unknown key 'arrival_rat' in synthetic config"):
        generate_day(0, 10.0, {"arrival_rat": 1.0})
    with pytest.raises(ConfigError, match=r"unknown key 'sigma' in synthetic config\.social_force"):
        generate_day(0, 10.0, {"social_force": {"sigma": 1.0}})
    with pytest.raises(ConfigError, match="invalid value for 'change_share'"):
        generate_day(0, 10.0, {"change_share": 1.5})
    assert default_config() is not default_config()


def test_intention_change_tracks_for_the_iv_e_experiment() -> None:
    tracks = intention_change_tracks(30, seed=4)
    again = intention_change_tracks(30, seed=4)
    assert len(tracks) == 30 and len({t.track_id for t in tracks}) == 30
    for t, u in zip(tracks, again, strict=True):
        assert np.array_equal(t.xy, u.xy) and t.change_step == u.change_step
        assert t.start_step == 0 and t.day == "synthetic-change"
        assert 0 < t.change_step < t.n - 1
        assert t.intention == int(forum.region_of(t.xy[-1])) >= 0
        assert t.first_intention >= 0 and t.first_intention != t.intention
    progress = np.array([t.change_step / t.n for t in tracks])
    assert 0.15 < progress.mean() < 0.7  # mid-way, not at the start or the end


def test_import_has_no_pysocialforce_side_effects(tmp_path) -> None:
    code = (
        "import logging, crowdnav_mif.data.synthetic as s; s.generate_day(0, 5.0); "
        "r = logging.getLogger(); print(len(r.handlers), r.level)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, check=True
    )
    assert out.stdout.split() == ["0", str(logging.WARNING)]
    assert not (tmp_path / "file.log").exists()
    assert "DEBUG" not in out.stderr
