"""Why a row loses: behaviour classes, the probe's events, the per-row table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from crowdnav_mif.agents.why import (
    BEHAVIOURS,
    NEAR_MISS_GAP,
    WhyProbe,
    classify_behaviour,
    why_table,
)

DT = 0.1


def _walk(speeds, headings_deg):
    """Positions (41, 2) of a walk with per-step speed [m/s] and heading [deg]."""
    v = np.stack([np.cos(np.radians(headings_deg)), np.sin(np.radians(headings_deg))], 1)
    steps = v * np.asarray(speeds, float)[:, None] * DT
    return np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])


def _const(x):
    return np.full(40, float(x))


@pytest.mark.parametrize(("speeds", "headings", "behaviour"), [
    (_const(1.2), _const(10), "straight"),
    (_const(1.2), np.linspace(0, 90, 40), "turning"),  # 90 deg over 4 s
    (np.r_[_const(1.2)[:20], np.zeros(20)], _const(0), "stopping/starting"),
    (np.r_[np.zeros(20), _const(1.0)[:20]], _const(0), "stopping/starting"),
    (np.linspace(0.6, 1.6, 40), _const(0), "speed change"),
    (_const(0.05), _const(0), "standing"),
    (_const(1.2), np.linspace(0, 20, 40), "straight"),  # 20 deg: under the 30 deg threshold
])
def test_behaviour_classes(speeds, headings, behaviour):
    out = classify_behaviour(_walk(speeds, headings), DT)
    assert out["behaviour"] == behaviour
    assert out["observed_s"] == pytest.approx(4.0)


def test_turn_angle_and_a_short_track():
    out = classify_behaviour(_walk(_const(1.0), np.linspace(0, 90, 40)), DT)
    # first-second and last-second mean headings: about 10 and 80 deg
    assert 60 < out["heading_change_deg"] < 80 and out["speed_start"] == pytest.approx(1, 0.01)
    path = np.full((41, 2), np.nan)
    path[-8:] = _walk(_const(1.0), _const(0))[:8]  # appeared 0.7 s before
    assert classify_behaviour(path, DT)["behaviour"] == "appeared"


def test_probe_changes_nothing_and_oracle_forecasts_have_no_error(data_dir):
    from crowdnav_mif.agents.baselines import make_baseline
    from crowdnav_mif.agents.rollout import make_env, run_episodes

    cfg = {"split": "test", "density": 10, "observation": {"predictor": "oracle"}}
    seeds = list(range(4))
    plain = run_episodes(make_env("CrowdNavForum-v0", cfg), make_baseline("straight"), seeds)
    probe = WhyProbe(make_env("CrowdNavForum-v0", cfg))
    probed = run_episodes(probe, make_baseline("straight"), seeds)
    assert [r.as_row() for r in plain] == [r.as_row() for r in probed]
    ev = probe.events
    hits = [e for e in ev if e["kind"] == "collision"]
    assert len(hits) == sum(r.collision for r in plain) > 0
    assert all(e["gap"] <= 0.05 for e in hits)
    assert all(0 < e["gap"] < NEAR_MISS_GAP for e in ev if e["kind"] == "near miss")
    assert {e["behaviour"] for e in ev} <= set(BEHAVIOURS)
    seen = [e for e in ev if e["decisions"] > 0]
    assert seen, "no event had a forecast of its pedestrian"
    for e in seen:  # the oracle forecasts the replay's truth: error 0 (float32 rounding)
        for lead in ("1", "2"):
            err = e[f"err_{lead}s"]
            assert math.isnan(err) or err < 1e-3


def test_why_table_counts_per_row_and_behaviour():
    ev = [{"policy": "A", "density": 3, "kind": "collision", "at_fault": "True",
           "behaviour": "turning", "err_1s": "0.5", "err_2s": "1.0", "err_4s": "nan"},
          {"policy": "A", "density": 3, "kind": "near miss", "at_fault": "False",
           "behaviour": "turning", "err_1s": "0.3", "err_2s": "", "err_4s": "nan"},
          {"policy": "A", "density": 3, "kind": "near miss", "at_fault": "False",
           "behaviour": "straight", "err_1s": "0.1", "err_2s": "0.2", "err_4s": "0.4"}]
    rows = why_table(ev, {("A", 3): 10})
    assert [r["behaviour"] for r in rows] == ["straight", "turning"]
    turn = rows[1]
    assert (turn["collisions"], turn["at fault"], turn["near misses"]) == (1, 1, 1)
    assert turn["share of events %"] == pytest.approx(66.7)
    assert turn["per 100 episodes"] == pytest.approx(20.0)
    assert turn["err 1 s [m]"] == pytest.approx(0.4) and turn["err 2 s [m]"] == 1.0
    assert turn["err 4 s [m]"] == "n/a"
