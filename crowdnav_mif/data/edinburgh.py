"""Streaming parser of Edinburgh Informatics Forum track files (``tracks.DDMon.txt``).

Format (see the data directory's README)::

    % Total number of trajectories in file are N
    Properties.Rk=[n_points start end avg_size w h <64-bin histogram>];
     TRACK.Rk=[[x y t];[x y t];...];

x, y are image pixels, t the frame index. The parser reads one line at a time, counts the
points itself (the Properties count is sometimes wrong) and never trusts the header blindly:
the header count must match the number of trajectories found.

Values are checked against the format's domain: frame indices are integers in
``[0, MAX_FRAME]``, non-decreasing within a track; x, y lie on the 640 x 480 px image within
``COORD_MARGIN_PX`` (a track centre a little outside the frame is tracker noise, x = 1e9 px
is not a position). Only regular files are read (a FIFO or a device would block or never
end); a UTF-8 byte-order mark is skipped.

Strict mode raises :class:`~crowdnav_mif.data.types.DataFormatError` (``file:line: reason``)
on the first malformed trajectory. Lenient mode skips malformed trajectories and counts them
per kind in :attr:`ParsedDay.skipped`; file-level problems it can survive (header missing or
wrong) become :attr:`ParsedDay.warnings`. An empty file is an error in both modes.
"""

from __future__ import annotations

import os
import re
import stat
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crowdnav_mif.data.types import DataFormatError

_HEADER_RE = re.compile(
    r"^%?\s*Total\s+number\s+of\s+trajectories\s+in\s+file\s+are\s+(\d+)\s*$"
)
#: characters a TRACK body may hold besides numbers' digits: anything else is not a number
_BAD_CHAR_RE = re.compile(r"[^0-9eE+\-.\s\[\];]")
_NUMBER_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_DAY_RE = re.compile(r"^tracks\.(.+)\.txt$")
_RECORD_RE = re.compile(r"^(Properties|TRACK)\.([A-Za-z0-9_]+)\s*=\s*(.*)$")
HEADER_FORMAT = "'% Total number of trajectories in file are N'"
TRACK_FORMAT = "TRACK.Rk=[[x y t];...;[x y t]];"
#: image size (width, height) [px]
IMAGE_SIZE_PX: tuple[int, int] = (640, 480)
#: [px] how far outside the image a target centre may lie (tracker noise at the border)
COORD_MARGIN_PX: int = 16
#: largest frame index accepted: about 55 h at 10 frames/s (the files reach about 4.7e5)
MAX_FRAME: int = 2_000_000


@dataclass(frozen=True)
class RawTrack:
    """One trajectory as stored in the file.

    Attributes:
        name: the record name, e.g. ``"R12"``.
        line: 1-based line number of its TRACK line.
        frames: frame indices, shape (n,), int64, non-decreasing (repeats allowed).
        px: target centre in image pixels (x right, y down), shape (n, 2), float64.
    """

    name: str
    line: int
    frames: np.ndarray
    px: np.ndarray


@dataclass
class ParsedDay:
    """The parse of one day file.

    Attributes:
        path: the file.
        day: day label (``"01Jul"`` from ``tracks.01Jul.txt``, else the file stem).
        header_count: N from the header line, or -1 when absent (lenient mode only).
        tracks: well-formed trajectories in file order.
        skipped: malformed trajectories skipped in lenient mode, per kind.
        warnings: file-level problems tolerated in lenient mode (``file:line: reason``).
    """

    path: Path
    day: str
    header_count: int
    tracks: list[RawTrack] = field(default_factory=list)
    skipped: dict[str, int] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def n_records(self) -> int:
        """Trajectories found in the file, well-formed or not."""
        return len(self.tracks) + sum(self.skipped.values())


class _BadRecord(Exception):
    """A malformed trajectory: ``kind`` for lenient counting, ``reason`` for the message."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(reason)
        self.kind, self.reason = kind, reason


def day_label(path: str | os.PathLike[str]) -> str:
    """Day label of a track file: ``tracks.01Jul.txt`` -> ``"01Jul"``, else the stem."""
    p = Path(path)
    m = _DAY_RE.match(p.name)
    return m.group(1) if m else p.stem


def parse_points(body: str, name: str) -> np.ndarray:
    """Parse the right-hand side of a TRACK line into an array of points.

    Args:
        body: text after ``TRACK.Rk=``, e.g. ``"[[593 42 95];[588 48 96]];"``.
        name: record name for messages.

    Returns:
        shape (n, 3) float64: x [px], y [px], frame index.

    Raises:
        _BadRecord: broken brackets, wrong field count, non-numeric field or no points.
    """
    body = body.rstrip()
    if body.endswith(";"):
        body = body[:-1].rstrip()
    if body in ("[]", "[[]]"):
        raise _BadRecord("no points", f"TRACK.{name} has no points")
    if not (body.startswith("[[") and body.endswith("]]")):
        raise _BadRecord(
            "broken brackets", f"broken brackets in TRACK.{name}: expected {TRACK_FORMAT}"
        )
    chunks = re.split(r"\]\s*;\s*\[", body[2:-2])
    rows = [c.split() for c in chunks]
    for k, (chunk, row) in enumerate(zip(chunks, rows, strict=True), start=1):
        if "[" in chunk or "]" in chunk or ";" in chunk:
            raise _BadRecord(
                "broken brackets",
                f"broken brackets in TRACK.{name} at point {k}: expected {TRACK_FORMAT}",
            )
        if len(row) != 3:
            raise _BadRecord(
                "wrong field count",
                f"point {k} of TRACK.{name} has {len(row)} fields, expected 3 (x y t)",
            )
    if _BAD_CHAR_RE.search(body):  # nan, inf, 1_000, non-ASCII digits: not the format
        raise _non_numeric(rows, name)
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        raise _non_numeric(rows, name) from None


def _non_numeric(rows: list[list[str]], name: str) -> _BadRecord:
    for k, row in enumerate(rows, start=1):
        for tok in row:
            if not _NUMBER_RE.match(tok):
                return _BadRecord(
                    "non-numeric field", f"non-numeric field '{tok}' at point {k} of TRACK.{name}"
                )
    return _BadRecord("non-numeric field", f"non-numeric field in TRACK.{name}")


def make_raw_track(points: np.ndarray, name: str, line: int) -> RawTrack:
    """Validate frame indices and coordinates of parsed points and build a :class:`RawTrack`.

    Raises:
        _BadRecord: non-finite values, non-integer, decreasing or out-of-range frame
            indices, coordinates off the image.
    """
    if not np.all(np.isfinite(points)):
        raise _BadRecord("non-numeric field", f"non-finite value in TRACK.{name}")
    _check_ranges(points, name)
    t = points[:, 2]
    if np.any(t != np.round(t)):
        k = int(np.argmax(t != np.round(t))) + 1
        raise _BadRecord(
            "non-integer frame",
            f"non-integer frame index {t[k - 1]:g} at point {k} of TRACK.{name}",
        )
    dec = np.flatnonzero(np.diff(t) < 0)
    if dec.size:
        k = int(dec[0]) + 2
        raise _BadRecord(
            "decreasing frames",
            f"decreasing frame index in TRACK.{name}: {t[k - 1]:g} after {t[k - 2]:g} at point {k}",
        )
    return RawTrack(name=name, line=line, frames=t.astype(np.int64), px=points[:, :2].copy())


def _check_ranges(points: np.ndarray, name: str) -> None:
    """Frames in ``[0, MAX_FRAME]`` and x, y on the image (within the margin)."""
    t = points[:, 2]
    bad = np.flatnonzero((t < 0) | (t > MAX_FRAME))
    if bad.size:
        k = int(bad[0]) + 1
        raise _BadRecord(
            "frame out of range",
            f"frame index {t[k - 1]:g} out of range [0, {MAX_FRAME}] at point {k} of TRACK.{name}",
        )
    m = COORD_MARGIN_PX
    hi = np.array(IMAGE_SIZE_PX, np.float64) + m
    off = np.flatnonzero(np.any((points[:, :2] < -m) | (points[:, :2] > hi), axis=1))
    if off.size:
        k = int(off[0]) + 1
        x, y = points[k - 1, 0], points[k - 1, 1]
        raise _BadRecord(
            "off the image",
            f"point {k} of TRACK.{name} at ({x:g}, {y:g}) px is off the "
            f"{IMAGE_SIZE_PX[0]} x {IMAGE_SIZE_PX[1]} px image (margin {m} px)",
        )


def require_regular_file(path: str | os.PathLike[str]) -> Path:
    """``path`` if it is a regular file (or a link to one), else :class:`DataFormatError`.

    A FIFO, a device (``/dev/zero``) or a socket would block or never end when read.
    """
    p = Path(path)
    try:
        mode = os.stat(p).st_mode
    except OSError as exc:
        raise DataFormatError(p, 0, f"cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(mode):
        what = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "not a plain file")
        raise DataFormatError(p, 0, f"not a regular file ({what}); track files must be "
                              "regular files")
    return p


def iter_lines(path: Path) -> Iterator[tuple[int, str]]:
    """Non-blank lines of ``path`` with their 1-based numbers, stripped, one at a time.

    The file must be regular (:func:`require_regular_file`); a UTF-8 byte-order mark is
    skipped and undecodable bytes become U+FFFD (then rejected as non-numeric fields).
    """
    require_regular_file(path)
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if text:
                yield lineno, text


class _DayParser:
    """State machine over the lines of one file (Properties line, then its TRACK line)."""

    def __init__(self, path: Path, lenient: bool) -> None:
        self.path, self.lenient = path, lenient
        self.out = ParsedDay(path=path, day=day_label(path), header_count=-1)
        self.seen: set[str] = set()
        self.pending: tuple[str, int] | None = None  # Properties name, line awaiting TRACK
        self.header_line = 0

    def fail(self, line: int, kind: str, reason: str) -> None:
        """Raise in strict mode; count the skipped trajectory in lenient mode."""
        if not self.lenient:
            raise DataFormatError(self.path, line, reason)
        self.out.skipped[kind] = self.out.skipped.get(kind, 0) + 1

    def warn(self, line: int, reason: str) -> None:
        """Raise in strict mode; record a file-level warning in lenient mode."""
        if not self.lenient:
            raise DataFormatError(self.path, line, reason)
        self.out.warnings.append(f"{self.path}:{line}: {reason}")

    def header(self, lineno: int, text: str) -> bool:
        """Parse the header line; returns whether ``text`` was the header."""
        m = _HEADER_RE.match(text)
        if m:
            self.out.header_count, self.header_line = int(m.group(1)), lineno
            return True
        self.warn(lineno, f"missing header line {HEADER_FORMAT}")
        return False

    def record(self, lineno: int, text: str) -> None:
        """Handle one Properties or TRACK line."""
        m = _RECORD_RE.match(text)
        if m is None:
            if text.startswith(("Properties", "TRACK")):
                kind = "TRACK" if text.startswith("TRACK") else "Properties"
                self.fail(
                    lineno, "broken brackets", f"broken {kind} line: expected {kind}.Rk=[...];"
                )
            else:
                self.warn(lineno, f"unrecognised line starting '{text[:30]}'")
            return
        kind, name, body = m.groups()
        if kind == "Properties":
            self.properties(lineno, name, body)
        else:
            self.track(lineno, name, body)

    def properties(self, lineno: int, name: str, body: str) -> None:
        """A Properties line opens a record; its values are not needed (n_points lies)."""
        self.close_pending()
        if not (body.startswith("[") and body.rstrip().rstrip(";").rstrip().endswith("]")):
            self.fail(
                lineno,
                "broken brackets",
                f"broken brackets in Properties.{name}: expected Properties.Rk=[...];",
            )
            self.seen.add(name)
            return
        self.pending = (name, lineno)

    def track(self, lineno: int, name: str, body: str) -> None:
        """A TRACK line: parse, validate and keep it (or fail / count it)."""
        if self.pending and self.pending[0] != name:
            self.close_pending()
        self.pending = None
        if name in self.seen:
            self.fail(lineno, "duplicate id", f"duplicate trajectory id {name}")
            return
        self.seen.add(name)
        try:
            self.out.tracks.append(make_raw_track(parse_points(body, name), name, lineno))
        except _BadRecord as bad:
            self.fail(lineno, bad.kind, bad.reason)

    def close_pending(self) -> None:
        """A Properties line whose TRACK line never came is a malformed trajectory."""
        if self.pending is None:
            return
        name, line = self.pending
        self.pending = None
        self.seen.add(name)
        self.fail(line, "missing TRACK line", f"Properties.{name} has no TRACK.{name} line")

    def finish(self, last_line: int) -> ParsedDay:
        """End of file: pending record, empty file and header count checks."""
        if last_line == 0:
            raise DataFormatError(self.path, 1, "empty file (no header, no trajectories)")
        self.close_pending()
        n, found = self.out.header_count, self.out.n_records
        if n >= 0 and n != found:
            self.warn(self.header_line, f"header says {n} trajectories but the file has {found}")
        return self.out


def parse_day(path: str | os.PathLike[str], lenient: bool = False) -> ParsedDay:
    """Parse one day file, streaming line by line.

    Args:
        path: a ``tracks.DDMon.txt`` file (any name is accepted; the day label comes from it).
        lenient: skip malformed trajectories (counted in ``skipped``) instead of raising.

    Returns:
        The parsed day.

    Raises:
        DataFormatError: ``file:line: reason`` for empty files, and in strict mode for any
            malformed trajectory, a missing header or a header count that does not match.
    """
    parser = _DayParser(Path(path), lenient)
    last = 0
    first = True
    for lineno, text in iter_lines(parser.path):
        last = lineno
        if first:
            first = False
            if parser.header(lineno, text):
                continue
        parser.record(lineno, text)
    return parser.finish(last)
