"""The batched forecast-cache build against the stepwise reference."""

from __future__ import annotations

import numpy as np
import pytest
from crowdnav_mif.envs.cache_build import build_day_cache
from crowdnav_mif.envs.crowd import DayReplay
from crowdnav_mif.envs.forecast_frame import ForecastSpec

from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.mif import MIFPredictor

FIELDS = ("offsets", "ped", "traj", "prob", "label", "belief")


@pytest.fixture(scope="module")
def day(tracks_maker) -> DayReplay:
    return DayReplay("T1", tracks_maker(40, "T1", seed=3, duration=1500))


@pytest.mark.parametrize(
    ("name", "stride", "concurrency"),
    [("cv", 2, 64), ("cv", 3, 7), ("cv", 1, 1), ("lm", 2, 64), ("lm", 3, 7), ("ilm", 2, 64),
     ("ilm", 3, 7)],
)
def test_batched_is_bit_identical_to_stepwise(day, name, stride, concurrency):
    spec = ForecastSpec(stride=stride, horizon=20, n_points=4)
    members = np.arange(0, len(day.tracks), 2) if concurrency == 7 else None
    ref = build_day_cache(day, make_predictor(name), spec, members, schedule="stepwise")
    out = build_day_cache(day, make_predictor(name), spec, members, schedule="batched",
                          concurrency=concurrency)
    assert out["step0"] == ref["step0"]
    for f in FIELDS:
        assert out[f].dtype == ref[f].dtype
        np.testing.assert_array_equal(out[f], ref[f], err_msg=f)
    # every member has a row at each of its forecast steps, and nobody else
    want = sum(((np.arange(t.start_step, t.end_step) % stride) == 0).sum()
               for i, t in enumerate(day.tracks) if members is None or i in set(members))
    assert len(out["ped"]) == want
    if members is not None:
        assert set(out["ped"].tolist()) <= set(members.tolist())


def test_progress_counts_every_point(day):
    seen = []
    build_day_cache(day, make_predictor("cv"), ForecastSpec(), progress=seen.append)
    assert sum(seen) == sum(t.n for t in day.tracks)


def test_bad_arguments(day):
    with pytest.raises(ValueError, match="schedule must be one of"):
        build_day_cache(day, make_predictor("cv"), ForecastSpec(), schedule="fast")
    with pytest.raises(ValueError, match="members must index the day's 40 tracks"):
        build_day_cache(day, make_predictor("cv"), ForecastSpec(), np.array([40]))


def _mif_stats(day: DayReplay, schedule: str, seed: int, shared: bool = False):
    """Mean belief in the true intention and mean top-1 error at the last horizon point.

    ``shared``: the MIF without per-pedestrian streams (one Generator for everybody, as
    online), so the stepwise schedule is exactly the online replay of the day.
    """
    spec = ForecastSpec(horizon=20, n_points=4, seed=seed)
    pred = SharedStreamMIF(motion_model="ilm") if shared else make_predictor("mif-ilm")
    a = build_day_cache(day, pred, spec, schedule=schedule)
    j = np.searchsorted(a["offsets"], np.arange(len(a["ped"])), side="right") - 1
    step = a["step0"] + spec.stride * j
    intent = np.array([day.tracks[k].intention for k in a["ped"]])
    belief = a["belief"][np.arange(len(intent)), intent].mean()
    errs = []
    for r, k in enumerate(a["ped"].tolist()):
        tr = day.tracks[k]
        i = step[r] - tr.start_step + spec.horizon
        if i < tr.n:
            errs.append(np.linalg.norm(a["traj"][r, 0, -1] - tr.xy[i]))
    return float(belief), float(np.mean(errs))


class SharedStreamMIF(MIFPredictor):
    """The MIF as used online: every pedestrian draws from the one Generator of reset()."""

    set_pedestrian_rng = None


@pytest.fixture()
def one_thread():
    """One torch thread, as in the cache workers (two spin-wait on a loaded machine)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _assert_same(a: dict, b: dict, name: str) -> None:
    """Equal caches: the filter exactly (beliefs, probabilities, labels); positions exactly
    with the ILM and to float32 rounding with the WLSTM (its GEMMs see another batch)."""
    assert a["step0"] == b["step0"]
    for f in FIELDS:
        if f == "traj" and name == "mif-wlstm":
            np.testing.assert_allclose(a[f], b[f], rtol=0, atol=1e-5, err_msg=f)
        else:
            np.testing.assert_array_equal(a[f], b[f], err_msg=f)


@pytest.mark.parametrize("name", ["mif-ilm", "mif-wlstm"])
def test_mif_schedules_are_identical_with_per_pedestrian_streams(day, name, one_thread):
    """Each track draws from its own stream: the schedule and the batch do not matter."""
    small = DayReplay("T1", day.tracks[:6] if name == "mif-wlstm" else day.tracks[:16])
    spec = ForecastSpec(horizon=20, n_points=4, seed=3)
    ref = build_day_cache(small, make_predictor(name), spec, schedule="stepwise")
    for concurrency in (64, 3):
        out = build_day_cache(small, make_predictor(name), spec, schedule="batched",
                              concurrency=concurrency)
        _assert_same(out, ref, name)


@pytest.mark.parametrize("name", ["mif-ilm", "mif-wlstm"])
def test_one_track_alone_equals_the_same_track_in_the_day_batch(day, name, one_thread):
    small = DayReplay("T1", day.tracks[:6])
    spec = ForecastSpec(horizon=20, n_points=4, seed=5)
    whole = build_day_cache(small, make_predictor(name), spec)
    k = int(np.argmax([t.n for t in small.tracks]))  # the longest: most filter iterations
    alone = build_day_cache(small, make_predictor(name), spec, members=np.array([k]))
    rows = np.flatnonzero(whole["ped"] == k)
    assert len(rows) == len(alone["ped"]) > 30
    sub = {f: whole[f][rows] for f in ("traj", "prob", "label", "belief")}
    _assert_same({**alone, "offsets": 0, "ped": 0}, {**sub, "step0": whole["step0"],
                                                    "offsets": 0, "ped": 0}, name)


def test_mif_offline_and_online_streams_are_statistically_equal(day):
    """Per-track streams (offline) and one shared Generator (online): same filter numbers."""
    small = DayReplay("T1", day.tracks[:16])
    ref = np.array([_mif_stats(small, "stepwise", s, shared=True) for s in (0, 1, 2)])
    out = np.array([_mif_stats(small, "batched", s) for s in (0, 1, 2)])
    assert not np.array_equal(ref, out)  # really other streams
    np.testing.assert_allclose(out.mean(0), ref.mean(0), rtol=0.05)
    assert ref[:, 0].mean() > 3.0 / 34  # the filter learns: far above the uniform 1/34


def test_the_cache_key_names_the_stream_scheme(day):
    from crowdnav_mif.envs.cache_store import build_of, cache_key

    assert build_of(make_predictor("mif-ilm"))["rng"] == "per-pedestrian"
    assert "rng" not in build_of(make_predictor("cv"))  # deterministic: keys unchanged
    spec = ForecastSpec()
    own, shared = make_predictor("mif-ilm"), SharedStreamMIF(motion_model="ilm")
    # the test subclass is a plug-in (it carries its identity); apart from that, one model
    plain = {k: v for k, v in shared.cache_key().items() if k != "identity"}
    assert own.cache_key() == plain and "rng" not in build_of(shared)
    assert cache_key(day, own, spec) != cache_key(day, shared, spec)
