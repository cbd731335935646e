"""Fuzz test of the track-file parser: a few hundred seeded corrupted files.

Every outcome must be a ``file:line`` error, a counted lenient skip, or acceptance of a file
whose values are all in the documented domain; never a traceback, a hang or nonsense kept.
"""

from __future__ import annotations

from pathlib import Path

import fuzz_tracks

from crowdnav_mif.data.edinburgh import COORD_MARGIN_PX, IMAGE_SIZE_PX, MAX_FRAME, parse_day
from crowdnav_mif.data.pipeline import process_day, resolve_config
from crowdnav_mif.data.types import DataFormatError


def test_domain_bounds_match_the_parser() -> None:
    assert (fuzz_tracks.IMAGE_W, fuzz_tracks.IMAGE_H) == IMAGE_SIZE_PX
    assert fuzz_tracks.MARGIN_PX == COORD_MARGIN_PX and fuzz_tracks.MAX_FRAME == MAX_FRAME


def test_corrupted_track_files(tmp_path: Path) -> None:
    cfg = resolve_config(None)
    counts, bad = fuzz_tracks.run_fuzz(
        tmp_path, seed=0, n=300, parse_day=parse_day,
        process_day=lambda p, lenient: process_day(p, cfg, lenient), error_type=DataFormatError,
    )
    assert counts["tried"] == 300
    assert bad == [], f"{counts}: {bad[:5]}"
