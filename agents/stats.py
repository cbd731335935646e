"""Benchmark statistics: binomial rates and means with 95% confidence intervals.

Rates (success, collision, timeout) use the Wilson score interval, which keeps sensible
coverage for rates near 0 or 1 where the normal ("Wald") interval collapses; Clopper-Pearson
(exact, conservative) is available too. Means use Student's t interval over the episodes that
define the quantity (time to goal: successful episodes only).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import stats as sps

#: Episode-end outcomes counted as rates (``at_fault``: collisions the robot caused, see
#: envs.attribution; records without the key, e.g. from before it existed, are left out).
RATE_KEYS: tuple[str, ...] = ("success", "collision", "at_fault", "timeout")
#: Episode-end quantities averaged (NaN values, e.g. time to goal of a failure, are skipped).
MEAN_KEYS: tuple[str, ...] = (
    "time_to_goal",
    "path_length",
    "min_distance",
    "intrusion_ratio",
    "mean_jerk",
    "return",
)


@dataclass(frozen=True)
class Estimate:
    """A point estimate with a confidence interval.

    Attributes:
        value: the estimate (a rate in [0, 1] or a mean in the quantity's unit); NaN if n == 0.
        low: lower bound of the interval.
        high: upper bound of the interval.
        n: number of observations behind it.
    """

    value: float
    low: float
    high: float
    n: int

    def fmt(self, digits: int = 3, percent: bool = False) -> str:
        """``value [low, high]``, as percentages when ``percent``."""
        if self.n == 0 or math.isnan(self.value):
            return "n/a"
        k = 100.0 if percent else 1.0
        d = 1 if percent else digits
        return f"{self.value * k:.{d}f} [{self.low * k:.{d}f}, {self.high * k:.{d}f}]"


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> Estimate:
    """Wilson score interval for a binomial proportion.

    Args:
        successes: number of positive outcomes k, 0 <= k <= n.
        n: number of trials.
        confidence: two-sided confidence level.

    Returns:
        The rate k/n with its interval; NaNs when n == 0.
    """
    _check_counts(successes, n)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    z = float(sps.norm.ppf(0.5 + confidence / 2.0))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return Estimate(p, min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half)), n)


def clopper_pearson_interval(successes: int, n: int, confidence: float = 0.95) -> Estimate:
    """Exact (Clopper-Pearson) interval for a binomial proportion, from beta quantiles."""
    _check_counts(successes, n)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    alpha = 1.0 - confidence
    lo = 0.0 if successes == 0 else float(sps.beta.ppf(alpha / 2, successes, n - successes + 1))
    hi = 1.0 if successes == n else float(sps.beta.ppf(1 - alpha / 2, successes + 1, n - successes))
    return Estimate(successes / n, lo, hi, n)


def mean_interval(values: Iterable[float], confidence: float = 0.95) -> Estimate:
    """Mean with a Student-t interval; NaN entries are dropped first.

    Args:
        values: observations (any unit); NaN marks "undefined for this episode".
        confidence: two-sided confidence level.

    Returns:
        The mean and its interval (a zero-width interval for one observation).
    """
    x = np.asarray(list(values), dtype=float)
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    m = float(x.mean())
    if n == 1:
        return Estimate(m, m, m, 1)
    sem = float(x.std(ddof=1)) / math.sqrt(n)
    half = float(sps.t.ppf(0.5 + confidence / 2.0, n - 1)) * sem
    return Estimate(m, m - half, m + half, n)


def summarize(
    records: Sequence[Mapping[str, Any]], method: str = "wilson", confidence: float = 0.95
) -> dict[str, Estimate]:
    """Rates and means over episode records (dicts with the keys of RATE_KEYS / MEAN_KEYS).

    Args:
        records: one mapping per episode; missing keys count as absent (NaN).
        method: ``"wilson"`` or ``"clopper-pearson"`` for the rates.
        confidence: two-sided confidence level.

    Returns:
        ``{"success": Estimate, ..., "time_to_goal": Estimate, ...}``.
    """
    rate_fn = {"wilson": wilson_interval, "clopper-pearson": clopper_pearson_interval}.get(method)
    if rate_fn is None:
        raise ValueError(f"unknown interval method '{method}' (known: wilson, clopper-pearson)")
    out: dict[str, Estimate] = {}
    for key in RATE_KEYS:
        have = [r for r in records if key in r]
        out[key] = rate_fn(sum(bool(r[key]) for r in have), len(have), confidence)
    for key in MEAN_KEYS:
        out[key] = mean_interval((float(r.get(key, math.nan)) for r in records), confidence)
    return out


def summary_row(summary: Mapping[str, Estimate]) -> dict[str, Any]:
    """Flatten a summary into ``{key, key_low, key_high, ...}`` (for CSV / JSON)."""
    row: dict[str, Any] = {}
    for key, est in summary.items():
        d = asdict(est)
        row[key] = d["value"]
        row[f"{key}_low"] = d["low"]
        row[f"{key}_high"] = d["high"]
        if key == RATE_KEYS[0]:
            row["episodes"] = d["n"]
    return row


def _check_counts(successes: int, n: int) -> None:
    if n < 0 or successes < 0 or successes > n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
