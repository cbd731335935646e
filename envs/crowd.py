"""Replayed crowds: time windows of a day's tracks, train/test splits, density overlays.

Pedestrians of a replay do not react to the robot: an episode is one (or, for ``density``
k > 1, k overlaid) time windows of recorded tracks, with pedestrians entering and leaving as
recorded. Everything the step loop needs is precomputed per episode as dense arrays over
(time, pedestrian), so stepping is indexing, not searching.

Train and test use disjoint pedestrians. ``split_mode="by-time"`` cuts every day into blocks
of ``block_s`` seconds and sends every ``test_every``-th block to the test split; a track
belongs to the block of its first point, and an episode of a split replays only that split's
tracks. ``split_mode="by-day"`` sends whole days (``test_days``) to the test split.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from crowdnav_mif.data.splits import BLOCK_S, TEST_EVERY, time_block_is_test
from crowdnav_mif.data.types import Track
from crowdnav_mif.forum import N_INTENTIONS


@dataclass(frozen=True)
class SplitSpec:
    """How tracks are divided into train and test.

    Attributes:
        mode: ``"by-time"`` or ``"by-day"``.
        block_s: block length for ``by-time`` [s].
        test_every: every n-th block (index ``n - 1`` modulo n) is test, for ``by-time``.
        test_days: day labels of the test split for ``by-day`` (default: every 5th day in
            sorted order, at least one).
    """

    mode: str = "by-time"
    block_s: float = BLOCK_S
    test_every: int = TEST_EVERY
    test_days: tuple[str, ...] | None = None


class DayReplay:
    """One day's tracks, sorted by (start_step, track_id), with vectorised span arrays.

    Attributes:
        day: day label.
        tracks: the tracks, sorted; a track's index here is its id in the forecast cache.
        start: first global step of each track, shape (n,), int64.
        end: one past the last global step, shape (n,), int64.
    """

    def __init__(self, day: str, tracks: Sequence[Track]) -> None:
        self.day = day
        self.tracks = sorted(tracks, key=lambda t: (t.start_step, t.track_id))
        self.start = np.array([t.start_step for t in self.tracks], np.int64)
        self.end = np.array([t.end_step for t in self.tracks], np.int64)

    @property
    def first_step(self) -> int:
        """First global step with a pedestrian."""
        return int(self.start.min())

    @property
    def last_step(self) -> int:
        """One past the last global step with a pedestrian."""
        return int(self.end.max())

    def counts(self, members: np.ndarray) -> np.ndarray:
        """Pedestrians present per step from :attr:`first_step`, for tracks in ``members``."""
        n = self.last_step - self.first_step
        delta = np.zeros(n + 1, np.int64)
        np.add.at(delta, self.start[members] - self.first_step, 1)
        np.add.at(delta, self.end[members] - self.first_step, -1)
        return np.cumsum(delta)[:n]


@dataclass
class Window:
    """One replayed time window: a day, its first global step and the tracks it replays."""

    day: DayReplay
    t0: int
    members: np.ndarray  # indices into day.tracks (the split's tracks overlapping the window)


@dataclass
class EpisodeCrowd:
    """Dense per-episode pedestrian arrays; time index 0 is the episode start.

    Attributes:
        pos: positions [m], shape (T, n, 2), NaN where absent.
        pos_hold: like ``pos`` but held at the last point after a pedestrian leaves (the
            oracle's future), shape (T, n, 2).
        vel: backward-difference velocities [m/s], shape (T, n, 2), 0 where absent.
        present: shape (T, n), bool.
        intention: final intention of each pedestrian, shape (n,), -1 if none.
        windows: the replayed windows; ``owner[i]`` is the window of pedestrian i and
            ``track_index[i]`` its index in that window's day.
        start_rel: first step of each track relative to its window's t0, shape (n,).
    """

    pos: np.ndarray
    pos_hold: np.ndarray
    vel: np.ndarray
    present: np.ndarray
    intention: np.ndarray
    windows: list[Window]
    owner: np.ndarray
    track_index: np.ndarray
    start_rel: np.ndarray

    @property
    def n(self) -> int:
        """Number of pedestrians in the episode."""
        return int(self.pos.shape[1])

    def track(self, i: int) -> Track:
        """The recorded track of episode pedestrian ``i``."""
        w = self.windows[int(self.owner[i])]
        return w.day.tracks[int(self.track_index[i])]


class ReplayCrowd:
    """Samples episode crowds from recorded (or synthetic) days.

    Args:
        tracks: all tracks, any days; tracks of one day share its time grid.
        split: ``"train"`` or ``"test"`` (or ``"all"``).
        spec: how train and test are separated.
        dt: time step [s].
        source: ``"edinburgh"`` or ``"synthetic"`` (reported, and picks the forecast mode).
    """

    def __init__(
        self,
        tracks: Sequence[Track],
        split: str = "train",
        spec: SplitSpec | None = None,
        dt: float = 0.1,
        source: str = "edinburgh",
    ) -> None:
        if not tracks:
            raise ValueError("replay crowd needs at least one track")
        if split not in ("train", "test", "all"):
            raise ValueError(f"split must be 'train', 'test' or 'all', got {split!r}")
        self.split, self.spec, self.dt, self.source = split, spec or SplitSpec(), dt, source
        by_day: dict[str, list[Track]] = {}
        for t in tracks:
            by_day.setdefault(t.day, []).append(t)
        self.days = [DayReplay(d, ts) for d, ts in sorted(by_day.items())]
        self._members = [self._split_members(d) for d in self.days]
        self._candidates: dict[tuple[int, int], list[np.ndarray]] = {}

    def _split_members(self, day: DayReplay) -> np.ndarray:
        """Indices of the day's tracks that belong to this crowd's split."""
        n = len(day.tracks)
        if self.split == "all":
            return np.arange(n)
        if self.spec.mode == "by-day":
            labels = sorted(d.day for d in self.days)
            test_days = set(self.spec.test_days or labels[4::5] or labels[-1:])
            is_test = np.full(n, day.day in test_days)
        elif self.spec.mode == "by-time":  # the project's one split definition
            is_test = time_block_is_test(day.start, self.dt, self.spec.block_s,
                                         self.spec.test_every)
        else:
            raise ValueError(f"split mode must be 'by-time' or 'by-day', got {self.spec.mode!r}")
        return np.flatnonzero(is_test if self.split == "test" else ~is_test)

    def split_members(self) -> dict[str, np.ndarray]:
        """Per day label, the indices into ``day.tracks`` of this crowd's split."""
        return {d.day: m for d, m in zip(self.days, self._members, strict=True)}

    def candidates(self, stride: int, min_peds: int) -> list[np.ndarray]:
        """Per day, the global start steps (multiples of ``stride``) with >= min_peds present."""
        key = (stride, min_peds)
        if key not in self._candidates:
            out = []
            for day, members in zip(self.days, self._members, strict=True):
                if len(members) == 0:
                    out.append(np.zeros(0, np.int64))
                    continue
                steps = np.arange(day.first_step, day.last_step, dtype=np.int64)
                ok = (day.counts(members) >= min_peds) & (steps % stride == 0)
                out.append(steps[ok])
            self._candidates[key] = out
        return self._candidates[key]

    def sample_windows(
        self, rng: np.random.Generator, n_windows: int, stride: int, min_peds: int,
        separation: int = 0,
    ) -> list[tuple[int, int]]:
        """``n_windows`` (day index, t0) pairs drawn uniformly over all candidate starts.

        Windows of one day never overlap in time: a start is allowed when it is at least
        ``separation`` steps (the episode length) from every window already drawn on that
        day. Each window is drawn uniformly over the allowed starts (up to 20 rejection
        draws, then an exact draw over the allowed set). A track long enough to reach into
        two windows is replayed once, in the first (:meth:`episode`).

        Raises:
            ValueError: the split has no pedestrians, or no allowed start is left for a
                window (density too high for the data).
        """
        cands = self.candidates(stride, min_peds)
        sizes = np.array([len(c) for c in cands], np.int64)
        if sizes.sum() == 0:
            cands = self.candidates(stride, 1)
            sizes = np.array([len(c) for c in cands], np.int64)
        if sizes.sum() == 0:
            raise ValueError(f"the {self.split!r} split has no pedestrians to replay")
        cum = np.cumsum(sizes)
        out: list[tuple[int, int]] = []
        for _ in range(n_windows):
            for _ in range(20):  # usually the first draw is free: keep the cheap path
                p = int(rng.integers(0, cum[-1]))
                d = int(np.searchsorted(cum, p, side="right"))
                t0 = int(cands[d][p - (cum[d] - sizes[d])])
                if not self._conflicts(d, np.array([t0]), out, separation)[0]:
                    break
            else:
                d, t0 = self._draw_allowed(rng, cands, out, separation, n_windows)
            out.append((d, t0))
        return out

    @staticmethod
    def _conflicts(d: int, t0: np.ndarray, placed: list[tuple[int, int]],
                   separation: int) -> np.ndarray:
        """Which starts ``t0`` of day ``d`` are closer than ``separation`` to a placed one."""
        bad = np.zeros(len(t0), bool)
        for d2, t2 in placed:
            if d2 == d:
                bad |= np.abs(t0 - t2) < separation
        return bad

    def _draw_allowed(self, rng: np.random.Generator, cands: list[np.ndarray],
                      placed: list[tuple[int, int]], separation: int,
                      n_windows: int) -> tuple[int, int]:
        """One start drawn uniformly over all allowed starts of all days."""
        allowed = [c[~self._conflicts(d, c, placed, separation)] for d, c in enumerate(cands)]
        sizes = np.array([len(a) for a in allowed], np.int64)
        if sizes.sum() == 0:
            raise ValueError(
                f"cannot replay {n_windows} windows of {separation} steps without overlap: "
                f"the {self.split!r} split has room for {len(placed)} (lower 'density' or "
                "'min_peds', or use more days)"
            )
        cum = np.cumsum(sizes)
        p = int(rng.integers(0, cum[-1]))
        d = int(np.searchsorted(cum, p, side="right"))
        return d, int(allowed[d][p - (cum[d] - sizes[d])])

    def episode(self, windows: list[tuple[int, int]], length: int) -> EpisodeCrowd:
        """Dense arrays for the given windows over ``length`` steps from each t0.

        A pedestrian is replayed once: a track that also overlaps an earlier window of the
        same day is left out of the later one.
        """
        wins = []
        used: dict[int, np.ndarray] = {}
        for d, t0 in windows:
            day, members = self.days[d], self._members[d]
            overlap = (day.start[members] < t0 + length) & (day.end[members] > t0)
            mine = members[overlap]
            if d in used:
                mine = mine[~np.isin(mine, used[d])]
            used[d] = np.concatenate([used.get(d, mine[:0]), mine])
            wins.append(Window(day, t0, mine))
        return build_episode(wins, length, self.dt)


def build_episode(windows: list[Window], length: int, dt: float) -> EpisodeCrowd:
    """Fill the dense (time, pedestrian) arrays of an episode (see :class:`EpisodeCrowd`)."""
    n = sum(len(w.members) for w in windows)
    pos = np.full((length, n, 2), np.nan)
    vel = np.zeros((length, n, 2))
    owner = np.zeros(n, np.int64)
    index = np.zeros(n, np.int64)
    start_rel = np.zeros(n, np.int64)
    intention = np.full(n, -1, np.int64)
    i = 0
    for w_idx, w in enumerate(windows):
        for k in w.members.tolist():
            tr = w.day.tracks[k]
            rel = tr.start_step - w.t0
            a, b = max(rel, 0), min(rel + tr.n, length)
            pos[a:b, i] = tr.xy[a - rel : b - rel]
            v = np.diff(tr.xy, axis=0, prepend=tr.xy[:1]) / dt
            vel[a:b, i] = v[a - rel : b - rel]
            owner[i], index[i], start_rel[i] = w_idx, k, rel
            intention[i] = tr.intention if 0 <= tr.intention < N_INTENTIONS else -1
            i += 1
    present = ~np.isnan(pos[..., 0])
    return EpisodeCrowd(
        pos=pos,
        pos_hold=_hold_last(pos, present),
        vel=vel,
        present=present,
        intention=intention,
        windows=windows,
        owner=owner,
        track_index=index,
        start_rel=start_rel,
    )


def _hold_last(pos: np.ndarray, present: np.ndarray) -> np.ndarray:
    """Forward-fill each pedestrian's position after it leaves (NaN before it enters)."""
    t_idx = np.where(present, np.arange(pos.shape[0])[:, None], -1)
    last = np.maximum.accumulate(t_idx, axis=0)  # (T, n) last present step so far
    cols = np.broadcast_to(np.arange(pos.shape[1]), last.shape)
    out = pos[np.maximum(last, 0), cols]
    out[last < 0] = np.nan
    return out
