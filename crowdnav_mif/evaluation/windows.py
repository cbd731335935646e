"""Filtering evaluation (paper Tables I/II, long horizon): windows along test tracks.

Evaluation windows. Every track is replayed from its first point through the online
predictor interface (``update`` once per 0.1 s step, as in the environment). A *window* is an
observation cut ``t`` (number of points observed, ``x_{1:t}``) with ``t = t0, t0 + stride,
...`` where ``t0 = T_f + warmup = 22`` (the MIF's first filter iteration) and ``stride = 10``
(1 s), as long as at least ``horizons[0] = 20`` future points remain. At each window every
predictor forecasts and is scored against the track's own future:

- ``h20``: the next 20 steps (2 s; Tables I/II);
- ``h50``: the next 50 steps (5 s), windows with >= 50 future points only;
- ``end``: the whole rest of the track (at least 20 steps).

``WindowSpec(horizons=PLANNER_HORIZONS)`` also scores ``h10``, ``h30`` and ``h40`` (1, 3 and
4 s, the planner's horizons), each on the windows with that many future points; 2 s stays
first, so the windows are the same. The default spec (and so the fingerprints of saved
evaluation chunks) is unchanged.

IEA uses the belief at the window; "final" means the last window of each track (the paper's
"final iteration"), "all" the mean over windows. Tracks are run ``concurrency`` at a time as
concurrently present pedestrians (batched motion-model calls), admitted on global steps that
are multiples of ``stride`` so that windows of all tracks fall on the same steps.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crowdnav_mif import metrics
from crowdnav_mif.data.types import Track
from crowdnav_mif.predictors.base import Prediction, Predictor

#: [steps] 2 s first (it decides which windows exist), then 1, 3, 4 and 5 s
PLANNER_HORIZONS: tuple[int, ...] = (20, 10, 30, 40, 50)


@dataclass(frozen=True)
class WindowSpec:
    """Where windows are cut and what is scored.

    Attributes:
        first: first observation cut [points] (T_f + warmup of the MIF).
        stride: steps between cuts of one track.
        horizons: fixed horizons [steps]; the first one is required for a window to exist,
            the others are scored where the window has that many future points.
        end: also score the rest of each track (``"end"``).
        ntis: NTI subsets scored for predictors with intentions.
        nll_horizons: horizons whose NLL is computed (KDE per step: the costly metric).
    """

    first: int = 22
    stride: int = 10
    horizons: tuple[int, ...] = (20, 50)
    end: bool = True
    ntis: tuple[int, ...] = (1, 3, 34)
    nll_horizons: tuple[str, ...] = ("h20",)

    def cuts(self, n: int) -> list[int]:
        """Observation cuts of a track with ``n`` points."""
        return list(range(self.first, n - self.horizons[0] + 1, self.stride))


class Accumulator:
    """Running sums per key and metric (NaN values skipped): mean and standard error."""

    def __init__(self) -> None:
        self._s: dict[tuple, dict[str, list[float]]] = {}

    def add(self, key: tuple, values: dict[str, float]) -> None:
        """Add one observation of several metrics under ``key``."""
        d = self._s.setdefault(key, {})
        for m, v in values.items():
            v = float(v)
            if np.isnan(v):
                continue
            acc = d.setdefault(m, [0.0, 0.0, 0.0])
            acc[0] += 1
            acc[1] += v
            acc[2] += v * v

    def keys(self) -> list[tuple]:
        """Keys in insertion order."""
        return list(self._s)

    def mean(self, key: tuple, metric: str) -> float:
        """Mean of ``metric`` under ``key`` (NaN when absent)."""
        acc = self._s.get(key, {}).get(metric)
        return acc[1] / acc[0] if acc else float("nan")

    def sem(self, key: tuple, metric: str) -> float:
        """Standard error of the mean (NaN with fewer than 2 values)."""
        acc = self._s.get(key, {}).get(metric)
        if not acc or acc[0] < 2:
            return float("nan")
        n, s, q = acc
        var = max(q / n - (s / n) ** 2, 0.0) * n / (n - 1)
        return float(np.sqrt(var / n))

    def count(self, key: tuple, metric: str) -> int:
        """Number of values of ``metric`` under ``key``."""
        acc = self._s.get(key, {}).get(metric)
        return int(acc[0]) if acc else 0

    def merge(self, other: Accumulator) -> None:
        """Add another accumulator's sums (results of a parallel worker)."""
        for key, d in other._s.items():
            mine = self._s.setdefault(key, {})
            for m, acc in d.items():
                cur = mine.setdefault(m, [0.0, 0.0, 0.0])
                for i in range(3):
                    cur[i] += acc[i]

    def to_json(self) -> list[list[Any]]:
        """The raw sums as JSON-ready ``[key, {metric: [n, sum, sum of squares]}]`` pairs."""
        return [[list(key), d] for key, d in self._s.items()]

    @staticmethod
    def from_json(rows: list[list[Any]]) -> Accumulator:
        """The accumulator :meth:`to_json` wrote (keys back to tuples)."""
        acc = Accumulator()
        for key, d in rows:
            acc._s[tuple(key)] = {m: [float(x) for x in v] for m, v in d.items()}
        return acc

    def as_rows(self) -> list[dict[str, Any]]:
        """One dict per key: the key fields, ``n`` and the mean of every metric."""
        out = []
        for key, d in self._s.items():
            row: dict[str, Any] = {"key": key}
            row.update({m: acc[1] / acc[0] for m, acc in d.items()})
            row["n"] = max(int(acc[0]) for acc in d.values())
            out.append(row)
        return out


@dataclass
class FilterRun:
    """Aggregated metrics and timing of one filtering evaluation.

    ``acc`` keys: ``(predictor, nti, horizon)`` for the trajectory metrics (mean/min AOE/FOE
    /MOE, nll); ``(predictor, "iea", "all" | "final")`` for iea1/iea3 [0/1 per window].
    """

    acc: Accumulator = field(default_factory=Accumulator)
    seconds: dict[str, float] = field(default_factory=dict)
    n_tracks: int = 0
    n_windows: int = 0


def predict_subset(pred: Predictor, ids: np.ndarray, horizon: int) -> Prediction:
    """``pred.predict`` for a subset of the pedestrians of the last update."""
    saved = pred._ids  # noqa: SLF001 - the base keeps the present ids here
    pred._ids = np.asarray(ids, np.int64)
    try:
        return pred.predict(horizon)
    finally:
        pred._ids = saved


def _subsets(pred: Predictor, p: Prediction, i: int, ntis: Sequence[int]):
    """(label, weights) sample subsets of pedestrian ``i`` to score."""
    w = p.weights[i]
    if not pred.uses_intentions or (p.intention[i] < 0).all():
        return [("-", w)]
    out = []
    for k in ntis:
        sub = w * metrics.top_k_mask(p.belief[i], p.intention[i], k)
        out.append((str(k), sub / sub.sum()))
    return out


def distinct_samples(pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct rows of ``pos`` (S, n, 2) and the index (S,) of each row among them.

    Rows are grouped by a fixed random projection (fast), then checked for exact equality;
    on any mismatch the exact ``np.unique(axis=0)`` is used.
    """
    flat = pos.reshape(len(pos), -1)
    proj = flat @ np.random.default_rng(12345).standard_normal(flat.shape[1])
    _, first, inv = np.unique(proj, return_index=True, return_inverse=True)
    inv = inv.reshape(-1)
    uniq = pos[first]
    if not np.array_equal(uniq[inv], pos):
        u, inv = np.unique(flat, axis=0, return_inverse=True)
        uniq, inv = u.reshape(-1, *pos.shape[1:]), inv.reshape(-1)
    return uniq, inv


def score_window(
    pred: Predictor, p: Prediction, i: int, future: np.ndarray, spec: WindowSpec
) -> list[dict[str, Any]]:
    """Metric rows (one per NTI subset and horizon) of pedestrian ``i`` of prediction ``p``.

    Exact duplicates among the samples (particles sharing a motion-model row) are scored
    once with their summed weight: the same numbers as scoring every sample
    (:func:`metrics.sample_errors`, :func:`metrics.nll`; tested).
    """
    n = len(future)
    pos = p.positions[i, :, :n]
    uniq, inv = distinct_samples(pos)
    oe = np.sqrt(np.sum((uniq - future[None]) ** 2, axis=-1))  # (U, n)
    csum, cmax = np.cumsum(oe, axis=1), np.maximum.accumulate(oe, axis=1)
    spans = [(f"h{h}", h) for h in spec.horizons if n >= h]
    if spec.end:
        spans.append(("end", n))
    rows = []
    for nti, w in _subsets(pred, p, i, spec.ntis):
        wu = np.bincount(inv, weights=w, minlength=len(uniq))
        used = wu > 0
        for label, h in spans:
            per = {"aoe": csum[:, h - 1] / h, "foe": oe[:, h - 1], "moe": cmax[:, h - 1]}
            r: dict[str, Any] = {"nti": nti, "horizon": label}
            for k, v in per.items():
                r[f"mean_{k}"] = float(np.dot(wu, v))
                r[f"min_{k}"] = float(v[used].min())
            multi = int((w > 0).sum()) > 1
            r["nll"] = (
                metrics.nll_fast(uniq[used, :h], future[:h], wu[used], v2=float(np.sum(w**2)))
                if multi and label in spec.nll_horizons
                else float("nan")
            )
            rows.append(r)
    return rows


def _chunks(ids: list[int], rest: dict[int, int], budget: int = 6000) -> list[list[int]]:
    """Split window pedestrians so that n x max-horizon stays within ``budget``."""
    order = sorted(ids, key=lambda k: rest[k])
    out: list[list[int]] = []
    cur: list[int] = []
    for k in order:
        if cur and (len(cur) + 1) * rest[k] > budget:
            out.append(cur)
            cur = []
        cur.append(k)
    return out + ([cur] if cur else [])


def run_filtering(
    tracks: Sequence[Track],
    predictors: dict[str, Predictor],
    spec: WindowSpec | None = None,
    seed: int = 0,
    concurrency: int = 64,
    progress: Callable[[int], None] | None = None,
) -> FilterRun:
    """Replay ``tracks`` through every predictor and score all windows.

    Args:
        tracks: labelled tracks (intention >= 0).
        predictors: name -> predictor; each is reset with ``default_rng(seed)``.
        spec: window definition (default :class:`WindowSpec`).
        seed: seed of every predictor's Generator.
        concurrency: tracks present at once.
        progress: called with the number of tracks finished since the last call.

    Returns:
        A :class:`FilterRun` with one row per (predictor, track, cut, NTI, horizon).
    """
    spec = spec or WindowSpec()
    run = FilterRun(seconds={k: 0.0 for k in predictors})
    for pred in predictors.values():
        pred.reset(np.random.default_rng(seed))
    todo = [i for i, t in enumerate(tracks) if spec.cuts(t.n)]
    run.n_tracks = len(todo)
    last_cut = {i: spec.cuts(tracks[i].n)[-1] for i in todo}
    queue, active, g = list(todo), {}, 0
    while queue or active:
        if g % spec.stride == 0:
            while queue and len(active) < concurrency:
                active[queue.pop(0)] = g
        ids = np.array(sorted(active), np.int64)
        local = {int(k): g - active[int(k)] + 1 for k in ids}  # points observed
        pos = np.stack([tracks[k].xy[local[k] - 1] for k in ids.tolist()])
        for name, pred in predictors.items():
            t0 = time.perf_counter()
            pred.update(ids, pos)
            run.seconds[name] += time.perf_counter() - t0
        due = [k for k in ids.tolist() if local[k] in _cut_set(spec, tracks[k].n)]
        if due:
            _score_due(run, tracks, predictors, due, local, last_cut, spec)
        done = [k for k in ids.tolist() if local[k] >= last_cut[k]]
        for k in done:
            del active[k]
        if progress and done:
            progress(len(done))
        g += 1
    return run


def _cut_set(spec: WindowSpec, n: int) -> range:
    return range(spec.first, n - spec.horizons[0] + 1, spec.stride)


def _score_due(run, tracks, predictors, due, local, last_cut, spec) -> None:
    rest = {k: tracks[k].n - local[k] for k in due}
    for name, pred in predictors.items():
        for chunk in _chunks(due, rest):
            t0 = time.perf_counter()
            p = predict_subset(pred, np.array(chunk, np.int64), max(rest[k] for k in chunk))
            run.seconds[name] += time.perf_counter() - t0
            for i, k in enumerate(chunk):
                tr = tracks[k]
                future = tr.xy[local[k] : local[k] + rest[k]]
                if pred.uses_intentions:
                    hit = {
                        "iea1": metrics.top_k_correct(p.belief[i], tr.intention, 1),
                        "iea3": metrics.top_k_correct(p.belief[i], tr.intention, 3),
                    }
                    run.acc.add((name, "iea", "all"), hit)
                    if local[k] == last_cut[k]:
                        run.acc.add((name, "iea", "final"), hit)
                for r in score_window(pred, p, i, future, spec):
                    run.acc.add((name, r.pop("nti"), r.pop("horizon")), r)
    run.n_windows += len(due)


#: work of forked workers, inherited (not pickled): (jobs, counter)
_FORK_STATE: dict[str, Any] = {}


def _worker(w: int) -> FilterRun:
    tracks, predictors, spec, seed, concurrency = _FORK_STATE["jobs"][w]
    counter = _FORK_STATE["counter"]

    def bump(n: int) -> None:
        with counter.get_lock():
            counter.value += n

    torch = sys.modules.get("torch")  # only if a predictor uses it
    if torch is not None:
        torch.set_num_threads(1)
    return run_filtering(tracks, predictors, spec, seed, concurrency, bump)


def run_filtering_parallel(
    tracks: Sequence[Track],
    predictors: dict[str, Predictor],
    spec: WindowSpec | None = None,
    seed: int = 0,
    concurrency: int = 64,
    workers: int = 2,
    progress: Callable[[int], None] | None = None,
) -> FilterRun:
    """:func:`run_filtering` over ``workers`` forked processes (tracks interleaved).

    Worker ``w`` gets tracks ``w, w + workers, ...`` and its own copy of the predictors
    (seeded alike); the accumulators are merged. Deterministic for a given ``workers``.
    """
    if workers <= 1:
        return run_filtering(tracks, predictors, spec, seed, concurrency, progress)
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    ctx = mp.get_context("fork")
    counter = ctx.Value("i", 0)
    _FORK_STATE["counter"] = counter
    _FORK_STATE["jobs"] = [(list(tracks[w::workers]), predictors, spec, seed, concurrency)
                           for w in range(workers)]
    with ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        futs = [pool.submit(_worker, w) for w in range(workers)]
        seen = 0
        while not all(f.done() for f in futs):
            time.sleep(0.5)
            if progress and counter.value > seen:
                progress(counter.value - seen)
                seen = counter.value
        parts = [f.result() for f in futs]
    _FORK_STATE.clear()
    if progress and counter.value > seen:
        progress(counter.value - seen)
    return merge_runs(parts, list(predictors))


def merge_runs(parts: Sequence[FilterRun], names: Sequence[str]) -> FilterRun:
    """One run from several (sums, counts and timings added)."""
    run = FilterRun(seconds={k: 0.0 for k in names})
    for part in parts:
        run.acc.merge(part.acc)
        run.n_tracks += part.n_tracks
        run.n_windows += part.n_windows
        for k, v in part.seconds.items():
            run.seconds[k] = run.seconds.get(k, 0.0) + v
    return run
