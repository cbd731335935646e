"""Pedestrian forecasts for the observation: online, cached on disk, or the replay's truth.

Every source answers the same question: for episode pedestrians ``ids`` at episode step
``t`` (a multiple of ``frame_skip``), the top-N intention trajectories at H sub-sampled
horizon points, their probabilities and labels, and the 34-intention belief
(:class:`ForecastFrame`).

Replayed pedestrians do not react to the robot, so on replay a predictor's outputs do not
depend on the robot: :class:`CachedSource` reads forecasts that :mod:`envs.cache_build` computed
once per day for the crowd's split (every pedestrian observed from its first point) and
:mod:`envs.cache_store` keeps on disk, verified on load, under
``crowdnav_mif.paths.cache_dir()/forecasts``. :class:`OnlineSource` runs the same predictor
step by step from the episode's pedestrians (warmed up on their recorded history since they
entered), so for deterministic predictors it gives exactly the cached numbers.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crowdnav_mif.forum import N_INTENTIONS
from crowdnav_mif.predictors import Predictor

from .cache_build import build_day_cache
from .cache_store import CACHE_FORMAT, DayCache, cache_key, cache_path, load_or_build
from .crowd import DayReplay, EpisodeCrowd
from .forecast_frame import (
    ForecastFrame,
    ForecastSpec,
    concat_frames,
    forecast_frame,
    run_predictor,
    summarise,
)

__all__ = [
    "CACHE_FORMAT", "CachedSource", "DayCache", "ForecastFrame", "ForecastSpec", "OnlineSource",
    "OracleSource", "build_day_cache", "cache_key", "cache_path", "load_or_build",
    "run_predictor", "summarise",
]


# --- sources -----------------------------------------------------------------------------


class OnlineSource:
    """Runs the predictor alongside the episode (synthetic or reactive crowds).

    At reset the predictor is warmed up on the recorded history of the pedestrians present
    at the start; then :meth:`observe` is called every physics step.
    """

    def __init__(self, predictor: Predictor, spec: ForecastSpec) -> None:
        self.predictor, self.spec = predictor, spec
        self._frame: dict[int, int] = {}
        self._block = ForecastFrame.zeros(1, spec)

    def reset(self, crowd: EpisodeCrowd, rng: np.random.Generator) -> None:
        """Reset the predictor and replay the starting pedestrians' history."""
        self.crowd = crowd
        self.predictor.reset(rng)
        ids0 = np.flatnonzero(crowd.present[0]) if crowd.n else np.zeros(0, np.int64)
        tracks = [crowd.track(i) for i in ids0.tolist()]
        offs = crowd.start_rel[ids0]
        for t in range(int(offs.min(initial=0)), 0):
            sel = offs <= t
            pos = [tracks[j].xy[t - offs[j]] for j in np.flatnonzero(sel).tolist()]
            self.predictor.update(ids0[sel], np.asarray(pos).reshape(-1, 2))
        self.observe(0)

    def observe(self, t: int) -> None:
        """Feed episode step ``t``; predict when ``t`` is a forecast step."""
        ids = np.flatnonzero(self.crowd.present[t]) if t < len(self.crowd.present) else []
        ids = np.asarray(ids, np.int64)
        self.predictor.update(ids, self.crowd.pos[t, ids] if len(ids) else np.zeros((0, 2)))
        if t % self.spec.stride == 0:
            frame = forecast_frame(self.predictor, ids, self.spec)
            self._frame = {i: r for r, i in enumerate(ids.tolist())}
            self._block = _padded(frame, self.spec)

    def get(self, t: int, ids: np.ndarray) -> ForecastFrame:
        """Forecasts at the last forecast step for episode pedestrians ``ids``."""
        rows = np.array([self._frame.get(i, -1) for i in ids.tolist()], np.int64)
        return _take(self._block, rows, self.spec)


class CachedSource:
    """Reads the forecasts of the episode's windows from the on-disk day caches.

    Args:
        predictor: the predictor whose forecasts are cached.
        spec: the forecast spec.
        members: per day label, the track indices of the crowd's split (a cache holds only
            those tracks; None: every track).
        split: the split's name (folder labels and messages).
    """

    def __init__(
        self, predictor: Predictor, spec: ForecastSpec,
        members: dict[str, np.ndarray] | None = None, split: str | None = None,
    ) -> None:
        self.predictor, self.spec = predictor, spec
        self.members, self.split = members, split
        self._days: dict[str, DayCache] = {}

    def day_cache(self, day: DayReplay, progress: bool | Callable[[int], None] = True) -> DayCache:
        """The day's cache, verified on first use and built if missing or broken."""
        if day.day not in self._days:
            m = None if self.members is None else self.members[day.day]
            self._days[day.day] = load_or_build(day, self.predictor, self.spec, m, self.split,
                                                progress)
        return self._days[day.day]

    def reset(self, crowd: EpisodeCrowd, rng: np.random.Generator) -> None:
        """Gather the episode's rows: one contiguous slice of each window's day cache."""
        t_len = (crowd.pos.shape[0] + self.spec.stride - 1) // self.spec.stride
        self._rows = np.full((t_len, crowd.n), -1, np.int64)
        parts, base = [], 0
        for w_idx, w in enumerate(crowd.windows):
            cache = self.day_cache(w.day)
            j0 = (w.t0 - cache.step0) // self.spec.stride
            lo, hi = cache.row_range(j0, j0 + t_len)
            local = np.full(len(w.day.tracks), -1, np.int64)
            mine = np.flatnonzero(crowd.owner == w_idx)
            local[crowd.track_index[mine]] = mine
            ped = local[cache.ped[lo:hi]]
            step = np.searchsorted(cache.offsets, np.arange(lo, hi), side="right") - 1 - j0
            keep = ped >= 0
            self._rows[step[keep], ped[keep]] = base + np.flatnonzero(keep)
            parts.append(cache.frame(lo, hi))
            base += hi - lo
        self._block = _padded(_concat(parts, self.spec), self.spec)

    def observe(self, t: int) -> None:
        """Nothing to do: the cache holds every step."""

    def get(self, t: int, ids: np.ndarray) -> ForecastFrame:
        """Forecasts at episode step ``t`` for episode pedestrians ``ids``."""
        return _take(self._block, self._rows[t // self.spec.stride, ids], self.spec)


class OracleSource:
    """The pedestrians' true future from the replay (the upper bound): one trajectory."""

    def __init__(self, spec: ForecastSpec) -> None:
        self.spec = spec

    def reset(self, crowd: EpisodeCrowd, rng: np.random.Generator) -> None:
        """Keep the crowd's held-position arrays."""
        self.crowd = crowd
        self._one_hot = np.full((crowd.n, N_INTENTIONS), 1.0 / N_INTENTIONS, np.float32)
        labelled = np.flatnonzero(crowd.intention >= 0)
        self._one_hot[labelled] = 0.0
        self._one_hot[labelled, crowd.intention[labelled]] = 1.0

    def observe(self, t: int) -> None:
        """Nothing to do: the future is in the replay."""

    def get(self, t: int, ids: np.ndarray) -> ForecastFrame:
        """True positions at the horizon points (held at the exit point after leaving)."""
        out = ForecastFrame.zeros(len(ids), self.spec)
        hold = self.crowd.pos_hold
        steps = np.minimum(t + 1 + self.spec.sub, hold.shape[0] - 1)
        fut = hold[steps][:, ids].transpose(1, 0, 2)  # (n, H, 2)
        fut = np.where(np.isnan(fut), self.crowd.pos[t, ids][:, None], fut)
        out.traj[:, 0] = fut
        out.prob[:, 0] = 1.0
        out.label[:, 0] = self.crowd.intention[ids]
        out.belief[:] = self._one_hot[ids]
        return out


def _take(block: ForecastFrame, rows: np.ndarray, spec: ForecastSpec) -> ForecastFrame:
    """Rows of a padded block (its last row is zeros, so row -1 is padding)."""
    return ForecastFrame(block.traj[rows], block.prob[rows], block.label[rows], block.belief[rows])


def _padded(block: ForecastFrame, spec: ForecastSpec) -> ForecastFrame:
    """``block`` with one zero row appended (the target of row index -1)."""
    return _concat([block, ForecastFrame.zeros(1, spec)], spec)


_concat = concat_frames
