"""Running a predictor over a replayed day for the on-disk forecast cache.

Replayed pedestrians do not react to the robot, and every built-in predictor forecasts a
pedestrian from that pedestrian's own history only, so a day's forecasts need not be computed
in the day's time order. :func:`build_day_cache` has two schedules:

- ``batched`` (the default): up to ``concurrency`` pedestrians' timelines are replayed side
  by side as if they were present at once, each from its own first point, like
  ``eval-predictors`` (:mod:`crowdnav_mif.evaluation.windows`). A pedestrian is admitted on a
  virtual step congruent to its first global step modulo the stride, so the forecast steps of
  every admitted pedestrian fall on the same virtual steps and each one predict call serves
  the whole batch. A real day has 1-2 pedestrians present on average; here a call carries up
  to ``concurrency``.
- ``stepwise`` (the reference): the day in time order with the pedestrians actually present.

For predictors whose output for a pedestrian depends only on its own history (cv, lm, ilm,
lstm, wlstm) both give the same forecasts (bit-identical for the numpy predictors, tested; a
torch model's float32 rounding may depend on the batch shape). A predictor with random
draws that offers ``set_pedestrian_rng`` (the MIF) gets one stream per track,
:func:`crowdnav_mif.predictors.mif.pedestrian_rng` of ``(spec.seed, day, track index)``,
when the track joins: a pedestrian's forecasts then do not depend on the schedule or on
which pedestrians share its batch (tested: one track alone equals the same track inside
the day). Online, the MIF draws from one Generator shared by the pedestrians present,
a different, equally valid draw of the same filter (tested in distribution).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from crowdnav_mif.predictors import Predictor

from .crowd import DayReplay
from .forecast_frame import ForecastFrame, ForecastSpec, concat_frames, forecast_frame

#: pedestrians replayed at once by the batched schedule (part of the cache key; with
#: per-pedestrian streams and batch-invariant kernels it no longer changes a track's
#: forecasts, only the cost: 160 is about 8 % cheaper per point than 64 for the MIF-WLSTM,
#: docs/mif.md "Fast full-strength MIF-WLSTM")
BATCH_PEDS: int = 160
SCHEDULES = ("batched", "stepwise")

Progress = Callable[[int], None]


def build_day_cache(
    day: DayReplay,
    predictor: Predictor,
    spec: ForecastSpec,
    members: np.ndarray | None = None,
    schedule: str = "batched",
    concurrency: int = BATCH_PEDS,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Forecast summaries of the day's tracks ``members`` at every ``stride``-th global step.

    Args:
        day: the day's tracks.
        predictor: reset with ``default_rng(spec.seed)`` before the run.
        spec: the forecast spec.
        members: indices into ``day.tracks`` to forecast (default: all), any order.
        schedule: ``"batched"`` or ``"stepwise"`` (see the module docstring).
        concurrency: pedestrians at once (batched schedule).
        progress: called with the number of track points consumed since the last call.

    Returns:
        ``step0`` and the CSR arrays of :class:`envs.cache_store.DayCache`: rows ordered by
        forecast step, then track index; ``offsets`` spans every forecast step of the day.
    """
    if schedule not in SCHEDULES:
        raise ValueError(f"schedule must be one of {SCHEDULES}, got {schedule!r}")
    if int(concurrency) < 1:
        raise ValueError(f"concurrency must be >= 1, got {concurrency}")
    n = len(day.tracks)
    members = np.arange(n) if members is None else np.unique(np.asarray(members, np.int64))
    if len(members) and (members[0] < 0 or members[-1] >= n):
        raise ValueError(f"members must index the day's {n} tracks")
    predictor.reset(np.random.default_rng(spec.seed))
    run = _run_batched if schedule == "batched" else _run_stepwise
    steps, peds, frames = run(day, members, predictor, spec, int(concurrency), progress)
    return _assemble(day, spec, steps, peds, concat_frames(frames, spec))


def per_pedestrian_streams(predictor: Predictor) -> bool:
    """Whether the build gives ``predictor`` one random stream per track."""
    return callable(getattr(predictor, "set_pedestrian_rng", None))


def _own_stream(predictor: Predictor, day: DayReplay, spec: ForecastSpec, k: int) -> None:
    """Track ``k`` joins: its own stream, if the predictor takes one."""
    if per_pedestrian_streams(predictor):
        from crowdnav_mif.predictors.mif import pedestrian_rng

        predictor.set_pedestrian_rng(k, pedestrian_rng(spec.seed, day.day, k))


def _run_stepwise(
    day: DayReplay, members: np.ndarray, predictor: Predictor, spec: ForecastSpec,
    concurrency: int, progress: Progress | None,
) -> tuple[list[np.ndarray], list[np.ndarray], list[ForecastFrame]]:
    """The day in time order; at each step the members present (ascending track index)."""
    steps, peds, frames = [], [], []
    start, end = day.start.tolist(), day.end.tolist()
    order = members.tolist()  # tracks are sorted by start, so members are too
    busy = np.flatnonzero(day.counts(members) > 0) + day.first_step
    nxt, active, last = 0, [], None
    for s in busy.tolist():
        if last is not None and s != last + 1:
            predictor.update(np.zeros(0, np.int64), np.zeros((0, 2)))  # everybody left
        last = s
        while nxt < len(order) and start[order[nxt]] <= s:
            _own_stream(predictor, day, spec, order[nxt])
            active.append(order[nxt])
            nxt += 1
        active = [k for k in active if end[k] > s]
        ids = np.asarray(active, np.int64)
        predictor.update(ids, np.array([day.tracks[k].xy[s - start[k]] for k in active]))
        if progress:
            progress(len(active))
        if s % spec.stride == 0:
            frames.append(forecast_frame(predictor, ids, spec))
            steps.append(np.full(len(ids), s, np.int64))
            peds.append(ids)
    return steps, peds, frames


def _run_batched(
    day: DayReplay, members: np.ndarray, predictor: Predictor, spec: ForecastSpec,
    concurrency: int, progress: Progress | None,
) -> tuple[list[np.ndarray], list[np.ndarray], list[ForecastFrame]]:
    """Up to ``concurrency`` timelines side by side on a virtual clock ``g``.

    A track joins on a virtual step with ``g = start (mod stride)``; its point ``g - joined``
    is fed at step ``g``, so its global step ``start + g - joined`` is a forecast step exactly
    when ``g`` is a multiple of the stride: every present track forecasts on the same steps.
    """
    stride = spec.stride
    queues = [deque(k for k in members.tolist() if day.start[k] % stride == ph)
              for ph in range(stride)]
    tracks, start = day.tracks, day.start
    joined: dict[int, int] = {}  # track -> virtual step it joined (insertion = join order)
    steps, peds, frames = [], [], []
    g = 0
    while joined or any(queues):
        q = queues[g % stride]
        while q and len(joined) < concurrency:
            k = q.popleft()
            _own_stream(predictor, day, spec, k)
            joined[k] = g
        if joined:
            ids = np.fromiter(joined, np.int64, len(joined))
            local = g - np.fromiter(joined.values(), np.int64, len(joined))
            pairs = zip(ids.tolist(), local.tolist(), strict=True)
            pos = np.array([tracks[k].xy[i] for k, i in pairs])
            predictor.update(ids, pos)
            if progress:
                progress(len(ids))
            if g % stride == 0:
                frames.append(forecast_frame(predictor, ids, spec))
                steps.append(start[ids] + local)
                peds.append(ids)
            for k, i in zip(ids.tolist(), local.tolist(), strict=True):
                if i == tracks[k].n - 1:
                    del joined[k]
        g += 1
    return steps, peds, frames


def _assemble(
    day: DayReplay, spec: ForecastSpec, steps: list[np.ndarray], peds: list[np.ndarray],
    block: ForecastFrame,
) -> dict[str, Any]:
    """CSR arrays over the day's forecast steps, rows sorted by (step, track index)."""
    step0 = day.first_step - day.first_step % spec.stride
    n_j = (day.last_step - step0 + spec.stride - 1) // spec.stride
    s = np.concatenate(steps) if steps else np.zeros(0, np.int64)
    k = np.concatenate(peds) if peds else np.zeros(0, np.int64)
    j = (s - step0) // spec.stride
    order = np.lexsort((k, j))
    offsets = np.zeros(n_j + 1, np.int64)
    offsets[1:] = np.cumsum(np.bincount(j, minlength=n_j))
    return {
        "step0": int(step0),
        "offsets": offsets,
        "ped": k[order].astype(np.int32),
        "traj": block.traj[order], "prob": block.prob[order],
        "label": block.label[order], "belief": block.belief[order],
    }
