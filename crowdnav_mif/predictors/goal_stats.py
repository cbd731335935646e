"""Fitted goal statistics for the MIF: a learned time-to-go and empirical goal points.

The paper's Algorithm 2 takes the time-to-go ``T_g`` as the distance to the region centre
over the mean observed step, and samples goals uniformly in the 1.5 m region. On the
Edinburgh tracks the heuristic ``T_g`` is short of the true remaining time in 79 % of the
windows (docs/mif.md, "What limits the MIF at 2 s"), so the nominal trajectory runs ahead of
the pedestrian. Two small statistics, fitted on the train split, replace them when the MIF
is configured with ``time_to_go="learned"`` / ``goal_sampling="empirical"``:

* :class:`TimeToGoModel`: ``log T_g`` as a linear function of features of the observed
  history and the goal (:func:`ttg_features`: log distance to the goal, log recent and mean
  speed, the cosine between the recent heading and the direction to the goal, and their
  product with the log distance), fitted by least squares on cuts of train tracks toward
  their own end point with the true remaining steps as target;
* :class:`EndPointSampler`: per region, a histogram of the track end points on a
  ``grid x grid`` lattice of the region's box (add-``alpha`` smoothed); a goal is a cell
  drawn by its probability and a point uniform in that cell.

Both are stored in one JSON file (:data:`GOAL_STATS_FILE`, shipped in
``crowdnav_mif/weights/``) with a card (split, tracks, git revision) and a SHA-256 of the
payload, checked on load. ``crowdnav-mif fit-goal-stats`` refits them.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_mif.forum import N_INTENTIONS, REGION_CORNERS, REGION_SIZE, region_of
from crowdnav_mif.io import atomic_write
from crowdnav_mif.predictors.base import PredictorError
from crowdnav_mif.predictors.ilm import MAX_T_GO, MIN_T_GO

FORMAT = "crowdnav-mif-goal-stats/1"
#: file name of the shipped statistics in ``crowdnav_mif/weights/``
GOAL_STATS_FILE = "goal_stats.json"
#: observed steps of the "recent" speed and heading estimate [steps]
RECENT: int = 10
#: speed clip for the log features [m/step] (0.1-5 m/s at dt = 0.1 s)
SPEED_CLIP: tuple[float, float] = (0.01, 0.5)
#: distance floor for the log feature [m]
MIN_DIST: float = 0.05
FEATURES: tuple[str, ...] = ("1", "log_d", "log_v_recent", "log_v_mean", "cos", "cos_log_d")


def history_scalars(history: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """The goal-independent part of :func:`ttg_features` for one history.

    Returns ``(x, y, hx, hy, log v_recent, log v_mean)``: the last point, the recent heading
    vector and the two log speeds.
    """
    h = np.asarray(history, np.float64)
    lo, hi = SPEED_CLIP
    if len(h) > 1:
        d = h[1:] - h[:-1]
        with np.errstate(over="ignore", invalid="ignore"):  # huge coordinates: caught later
            v_mean = min(max(float(np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2).mean()), lo), hi)
    else:
        v_mean = 0.12
    k = min(RECENT, len(h) - 1)
    hx, hy = (float(h[-1, 0] - h[-1 - k, 0]), float(h[-1, 1] - h[-1 - k, 1])) if k > 0 \
        else (0.0, 0.0)
    v_recent = min(max(math.hypot(hx, hy) / k, lo), hi) if k > 0 else v_mean
    return (float(h[-1, 0]), float(h[-1, 1]), hx, hy, math.log(v_recent), math.log(v_mean))


def features_from_scalars(scalars: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """:func:`ttg_features` of rows of many histories, shape (n, len(FEATURES)).

    ``scalars`` (n, 6): :func:`history_scalars` of each row's history; ``goals`` (n, 2) [m].
    """
    sc = np.asarray(scalars, np.float64).reshape(-1, 6)
    g = np.asarray(goals, np.float64).reshape(-1, 2)
    tx, ty = g[:, 0] - sc[:, 0], g[:, 1] - sc[:, 1]
    with np.errstate(over="ignore", invalid="ignore"):  # huge coordinates: caught later
        d = np.sqrt(tx ** 2 + ty ** 2)
        hn = np.sqrt(sc[:, 2] ** 2 + sc[:, 3] ** 2)
    moving = hn > 1e-9
    cos = np.where(moving, (tx * sc[:, 2] + ty * sc[:, 3])
                   / np.maximum(d * np.where(moving, hn, 1.0), 1e-9), 0.0)
    log_d = np.log(np.maximum(d, MIN_DIST))
    out = np.empty((len(g), len(FEATURES)))
    out[:, 0] = 1.0
    out[:, 1] = log_d
    out[:, 2] = sc[:, 4]
    out[:, 3] = sc[:, 5]
    out[:, 4] = cos
    out[:, 5] = cos * log_d
    return out


def ttg_features(history: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Features of one observed history toward each goal, shape (n, len(FEATURES)).

    Args:
        history: observed positions [m], shape (T, 2), T >= 1.
        goals: goal positions [m], shape (n, 2).
    """
    g = np.asarray(goals, np.float64).reshape(-1, 2)
    sc = np.broadcast_to(np.array(history_scalars(history)), (len(g), 6))
    return features_from_scalars(sc, g)


@dataclass(frozen=True)
class TimeToGoModel:
    """``T_g = exp(features @ coef)`` steps, clipped to [MIN_T_GO, MAX_T_GO].

    Attributes:
        coef: one coefficient per entry of :data:`FEATURES`, shape (6,).
        residual_sd: standard deviation of the log residual on the fitting set.
    """

    coef: np.ndarray
    residual_sd: float = 0.0

    @classmethod
    def fit(cls, histories: Sequence[np.ndarray], goals: np.ndarray,
            remaining: np.ndarray) -> TimeToGoModel:
        """Least squares of ``log remaining`` on :func:`ttg_features`.

        Args:
            histories: B observed histories [m], each (T_b, 2).
            goals: (B, 2) goal of each history (the track's end point) [m].
            remaining: (B,) true remaining steps (>= 1).
        """
        x = np.concatenate([ttg_features(h, g[None]) for h, g in zip(histories, goals,
                                                                     strict=True)])
        y = np.log(np.maximum(np.asarray(remaining, np.float64), 1.0))
        coef = np.linalg.lstsq(x, y, rcond=None)[0]
        return cls(coef=coef, residual_sd=float(np.std(y - x @ coef)))

    def predict(self, history: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Remaining steps from ``history[-1]`` to each goal, int64 (n,)."""
        g = np.asarray(goals, np.float64).reshape(-1, 2)
        return self.predict_rows(np.broadcast_to(np.array(history_scalars(history)),
                                                 (len(g), 6)), g)

    def predict_rows(self, scalars: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """:meth:`predict` of rows of many histories, int64 (n,).

        ``scalars`` (n, 6): :func:`history_scalars` of each row's history; ``goals`` (n, 2).
        """
        with np.errstate(over="ignore", invalid="ignore"):
            z = features_from_scalars(scalars, goals) @ self.coef
        if not np.all(np.isfinite(z)):  # e.g. coordinates of 1e200 m
            bad = np.asarray(scalars).reshape(-1, 6)[~np.isfinite(z)][0, :2].tolist()
            raise PredictorError(f"learned time-to-go is not finite (last point {bad} m)")
        t = np.rint(np.exp(np.clip(z, 0.0, np.log(MAX_T_GO))))
        return np.clip(t, MIN_T_GO, MAX_T_GO).astype(np.int64)


@dataclass(frozen=True)
class EndPointSampler:
    """Goal points from the per-region histogram of track end points.

    Attributes:
        probs: cell probabilities, shape (34, grid * grid), rows sum to 1; cell ``c`` is
            column ``c % grid``, row ``c // grid`` of the region's box from its corner.
        counts: end points per region in the fitting set, shape (34,).
    """

    probs: np.ndarray
    counts: np.ndarray

    @property
    def grid(self) -> int:
        """Cells per side of a region."""
        return int(round(np.sqrt(self.probs.shape[1])))

    @classmethod
    def fit(cls, end_points: np.ndarray, grid: int = 6, alpha: float = 0.5) -> EndPointSampler:
        """Histogram of ``end_points`` (n, 2) [m] per region; points outside regions skipped."""
        p = np.asarray(end_points, np.float64).reshape(-1, 2)
        reg = region_of(p)
        p, reg = p[reg >= 0], reg[reg >= 0]
        cell = np.clip(((p - REGION_CORNERS[reg]) / REGION_SIZE * grid).astype(np.int64),
                       0, grid - 1)
        flat = reg * grid * grid + cell[:, 1] * grid + cell[:, 0]
        hist = np.bincount(flat, minlength=N_INTENTIONS * grid * grid).reshape(N_INTENTIONS, -1)
        probs = (hist + alpha) / (hist + alpha).sum(axis=1, keepdims=True)
        return cls(probs=probs, counts=hist.sum(axis=1))

    def mean_points(self) -> np.ndarray:
        """Expected goal point of each region [m], shape (34, 2)."""
        g = self.grid
        c = np.arange(g * g)
        centres = (np.stack([c % g, c // g], axis=1) + 0.5) * (REGION_SIZE / g)
        return REGION_CORNERS + self.probs @ centres

    @functools.cached_property
    def cdf(self) -> np.ndarray:
        """Cumulative cell probabilities per region, shape (34, grid * grid)."""
        return np.cumsum(self.probs, axis=1)

    def sample(self, regions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One goal point [m] per entry of ``regions`` (n,), shape (n, 2)."""
        regions = np.asarray(regions, np.int64).reshape(-1)
        return self.sample_from(regions, rng.random((len(regions), 3)))

    def sample_from(self, regions: np.ndarray, u: np.ndarray) -> np.ndarray:
        """:meth:`sample` from given uniforms ``u`` (n, 3), the draws of :meth:`sample`.

        One call can then serve the rows of many pedestrians, each of which drew its ``u``
        from its own stream.
        """
        regions = np.asarray(regions, np.int64).reshape(-1)
        g = self.grid
        cdf = self.cdf[regions]
        cell = np.minimum((cdf < u[:, :1] * cdf[:, -1:]).sum(axis=1), g * g - 1)
        ij = np.stack([cell % g, cell // g], axis=1) + u[:, 1:]
        return REGION_CORNERS[regions] + ij * (REGION_SIZE / g)


@dataclass(frozen=True)
class GoalStats:
    """The two fitted statistics and their card."""

    time_to_go: TimeToGoModel
    goals: EndPointSampler
    card: dict[str, Any]

    def payload(self) -> dict[str, Any]:
        """Plain-data form (without the card and digest)."""
        return {"features": list(FEATURES), "ttg_coef": self.time_to_go.coef.tolist(),
                "ttg_residual_sd": self.time_to_go.residual_sd,
                "goal_grid": self.goals.grid, "goal_probs": self.goals.probs.tolist(),
                "goal_counts": self.goals.counts.tolist()}

    def save(self, path: str | Path) -> str:
        """Write JSON atomically; returns the payload digest."""
        payload = self.payload()
        digest = _digest(payload)
        doc = {"format": FORMAT, "sha256": digest, "card": self.card, **payload}
        with atomic_write(path, "w") as fh:
            fh.write(json.dumps(doc, indent=1))
        return digest

    @classmethod
    def load(cls, path: str | Path | None = None) -> GoalStats:
        """Load and verify (format, shapes, digest); raise :class:`PredictorError` if off."""
        path = Path(path) if path else default_path()
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
            payload = {k: doc[k] for k in ("features", "ttg_coef", "ttg_residual_sd",
                                            "goal_grid", "goal_probs", "goal_counts")}
            if doc.get("format") != FORMAT:
                raise ValueError(f"format {doc.get('format')!r}, want {FORMAT!r}")
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise PredictorError(f"goal statistics {path}: cannot load ({exc})") from exc
        if doc.get("sha256") != _digest(payload):
            raise PredictorError(f"goal statistics {path}: SHA-256 does not match its payload")
        coef = np.asarray(payload["ttg_coef"], np.float64)
        grid = int(payload["goal_grid"])
        probs = np.asarray(payload["goal_probs"], np.float64)
        if (tuple(payload["features"]) != FEATURES or coef.shape != (len(FEATURES),)
                or probs.shape != (N_INTENTIONS, grid * grid) or not np.isfinite(coef).all()
                or (probs < 0).any() or np.abs(probs.sum(axis=1) - 1).max() > 1e-6):
            raise PredictorError(f"goal statistics {path}: bad features, shapes or values")
        return cls(TimeToGoModel(coef, float(payload["ttg_residual_sd"])),
                   EndPointSampler(probs, np.asarray(payload["goal_counts"], np.int64)),
                   dict(doc.get("card", {})))

    def digest(self) -> str:
        """SHA-256 of the payload (part of the MIF's cache key)."""
        return _digest(self.payload())


def _digest(payload: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def default_path() -> Path:
    """The shipped statistics, ``crowdnav_mif/weights/goal_stats.json``."""
    from crowdnav_mif.predictors.weights import WEIGHTS_DIR

    return WEIGHTS_DIR / GOAL_STATS_FILE


def training_cuts(tracks: Sequence[Any], first: int = 2, stride: int = 5):
    """(histories, end points, remaining steps) at cuts ``first, first + stride, ...``."""
    hists, goals, rem = [], [], []
    for tr in tracks:
        for cut in range(first, tr.n, stride):
            hists.append(tr.xy[:cut])
            goals.append(tr.xy[-1])
            rem.append(tr.n - cut)
    return hists, np.asarray(goals).reshape(-1, 2), np.asarray(rem)


def fit_goal_stats(tracks: Sequence[Any], card: dict[str, Any] | None = None,
                   grid: int = 6, alpha: float = 0.5, stride: int = 5) -> GoalStats:
    """Fit both statistics on labelled ``tracks`` (the train split)."""
    hists, goals, rem = training_cuts(tracks, stride=stride)
    ttg = TimeToGoModel.fit(hists, goals, rem)
    sampler = EndPointSampler.fit(np.stack([t.xy[-1] for t in tracks]), grid, alpha)
    full = {"tracks": len(tracks), "cuts": len(rem), "cut_stride": stride, "grid": grid,
            "alpha": alpha, "date": _dt.datetime.now(_dt.timezone.utc).isoformat(
                timespec="seconds"), **(card or {})}
    return GoalStats(ttg, sampler, full)


def evaluate_time_to_go(stats: GoalStats, tracks: Sequence[Any], first: int = 22,
                        stride: int = 10) -> dict[str, float]:
    """Learned and heuristic time-to-go against the true remaining steps on ``tracks``.

    Heuristic: Algorithm 2 to the true region's centre; learned: toward the true end point.
    At the evaluation cuts ``first, first + stride, ...`` with at least 20 steps left.
    """
    from crowdnav_mif.forum import REGION_CENTRES
    from crowdnav_mif.predictors.ilm import time_to_go

    learned, heur, true = [], [], []
    for tr in tracks:
        for cut in range(first, tr.n - 20 + 1, stride):
            h = tr.xy[:cut]
            learned.append(stats.time_to_go.predict(h, tr.xy[-1][None])[0])
            heur.append(time_to_go(h, REGION_CENTRES[tr.intention][None])[0])
            true.append(tr.n - cut)
    lt, ht, tt = (np.log(np.asarray(v, np.float64)) for v in (learned, heur, true))
    return {"windows": len(tt),
            "learned_over_true_median": float(np.exp(np.median(lt - tt))),
            "learned_below_true_share": float(np.mean(lt < tt)),
            "learned_log_rmse": float(np.sqrt(np.mean((lt - tt) ** 2))),
            "heuristic_over_true_median": float(np.exp(np.median(ht - tt))),
            "heuristic_below_true_share": float(np.mean(ht < tt)),
            "heuristic_log_rmse": float(np.sqrt(np.mean((ht - tt) ** 2)))}


def card_markdown(stats: GoalStats, digest: str) -> str:
    """The card of a statistics file, as markdown."""
    c = stats.card
    terms = " + ".join(f"{v:.4f} {n}" for v, n in zip(stats.time_to_go.coef, FEATURES,
                                                      strict=True))
    lines = ["# Card: MIF goal statistics (goal_stats.json)", "",
             "Fitted by `crowdnav-mif fit-goal-stats` (crowdnav_mif/predictors/goal_stats.py).",
             "", f"- split: {json.dumps(c.get('split', {}), sort_keys=True)}",
             f"- fitted on the train split only: {c.get('tracks')} tracks, {c.get('cuts')} "
             f"cuts (every {c.get('cut_stride')} steps); days {', '.join(c.get('days', []))}",
             f"- git: {c.get('git')}; date: {c.get('date')}; payload SHA-256: {digest}",
             f"- time-to-go: log T_g = {terms}; log residual sd "
             f"{stats.time_to_go.residual_sd:.3f}",
             f"- goal points: {stats.goals.grid} x {stats.goals.grid} histogram per region, "
             f"add-{c.get('alpha')} smoothing; end points per region min "
             f"{int(stats.goals.counts.min())}, max {int(stats.goals.counts.max())}", ""]
    if "val" in c:
        lines += ["Validation split (true region; T_g against the true remaining steps):", "",
                  "| time-to-go | median ratio to true | share below true | log RMSE |",
                  "|---|---|---|---|"]
        v = c["val"]
        for k in ("learned", "heuristic"):
            lines.append(f"| {k} | {v[f'{k}_over_true_median']:.3f} | "
                         f"{v[f'{k}_below_true_share']:.3f} | {v[f'{k}_log_rmse']:.3f} |")
        lines += ["", f"{v['windows']} windows (cuts 22, 32, ... with >= 20 steps left)."]
    return "\n".join(lines) + "\n"
