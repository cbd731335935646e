"""Typed containers for trajectories. Every layer above the data pipeline uses these."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Uniform time step of all processed trajectories [s] (paper: 10 Hz).
DT: float = 0.1


class DataFormatError(ValueError):
    """Malformed track file. The message names the file, the line number and the reason.

    ``line`` 0 marks a problem of the file as a whole (not a regular file, unreadable):
    the message is then ``file: reason``.
    """

    def __init__(self, path: str, line: int, reason: str) -> None:
        self.path, self.line, self.reason = str(path), int(line), reason
        super().__init__(f"{path}:{line}: {reason}" if self.line > 0 else f"{path}: {reason}")


@dataclass(frozen=True)
class Track:
    """One pedestrian trajectory on the uniform time base.

    Attributes:
        track_id: unique id, ``"<day>:<Rk>"`` for real data, ``"syn<seed>:<k>"`` for synthetic.
        day: day label (``"01Jul"``) or ``"synthetic"``.
        start_step: index of the first point on the day's global grid; absolute time
            ``[s] = start_step * dt``. Tracks of one day share the grid, so replay aligns them.
        xy: positions [m], world frame (y up), shape (T, 2), float64, one row per ``dt``.
        intention: goal region containing the last point, in [0, 34); -1 if none (such tracks
            still replay as pedestrians but are not labelled predictor data).
        change_step: row of ``xy`` at which the intention changed (synthetic §IV-E data); -1 none.
        first_intention: intention before the change (equals ``intention`` when no change).
    """

    track_id: str
    day: str
    start_step: int
    xy: np.ndarray
    intention: int
    change_step: int = -1
    first_intention: int = -1

    @property
    def n(self) -> int:
        """Number of points."""
        return int(self.xy.shape[0])

    @property
    def end_step(self) -> int:
        """Global grid index one past the last point."""
        return self.start_step + self.n

    @property
    def labelled(self) -> bool:
        """Whether the track ends inside a goal region."""
        return self.intention >= 0


@dataclass
class DayReport:
    """What cleaning did to one day: counts per reason. Nothing is dropped uncounted."""

    day: str
    raw: int = 0
    kept: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    labelled: int = 0  # kept tracks that end in a region

    @property
    def pct_in_region(self) -> float:
        """Share of kept tracks that end inside a goal region [%]."""
        return 100.0 * self.labelled / self.kept if self.kept else 0.0

    def drop(self, reason: str, n: int = 1) -> None:
        """Count ``n`` tracks dropped for ``reason``."""
        self.dropped[reason] = self.dropped.get(reason, 0) + n


@dataclass
class Dataset:
    """Processed trajectories of one or more days.

    Attributes:
        tracks: all kept tracks, labelled or not.
        dt: time step [s].
        reports: cleaning report per day.
        source: ``"edinburgh"`` or ``"synthetic"``.
    """

    tracks: list[Track]
    dt: float = DT
    reports: list[DayReport] = field(default_factory=list)
    source: str = "edinburgh"

    @property
    def days(self) -> list[str]:
        """Day labels in first-seen order."""
        return list(dict.fromkeys(t.day for t in self.tracks))

    def by_day(self, day: str) -> list[Track]:
        """The tracks of one day."""
        return [t for t in self.tracks if t.day == day]

    def labelled(self) -> list[Track]:
        """Tracks that end in a goal region (predictor data)."""
        return [t for t in self.tracks if t.labelled]


@dataclass(frozen=True)
class Split:
    """A deterministic train/val/test partition of tracks (disjoint by track_id)."""

    train: list[Track]
    val: list[Track]
    test: list[Track]
