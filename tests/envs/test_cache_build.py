"""The batched forecast-cache build against the stepwise reference."""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_mif.predictors import make_predictor
from envs.cache_build import build_day_cache
from envs.crowd import DayReplay
from envs.forecast_frame import ForecastSpec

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


def _mif_stats(day: DayReplay, schedule: str, seed: int) -> tuple[float, float]:
    """Mean belief in the true intention and mean top-1 error at the last horizon point."""
    spec = ForecastSpec(horizon=20, n_points=4, seed=seed)
    a = build_day_cache(day, make_predictor("mif-ilm"), spec, schedule=schedule)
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


def test_mif_batched_is_statistically_equal(day):
    """Different random draws (one generator, another schedule), same filter: same numbers."""
    small = DayReplay("T1", day.tracks[:16])
    ref = np.array([_mif_stats(small, "stepwise", s) for s in (0, 1)])
    out = np.array([_mif_stats(small, "batched", s) for s in (0, 1)])
    assert not np.array_equal(ref, out)  # really another stream
    np.testing.assert_allclose(out.mean(0), ref.mean(0), rtol=0.05)
    assert ref[:, 0].mean() > 3.0 / 34  # the filter learns: far above the uniform 1/34
