from __future__ import annotations

import math

import pytest
from crowdnav_mif.agents.stats import (
    clopper_pearson_interval,
    mean_interval,
    summarize,
    summary_row,
    wilson_interval,
)


def test_wilson_8_of_10_hand_computed():
    # z = 1.959964: centre = (0.8 + z^2/20) / (1 + z^2/10) = 0.716745,
    # half = z * sqrt(0.8*0.2/10 + z^2/400) / (1 + z^2/10) = 0.226577
    e = wilson_interval(8, 10)
    assert e.value == pytest.approx(0.8)
    assert e.low == pytest.approx(0.716745 - 0.226577, abs=1e-5)
    assert e.high == pytest.approx(0.716745 + 0.226577, abs=1e-5)


def test_wilson_zero_successes_upper_bound_is_z2_over_n_plus_z2():
    e = wilson_interval(0, 10)
    z2 = 1.959964**2
    assert e.low == 0.0
    assert e.high == pytest.approx(z2 / (10 + z2), abs=1e-6)  # 0.277533


def test_clopper_pearson_known_values():
    e = clopper_pearson_interval(8, 10)
    assert (e.low, e.high) == pytest.approx((0.443904, 0.974789), abs=1e-5)
    z = clopper_pearson_interval(0, 10)  # upper = 1 - 0.025 ** (1/10)
    assert z.low == 0.0
    assert z.high == pytest.approx(1 - 0.025 ** 0.1, abs=1e-9)


def test_mean_interval_t_hand_computed():
    # mean 2.5, sd 1.290994, sem 0.645497, t(0.975, 3) = 3.182446 -> half 2.054262
    e = mean_interval([1.0, 2.0, 3.0, 4.0, math.nan])
    assert e.n == 4
    assert e.value == pytest.approx(2.5)
    assert (e.low, e.high) == pytest.approx((2.5 - 2.054262, 2.5 + 2.054262), abs=1e-5)


def test_empty_and_bad_counts():
    assert math.isnan(wilson_interval(0, 0).value)
    assert mean_interval([]).n == 0
    with pytest.raises(ValueError, match="successes <= n"):
        wilson_interval(3, 2)


def test_summarize_rates_and_time_to_goal_over_successes_only():
    recs = [{"success": True, "collision": False, "timeout": False, "time_to_goal": 10.0},
            {"success": True, "collision": False, "timeout": False, "time_to_goal": 12.0},
            {"success": False, "collision": True, "timeout": False, "time_to_goal": math.nan},
            {"success": False, "collision": False, "timeout": True, "time_to_goal": math.nan}]
    s = summarize(recs)
    assert s["success"].value == 0.5 and s["collision"].value == 0.25
    assert s["time_to_goal"].value == pytest.approx(11.0) and s["time_to_goal"].n == 2
    row = summary_row(s)
    assert row["episodes"] == 4 and row["success_low"] < 0.5 < row["success_high"]
    with pytest.raises(ValueError, match="unknown interval method 'wald'"):
        summarize(recs, method="wald")
