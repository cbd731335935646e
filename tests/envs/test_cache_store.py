"""The on-disk forecast cache: verified on load, rebuilt when broken, locks taken over."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from crowdnav_mif.envs.cache_store import (
    FIELDS,
    ForecastCacheWarning,
    build_lock,
    cache_path,
    list_caches,
    load_or_build,
    meta_digest,
    verify,
)
from crowdnav_mif.envs.crowd import DayReplay, ReplayCrowd, SplitSpec
from crowdnav_mif.envs.forecast_frame import ForecastFrame, ForecastSpec

from crowdnav_mif.predictors import make_predictor


@pytest.fixture()
def built(tracks_maker, tmp_path, monkeypatch):
    """A fresh cv cache of a small day in its own cache dir: (day, predictor, spec, path)."""
    monkeypatch.setenv("CROWDNAV_MIF_CACHE", str(tmp_path / "cache"))
    day = DayReplay("T3", tracks_maker(30, "T3", seed=5, duration=1200))
    pred, spec = make_predictor("cv"), ForecastSpec()
    load_or_build(day, pred, spec, progress=False)
    return day, pred, spec, cache_path(day, pred, spec)


def _arrays(path: Path) -> dict[str, np.ndarray]:
    return {f: np.load(path / f"{f}.npy") for f in FIELDS}


def _flip_bit(path: Path) -> None:
    f = path / "traj.npy"
    b = bytearray(f.read_bytes())
    b[len(b) - 100] ^= 0x10
    f.write_bytes(bytes(b))


def _truncate(path: Path) -> None:
    f = path / "prob.npy"
    f.write_bytes(f.read_bytes()[:-64])


def _shuffle_rows(path: Path) -> None:
    ped = np.load(path / "ped.npy")
    np.save(path / "ped.npy", np.random.default_rng(0).permutation(ped))


def _drop_meta(path: Path) -> None:
    (path / "meta.json").unlink()


def _drop_file(path: Path) -> None:
    (path / "belief.npy").unlink()


def _nan_with_valid_checksum(path: Path) -> None:
    """A cache written with NaN by a buggy build: checksums match, contents do not."""
    from crowdnav_mif.io import file_digest

    traj = np.load(path / "traj.npy")
    traj[3] = np.nan
    np.save(path / "traj.npy", traj)
    meta = json.loads((path / "meta.json").read_text())
    meta["arrays"]["traj"]["sha256"] = file_digest(path / "traj.npy")
    meta["meta_sha256"] = meta_digest(meta)
    (path / "meta.json").write_text(json.dumps(meta))


def _bad_prob_with_valid_checksum(path: Path) -> None:
    from crowdnav_mif.io import file_digest

    prob = np.load(path / "prob.npy")
    prob[0, 0] = 7.0
    np.save(path / "prob.npy", prob)
    meta = json.loads((path / "meta.json").read_text())
    meta["arrays"]["prob"]["sha256"] = file_digest(path / "prob.npy")
    meta["meta_sha256"] = meta_digest(meta)
    (path / "meta.json").write_text(json.dumps(meta))


def _edit_step0(path: Path) -> None:
    meta = json.loads((path / "meta.json").read_text())
    meta["step0"] += 2  # every forecast one step off: the arrays' checksums still match
    (path / "meta.json").write_text(json.dumps(meta))


CORRUPTIONS = {
    "step0 edited": (_edit_step0, "metadata checksum mismatch"),
    "bit flip": (_flip_bit, "traj.npy: checksum mismatch"),
    "truncated": (_truncate, "prob.npy: checksum mismatch"),
    "shuffled rows": (_shuffle_rows, "ped.npy: checksum mismatch"),
    "missing meta": (_drop_meta, "metadata missing or unreadable"),
    "missing file": (_drop_file, "missing file belief.npy"),
    "NaN": (_nan_with_valid_checksum, "trajectories are not finite"),
    "probability 7": (_bad_prob_with_valid_checksum, "probabilities outside"),
}


@pytest.mark.parametrize("kind", list(CORRUPTIONS))
def test_corrupted_cache_is_detected_and_rebuilt(built, kind):
    day, pred, spec, path = built
    good = _arrays(path)
    corrupt, reason = CORRUPTIONS[kind]
    corrupt(path)
    assert verify(path)[0] is None and reason in verify(path)[1]
    with pytest.warns(ForecastCacheWarning, match=f"forecast cache .*{reason}.*; rebuilding"):
        cache = load_or_build(day, pred, spec, progress=False)
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(cache, f), good[f], err_msg=f)
    assert verify(path)[0] is not None
    leftovers = [p.name for p in path.parent.iterdir() if p.name.startswith(f".{path.name}.")
                 and not p.name.endswith(".lock")]
    assert not leftovers


def test_valid_cache_loads_silently_without_rebuild(built, monkeypatch, recwarn):
    day, pred, spec, path = built
    import crowdnav_mif.envs.cache_store as store

    monkeypatch.setattr(store, "build_day_cache", lambda *a, **k: pytest.fail("rebuilt"))
    cache = load_or_build(day, pred, spec, progress=False)
    assert cache.offsets[-1] == len(cache.ped) > 0
    assert not [w for w in recwarn if issubclass(w.category, ForecastCacheWarning)]
    meta = json.loads((path / "meta.json").read_text())
    assert set(meta["arrays"]) == set(FIELDS)
    assert meta["arrays"]["traj"]["shape"] == list(cache.traj.shape)
    assert meta["arrays"]["traj"]["dtype"] == "float32"
    # hashed once per process: a second load with unchanged files does not read them again
    with monkeypatch.context() as m:
        m.setattr(store, "file_digest", lambda *a: pytest.fail("hashed again"))
        assert load_or_build(day, pred, spec, progress=False) is cache
    rec = list_caches(verify_files=True)
    assert [(r["predictor"], r["day"], r["split"], r["status"]) for r in rec] == [
        ("cv", "T3", "all", "verified")]


def test_split_caches_hold_only_their_split(small_tracks, monkeypatch, tmp_path):
    """A test-split env forecasts (and caches) only the test split's pedestrians."""
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    monkeypatch.setenv("CROWDNAV_MIF_CACHE", str(tmp_path / "c"))
    spec = SplitSpec(block_s=60.0)
    crowd = ReplayCrowd(small_tracks, split="test", spec=spec)
    env = CrowdNavForumEnv({"observation": {"predictor": "cv"}}, crowd=crowd)
    obs, _ = env.reset(seed=0)
    for _ in range(30):
        obs, *_ = env.step(np.zeros(2, np.float32))
        assert env.observation_space.contains(obs)
    members = crowd.split_members()
    for day in crowd.days:
        cache = env.forecaster.day_cache(day)
        assert set(np.unique(cache.ped).tolist()) <= set(members[day.day].tolist())
        assert 0 < len(members[day.day]) < len(day.tracks)
    names = sorted(p.name for p in (tmp_path / "c" / "forecasts").iterdir() if p.is_dir())
    assert names and all("-test-" in n for n in names)


def test_forecast_module_output_is_finite_and_in_range():
    """NaN or out-of-range values in a source never reach the observation."""
    from crowdnav_mif.envs.observations import Forecast, ObsContext

    mod = Forecast({"k_nearest": 2, "top_n": 3, "n_points": 8})
    spec = ForecastSpec()
    f = ForecastFrame.zeros(2, spec)
    f.traj[:] = np.nan
    f.traj[1, 0] = np.inf
    f.prob[0] = [np.nan, 7.0, -1.0]
    f.prob[1] = [1.0, 0.0, 0.0]
    f.belief[:] = np.nan
    ctx = ObsContext(np.zeros(2), np.zeros(2), 0.0, np.ones(2), 1.2, np.array([0, 1]),
                     np.zeros((2, 2)), np.zeros((2, 2)), forecast=f)
    out = mod.observe(ctx)
    space = mod.space()
    for k, v in out.items():
        assert np.isfinite(v).all() and space[k].contains(v.astype(np.float32)), k


_HOLDER = """
import sys, time
from pathlib import Path
from crowdnav_mif.envs.cache_store import build_lock
with build_lock(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(float(sys.argv[2]))
"""


def _hold_lock(path: Path, seconds: float) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen([sys.executable, "-c", _HOLDER, str(path), str(seconds)],
                            stdout=subprocess.PIPE, text=True, env=env)
    assert proc.stdout.readline().strip() == "locked"
    return proc


def test_lock_of_a_killed_process_is_taken_over(tmp_path):
    path = tmp_path / "forecasts" / "x"
    proc = _hold_lock(path, 600)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    t0 = time.monotonic()
    with build_lock(path, announce=False):
        pass
    assert time.monotonic() - t0 < 5.0
    assert (path.parent / ".x.lock").read_text() == str(os.getpid())


def test_waits_for_a_live_builder_naming_it(tmp_path, capsys):
    path = tmp_path / "forecasts" / "y"
    proc = _hold_lock(path, 1.5)
    t0 = time.monotonic()
    with build_lock(path):
        assert time.monotonic() - t0 > 1.0  # got the lock only after the holder let go
    proc.wait()
    assert f"waiting for process {proc.pid} building y" in capsys.readouterr().err
