"""Raw day files -> cleaned, labelled :class:`~crowdnav_mif.data.types.Dataset`.

Per day: parse (:mod:`.edinburgh`) -> pixels to metres and repeated frames merged
(:mod:`.transform`) -> resampled on the day's global ``dt`` grid (gaps up to
``max_gap_frames`` interpolated) -> cleaning rules (:mod:`.clean`) -> intention label
``forum.region_of(last point)``. Every track that does not make it is counted in the day's
report under one reason.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_mif import forum, paths
from crowdnav_mif.config import merge_config
from crowdnav_mif.data.clean import default_clean_config, reject_reason
from crowdnav_mif.data.edinburgh import day_label, parse_day, require_regular_file
from crowdnav_mif.data.transform import (
    GapTooLongError,
    merge_repeated_frames,
    pixels_to_world,
    resample,
)
from crowdnav_mif.data.types import DT, Dataset, DayReport, Track

_MONTHS = {
    m: i for i, m in enumerate("Jan Feb Mar Apr May Jun Jul Aug Sep Oct Nov Dec".split(), start=1)
}


@dataclass
class EdinburghDayReport(DayReport):
    """A :class:`DayReport` plus the file it came from and lenient-mode warnings."""

    path: str = ""
    warnings: list[str] = field(default_factory=list)


def default_pipeline_config() -> dict[str, Any]:
    """The data pipeline's config (deep-merged with overrides; unknown keys raise)."""
    return {
        "fps": 10.0,  # [frames/s] nominal capture rate: time = frame / fps (paper: 10 Hz)
        "dt": DT,  # [s] output grid step
        "max_gap_frames": 12,  # [frames] longest hole bridged by linear interpolation
        "clean": default_clean_config(),
    }


def resolve_config(config: dict[str, Any] | None) -> dict[str, Any]:
    """Defaults deep-merged with ``config``; raises ConfigError naming an unknown key."""
    cfg = merge_config(default_pipeline_config(), config, where="data pipeline config")
    if cfg["fps"] <= 0 or cfg["dt"] <= 0 or cfg["max_gap_frames"] < 1:
        raise ValueError("data pipeline config: fps, dt and max_gap_frames must be positive")
    return cfg


def day_sort_key(day: str) -> tuple[int, int, str]:
    """Chronological order for ``DDMon`` labels; other labels after them, by name."""
    m = re.fullmatch(r"(\d{1,2})([A-Za-z]{3})", day)
    if m and m.group(2).title() in _MONTHS:
        return (_MONTHS[m.group(2).title()], int(m.group(1)), day)
    return (99, 0, day)


def find_day_files(
    data: str | os.PathLike[str] | None = None, days: Sequence[str] | str | None = None
) -> list[Path]:
    """The day files to load, in chronological order.

    Args:
        data: data directory (or one track file); ``None``: ``$CROWDNAV_MIF_DATA``, then the
            per-user default.
        days: day labels (``["01Jul", "24Aug"]`` or ``"01Jul,24Aug"``); ``None``: all.

    Raises:
        paths.DataNotFoundError: no track files, or a requested day is missing.
        DataFormatError: a track file (or ``data`` itself) is not a regular file.
    """
    root = paths.resolve_data_dir(data)
    if root.is_dir():
        files = sorted(root.glob("tracks.*.txt"))
    else:
        files = [root] if os.path.lexists(root) else []
    if not files:
        raise paths.DataNotFoundError(
            f"no Edinburgh track files (tracks.DDMon.txt) in {root}. {paths.HOW_TO_GET_DATA}"
        )
    by_day = {day_label(f): f for f in files}
    if days is not None:
        wanted = [d.strip() for d in days.split(",")] if isinstance(days, str) else list(days)
        missing = [d for d in wanted if d not in by_day]
        if missing:
            raise paths.DataNotFoundError(
                f"day(s) {', '.join(missing)} not in {root} "
                f"(available: {', '.join(sorted(by_day, key=day_sort_key))})"
            )
        by_day = {d: by_day[d] for d in wanted}
    # a FIFO or a link to a device would hang the digest and the parse
    return [require_regular_file(by_day[d]) for d in sorted(by_day, key=day_sort_key)]


def process_day(
    path: str | os.PathLike[str], config: dict[str, Any], lenient: bool = False
) -> tuple[list[Track], EdinburghDayReport]:
    """Parse, transform, resample, clean and label one day file.

    Args:
        path: the day file.
        config: a resolved pipeline config (:func:`resolve_config`).
        lenient: skip malformed trajectories (counted as ``malformed: <kind>``).

    Returns:
        (kept tracks in file order, the day's report). ``raw == kept + sum(dropped)``.
    """
    parsed = parse_day(path, lenient=lenient)
    report = EdinburghDayReport(
        day=parsed.day, raw=parsed.n_records, path=str(path), warnings=list(parsed.warnings)
    )
    for kind, n in parsed.skipped.items():
        report.drop(f"malformed: {kind}", n)
    dt, tracks = config["dt"], []
    for raw in parsed.tracks:
        frames, xy = merge_repeated_frames(raw.frames, pixels_to_world(raw.px))
        try:
            start, grid_xy = resample(frames, xy, config["fps"], dt, config["max_gap_frames"])
        except GapTooLongError:
            report.drop("long_gap")
            continue
        reason = reject_reason(grid_xy, dt, config["clean"]) if len(grid_xy) else "short_duration"
        if reason:
            report.drop(reason)
            continue
        intention = int(forum.region_of(grid_xy[-1]))
        tracks.append(
            Track(
                f"{parsed.day}:{raw.name}",
                parsed.day,
                start,
                grid_xy,
                intention,
                first_intention=intention,
            )
        )
    report.kept = len(tracks)
    report.labelled = sum(t.labelled for t in tracks)
    return tracks, report


def load_dataset(
    data: str | os.PathLike[str] | None = None,
    days: Sequence[str] | str | None = None,
    config: dict[str, Any] | None = None,
    use_cache: bool = True,
    lenient: bool = False,
) -> Dataset:
    """Load real Edinburgh days: cleaned tracks in metres on a uniform ``dt`` grid.

    Args:
        data: data directory or one track file (default ``$CROWDNAV_MIF_DATA``, then the
            per-user default).
        days: day labels to load (default all found), e.g. ``["24Aug"]`` or ``"24Aug,25Aug"``.
        config: overrides of :func:`default_pipeline_config`.
        use_cache: read/write processed days under ``paths.cache_dir()``.
        lenient: skip malformed trajectories instead of raising.

    Returns:
        Dataset with ``source="edinburgh"``, days in chronological order, one report per day.

    Raises:
        paths.DataNotFoundError: no track files where ``data`` points.
        DataFormatError: a malformed file (strict mode).
    """
    cfg = resolve_config(config)
    tracks: list[Track] = []
    reports: list[DayReport] = []
    for path in find_day_files(data, days):
        if use_cache:
            from crowdnav_mif.data.cache import cached

            day_tracks, report = cached(path, cfg, lenient, process_day, EdinburghDayReport)
        else:
            day_tracks, report = process_day(path, cfg, lenient)
        tracks.extend(day_tracks)
        reports.append(report)
    return Dataset(tracks=tracks, dt=float(cfg["dt"]), reports=reports, source="edinburgh")


def load_forum(data: str | os.PathLike[str] | None = None, seed: int = 0) -> Dataset:
    """Real days when a data directory is asked for or found, else the synthetic default day.

    Args:
        data: data directory (see :func:`load_dataset`).
        seed: seed of the synthetic day (unused for real data).

    Raises:
        paths.DataNotFoundError: ``data`` or ``$CROWDNAV_MIF_DATA`` names a directory
            without track files (asked-for data is never replaced by the synthetic day).
    """
    if paths.data_requested(data) or paths.data_configured(data):
        return load_dataset(data)
    from crowdnav_mif.data.synthetic import generate_day

    return generate_day(seed=seed)


def positions_at(tracks: Sequence[Track], step: int) -> tuple[list[str], np.ndarray]:
    """Ids and positions [m] (n, 2) of the tracks present at global grid index ``step``."""
    ids, pos = [], []
    for t in tracks:
        if t.start_step <= step < t.end_step:
            ids.append(t.track_id)
            pos.append(t.xy[step - t.start_step])
    return ids, np.array(pos).reshape(-1, 2)
