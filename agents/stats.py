"""Benchmark statistics: rates and means with 95% intervals, and paired comparisons.

Rates (success, collision, timeout) use the Wilson score interval, which keeps sensible
coverage for rates near 0 or 1 where the normal ("Wald") interval collapses; Clopper-Pearson
(exact, conservative) is available too. Means use Student's t interval over the episodes that
define the quantity (time to goal: successful episodes only).

Rows that ran the same episodes are compared episode by episode (:func:`paired_outcome`):
the discordant pairs (only this row / only the reference succeeded), McNemar's exact
two-sided test on them, and the success difference with a paired bootstrap interval.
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


# --- paired comparisons ------------------------------------------------------------------

#: bootstrap resamples of :func:`paired_outcome`
N_BOOTSTRAP = 10_000


def mcnemar_p(only_this: int, only_ref: int) -> float:
    """McNemar's exact two-sided p-value from the discordant pair counts (1.0 without any).

    Under the null each discordant pair is equally likely to go either way, so the count
    ``only_this`` is Binomial(only_this + only_ref, 1/2) (``scipy.stats.binomtest``).
    """
    _check_counts(only_this, only_this + only_ref)
    n = only_this + only_ref
    return float(sps.binomtest(only_this, n).pvalue) if n else 1.0


def paired_bootstrap_diff(only_this: int, only_ref: int, n: int, n_boot: int = N_BOOTSTRAP,
                          seed: int = 0, confidence: float = 0.95) -> Estimate:
    """Success-rate difference (row minus reference) with a paired bootstrap interval.

    Resampling the ``n`` episode pairs with replacement only changes how many discordant
    pairs of each kind are drawn, so each resample is one multinomial draw of
    (only this, only reference, concordant) counts from their observed shares: the same
    distribution as resampling pairs, at the cost of one draw. Percentile interval.

    Args:
        only_this: pairs where only this row succeeded.
        only_ref: pairs where only the reference succeeded.
        n: all pairs.
        n_boot: resamples.
        seed: seed of the ``numpy.random.Generator``.
        confidence: two-sided level.
    """
    if n < 0 or only_this < 0 or only_ref < 0 or only_this + only_ref > n:
        raise ValueError(f"need 0 <= only_this + only_ref <= n, got {only_this}, {only_ref}, {n}")
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    rng = np.random.default_rng(seed)
    p = np.array([only_this, only_ref, n - only_this - only_ref], float) / n
    draws = rng.multinomial(n, p, size=int(n_boot))
    diffs = (draws[:, 0] - draws[:, 1]) / n
    alpha = 1.0 - confidence
    lo, hi = np.quantile(diffs, [alpha / 2, 1 - alpha / 2])
    return Estimate((only_this - only_ref) / n, float(lo), float(hi), n)


def paired_outcome(this: Sequence[bool], ref: Sequence[bool], n_boot: int = N_BOOTSTRAP,
                   seed: int = 0) -> dict[str, Any]:
    """One row against the reference on paired episodes (``this[i]`` with ``ref[i]``).

    Returns:
        ``{"pairs", "success", "reference_success", "only_this", "only_reference",
        "mcnemar_p", "success_diff", "success_diff_low", "success_diff_high"}``: counts,
        the exact p-value and the difference of success rates (a fraction, row minus
        reference) with its 95% paired bootstrap interval.
    """
    if len(this) != len(ref):
        raise ValueError(f"{len(this)} outcomes paired with {len(ref)}")
    a, b = np.asarray(this, bool), np.asarray(ref, bool)
    only, only_ref = int((a & ~b).sum()), int((b & ~a).sum())
    d = paired_bootstrap_diff(only, only_ref, len(a), n_boot, seed)
    return {"pairs": len(a), "success": int(a.sum()), "reference_success": int(b.sum()),
            "only_this": only, "only_reference": only_ref,
            "mcnemar_p": mcnemar_p(only, only_ref), "success_diff": d.value,
            "success_diff_low": d.low, "success_diff_high": d.high}


EpisodeKey = tuple[str, int]  # (training seed, "" for rows without one; episode seed)


def pair_episodes(eps: Mapping[EpisodeKey, Any],
                  base: Mapping[EpisodeKey, Any]) -> list[tuple[Any, Any]]:
    """(row episode, reference episode) pairs on the same training and episode seed.

    A row without training seeds (a baseline, a planner) pairs each episode seed with every
    training seed of the other side, so a pooled PPO row is paired seed by seed.
    """
    common = sorted(set(eps) & set(base))
    if common:
        return [(eps[k], base[k]) for k in common]
    if eps and {t for t, _ in eps} == {""}:
        return [(eps[("", s)], base[(t, s)]) for t, s in sorted(base) if ("", s) in eps]
    if base and {t for t, _ in base} == {""}:
        return [(eps[(t, s)], base[("", s)]) for t, s in sorted(eps) if ("", s) in base]
    return []


def paired_rows(rows: Mapping[str, Mapping[EpisodeKey, bool]], reference: str,
                n_boot: int = N_BOOTSTRAP, seed: int = 0) -> list[dict[str, Any]]:
    """:func:`paired_outcome` of every row against ``reference`` (one density's rows).

    Args:
        rows: per row label, success by (training seed, episode seed).
        reference: the reference row's label (a key of ``rows``).
        n_boot: bootstrap resamples.
        seed: seed of the bootstrap's generator.

    Raises:
        KeyError: no row ``reference``.
    """
    if reference not in rows:
        raise KeyError(f"no row '{reference}' (rows: {', '.join(rows)})")
    out = []
    for label, eps in rows.items():
        pairs = pair_episodes(eps, rows[reference])
        out.append({"policy": label, "reference": reference,
                    **paired_outcome([a for a, _ in pairs], [b for _, b in pairs], n_boot,
                                     seed)})
    return out
