"""split_tracks: determinism, disjointness, fractions, by-day."""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_mif.data import Track, project_split, split_tracks


def fake_tracks(days: dict[str, int]) -> list[Track]:
    return [
        Track(f"{d}:R{k}", d, k, np.zeros((3, 2)), k % 34)
        for d, n in days.items()
        for k in range(1, n + 1)
    ]


def ids(tracks: list[Track]) -> list[str]:
    return [t.track_id for t in tracks]


TRACKS = fake_tracks({"01Jul": 100, "24Aug": 50, "25Aug": 30, "26Aug": 20, "27Aug": 10})


def test_random_split_deterministic_and_order_independent() -> None:
    a = split_tracks(TRACKS, seed=3)
    b = split_tracks(list(reversed(TRACKS)), seed=3)
    for x, y in zip((a.train, a.val, a.test), (b.train, b.val, b.test), strict=True):
        assert ids(x) == ids(y)
    c = split_tracks(TRACKS, seed=4)
    assert ids(c.test) != ids(a.test)


def test_random_split_disjoint_complete_and_stratified() -> None:
    s = split_tracks(TRACKS, seed=0, test_frac=0.2, val_frac=0.1)
    parts = [set(ids(p)) for p in (s.train, s.val, s.test)]
    assert sum(map(len, parts)) == len(TRACKS) and set.union(*parts) == set(ids(TRACKS))
    assert not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])
    for day, n in {"01Jul": 100, "24Aug": 50, "27Aug": 10}.items():
        n_test = sum(t.day == day for t in s.test)
        n_val = sum(t.day == day for t in s.val)
        assert n_test == round(0.2 * n) and n_val == round(0.1 * (n - n_test))


def test_random_split_of_a_day_does_not_depend_on_other_days() -> None:
    alone = split_tracks([t for t in TRACKS if t.day == "24Aug"], seed=1)
    full = split_tracks(TRACKS, seed=1)
    assert ids(alone.test) == [i for i in ids(full.test) if i.startswith("24Aug")]


def test_by_day_split() -> None:
    s = split_tracks(TRACKS, mode="by-day", test_days=["24Aug", "27Aug"])
    assert {t.day for t in s.test} == {"24Aug", "27Aug"} and len(s.test) == 60
    assert not {t.day for t in s.train + s.val} & {"24Aug", "27Aug"}
    d1 = split_tracks(TRACKS, mode="by-day", seed=5)
    d2 = split_tracks(TRACKS, mode="by-day", seed=5)
    assert ids(d1.test) == ids(d2.test) and len({t.day for t in d1.test}) == 1
    assert len(d1.train) + len(d1.val) + len(d1.test) == len(TRACKS)


def test_split_errors() -> None:
    known = "known: random, by-day, by-time"
    with pytest.raises(ValueError, match=f"unknown split mode 'x' \\({known}\\)"):
        split_tracks(TRACKS, mode="x")
    with pytest.raises(ValueError, match="test_frac must be in \\[0, 1\\), got 1.5"):
        split_tracks(TRACKS, test_frac=1.5)
    with pytest.raises(ValueError, match="test day\\(s\\) 01Jan not in the tracks"):
        split_tracks(TRACKS, mode="by-day", test_days=["01Jan"])
    with pytest.raises(ValueError, match="track ids are not unique"):
        split_tracks(TRACKS + TRACKS[:1])


def test_by_time_split_is_the_time_block_rule() -> None:
    """Test = tracks whose first point lies in every 5th 120 s block; val from the rest."""
    tracks = [Track(f"D:R{k}", "D", 300 * k, np.zeros((3, 2)), k % 34) for k in range(200)]
    s = project_split(tracks)
    blocks = {t.track_id: (t.start_step // 1200) % 5 for t in tracks}
    assert {blocks[t.track_id] for t in s.test} == {4}
    assert all(blocks[t.track_id] != 4 for t in s.train + s.val)
    parts = [set(ids(p)) for p in (s.train, s.val, s.test)]
    assert not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])
    assert set.union(*parts) == set(ids(tracks))
    assert len(s.test) == 40 and len(s.val) == round(0.1 * 160)


def test_env_and_predictors_share_one_split() -> None:
    """The env's held-out pedestrians are exactly the predictors' test tracks."""
    from crowdnav_mif.envs.crowd import ReplayCrowd

    rng = np.random.default_rng(0)
    tracks = [Track(f"{d}:R{k}", d, int(rng.integers(0, 20000)),
                    rng.uniform(2, 8, (int(rng.integers(5, 50)), 2)), k % 34)
              for d in ("D1", "D2") for k in range(150)]  # starts over ~17 blocks per day
    split = project_split(tracks)
    for name, mine in (("test", split.test), ("train", split.train + split.val)):
        crowd = ReplayCrowd(tracks, split=name)
        env_ids = {d.tracks[k].track_id for d, m in zip(crowd.days, crowd._members,
                                                        strict=True) for k in m.tolist()}
        assert env_ids == set(ids(mine))
    assert len(split.test) > 0
