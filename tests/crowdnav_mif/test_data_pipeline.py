"""load_dataset end to end: labels, grid alignment, reports, lenient mode, real days."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowdnav_mif import forum, paths
from crowdnav_mif.config import ConfigError
from crowdnav_mif.data import DataFormatError, load_dataset, split_tracks
from crowdnav_mif.data.transform import world_to_pixels


def walk_px(start_m: tuple[float, float], end_m: tuple[float, float], n: int, t0: int) -> str:
    a = world_to_pixels(np.array(start_m))
    b = world_to_pixels(np.array(end_m))
    pts = [a + (b - a) * i / (n - 1) for i in range(n)]
    return ";".join(f"[{round(p[0])} {round(p[1])} {t0 + i}]" for i, p in enumerate(pts))


def make_day(path: Path, bad: bool = False) -> Path:
    """Four tracks: one to region 0, one ending nowhere, one too short, one teleporting."""
    centre0 = tuple(forum.REGION_CENTRES[0])
    recs = [
        ("R1", walk_px((8.0, 6.0), centre0, 60, 1000)),  # 6 s at ~1 m/s into region 0
        ("R2", walk_px((6.0, 4.0), (9.0, 7.0), 40, 1010)),  # ends mid-floor
        ("R3", walk_px((5.0, 5.0), (6.0, 5.0), 10, 1020)),  # 0.9 s: too short
        ("R4", walk_px((1.0, 6.0), (15.0, 6.0), 30, 1030)),  # 14 m in 3 s: too fast
    ]
    text = "".join(f"Properties.{n}=[0];\n TRACK.{n}=[{b}];\n" for n, b in recs)
    if bad:
        text += "Properties.R5=[0];\n TRACK.R5=[[1 2 3];[1 2 1]];\n"
    path.write_text(f"% Total number of trajectories in file are {len(recs) + bad}\n" + text)
    return path


def test_load_dataset_labels_reports_and_grid(tmp_path: Path) -> None:
    make_day(tmp_path / "tracks.03Mar.txt")
    ds = load_dataset(tmp_path, use_cache=False)
    assert ds.source == "edinburgh" and ds.dt == 0.1 and ds.days == ["03Mar"]
    r = ds.reports[0]
    assert (r.raw, r.kept, r.labelled) == (4, 2, 1)
    assert r.dropped == {"short_duration": 1, "teleport": 1}
    assert r.raw == r.kept + sum(r.dropped.values())
    t1, t2 = ds.tracks
    assert t1.track_id == "03Mar:R1" and t1.intention == 0 and t1.first_intention == 0
    assert t2.intention == -1 and not t2.labelled
    assert (t1.start_step, t1.n, t2.start_step) == (1000, 60, 1010)  # time = frame / 10 fps
    assert ds.labelled() == [t1]


def test_lenient_counts_malformed(tmp_path: Path) -> None:
    f = make_day(tmp_path / "tracks.03Mar.txt", bad=True)
    with pytest.raises(DataFormatError, match="decreasing frame index in TRACK.R5"):
        load_dataset(f, use_cache=False)
    ds = load_dataset(f, use_cache=False, lenient=True)
    r = ds.reports[0]
    assert r.raw == 5 and r.kept == 2 and r.dropped["malformed: decreasing frames"] == 1


def test_no_data_and_bad_config(tmp_path: Path) -> None:
    with pytest.raises(paths.DataNotFoundError, match="no Edinburgh track files .* data download"):
        load_dataset(tmp_path / "nothing")
    make_day(tmp_path / "tracks.03Mar.txt")
    with pytest.raises(paths.DataNotFoundError, match="day\\(s\\) 04Mar not in .*available: 03Mar"):
        load_dataset(tmp_path, days="04Mar")
    with pytest.raises(ConfigError, match="unknown key 'max_speed' in data pipeline config.clean"):
        load_dataset(tmp_path, config={"clean": {"max_speed": 3}})


def test_config_changes_result(tmp_path: Path) -> None:
    make_day(tmp_path / "tracks.03Mar.txt")
    ds = load_dataset(tmp_path, config={"clean": {"max_speed_mps": 10.0}}, use_cache=False)
    assert ds.reports[0].kept == 3


@pytest.mark.realdata
def test_real_days(data_dir: Path) -> None:
    ds = load_dataset(data_dir, days="24Aug,06Sep", use_cache=False)
    assert ds.days == ["24Aug", "06Sep"]
    for r in ds.reports:
        assert r.raw == r.kept + sum(r.dropped.values())
        assert r.pct_in_region > 90.0
    assert ds.reports[0].raw == 664 and ds.reports[1].raw == 185
    t = ds.tracks[0]
    assert t.track_id == "24Aug:R1" and t.xy.shape[1] == 2
    xy = np.concatenate([t.xy for t in ds.tracks])
    assert xy.min() > -0.1 and xy[:, 0].max() < 15.9 and xy[:, 1].max() < 11.9
    steps = np.concatenate([np.linalg.norm(np.diff(t.xy, axis=0), axis=1) for t in ds.tracks])
    assert 0.08 < np.median(steps) < 0.16  # about 1.2 m/s walking at 0.1 s
    assert all(t.intention == forum.region_of(t.xy[-1]) for t in ds.tracks)
    s = split_tracks(ds.labelled(), seed=0)
    assert len(s.test) == sum(round(0.2 * sum(t.day == d for t in ds.labelled())) for d in ds.days)


@pytest.mark.realdata
def test_all_real_days_cached(data_dir: Path) -> None:
    import time

    first = load_dataset(data_dir)
    t0 = time.perf_counter()
    again = load_dataset(data_dir)
    cached_s = time.perf_counter() - t0
    raw = sum(r.raw for r in first.reports)
    if len(first.reports) == 13:  # the shared 13 days
        assert raw == 14343
    assert len(again.tracks) == len(first.tracks) and cached_s < 10.0
    labelled = sum(r.labelled for r in first.reports)
    assert labelled / sum(r.kept for r in first.reports) > 0.95
    # one global grid per day: people present at once (real days: 1-14 at a time)
    day = first.by_day(first.days[0])
    start = np.array([t.start_step for t in day])
    end = np.array([t.end_step for t in day])
    occupancy = np.zeros(end.max() + 1, dtype=np.int64)
    np.add.at(occupancy, start, 1)
    np.add.at(occupancy, end, -1)
    assert 2 <= np.cumsum(occupancy).max() <= 30


def test_load_forum_real_or_synthetic(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from crowdnav_mif.data import load_forum
    from crowdnav_mif.paths import DataNotFoundError

    (tmp_path / "real").mkdir()
    make_day(tmp_path / "real" / "tracks.03Mar.txt")
    assert load_forum(tmp_path / "real").source == "edinburgh"
    # asked-for data is required: never silently the synthetic day
    with pytest.raises(DataNotFoundError, match=f"no Edinburgh track files .* in {tmp_path}"):
        load_forum(tmp_path / "nothing", seed=1)
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(tmp_path / "nothing"))
    with pytest.raises(DataNotFoundError, match="nothing"):
        load_forum(None, seed=1)
    pytest.importorskip("crowdnav_mif.data.synthetic")
    monkeypatch.delenv("CROWDNAV_MIF_DATA")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))  # no default directory either
    syn = load_forum(None, seed=1)
    assert syn.source == "synthetic" and syn.tracks and syn.dt == 0.1
