"""Parser of Edinburgh track files: well-formed input, each malformed input, lenient mode."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from crowdnav_mif.data import DataFormatError
from crowdnav_mif.data.edinburgh import day_label, parse_day


def track_text(name: str, pts: list[tuple[int, int, int]], lead: str = " ") -> str:
    body = ";".join(f"[{x} {y} {t}]" for x, y, t in pts)
    return f"Properties.{name}=[{len(pts)} 0 0 1.00 2.00];\n{lead}TRACK.{name}=[{body}];\n"


def walk(n: int = 40, t0: int = 100, x0: int = 100, y0: int = 240) -> list[tuple[int, int, int]]:
    return [(x0 + 5 * i, y0, t0 + i) for i in range(n)]


def write_day(path: Path, records: list[str], header: int | None = None) -> Path:
    n = len(records) if header is None else header
    path.write_text(f"% Total number of trajectories in file are  {n} \n\n" + "".join(records))
    return path


def test_well_formed_file(tmp_path: Path) -> None:
    pts = walk(5)
    f = write_day(tmp_path / "tracks.03Mar.txt", [track_text("R1", pts), track_text("R2", pts, "")])
    day = parse_day(f)
    assert day.day == "03Mar" and day.header_count == 2 and day.n_records == 2
    assert [t.name for t in day.tracks] == ["R1", "R2"]
    t = day.tracks[0]
    assert t.line == 4
    np.testing.assert_array_equal(t.frames, [100, 101, 102, 103, 104])
    np.testing.assert_array_equal(
        t.px, [[100, 240], [105, 240], [110, 240], [115, 240], [120, 240]]
    )


def test_header_variants_and_wrong_properties_count(tmp_path: Path) -> None:
    # 24Aug's header has no '%'; the Properties n_points may be wrong: points are counted.
    f = tmp_path / "tracks.24Aug.txt"
    f.write_text(
        "Total number of trajectories in file are 1\n"
        "Properties.R7=[99 1 2];\nTRACK.R7=[[1 2 3];[4 5 6]];\n"
    )
    day = parse_day(f)
    assert day.tracks[0].px.shape == (2, 2) and day.tracks[0].name == "R7"


def test_repeated_frames_and_gaps_are_accepted(tmp_path: Path) -> None:
    pts = [(10, 10, 1), (11, 10, 2), (12, 10, 2), (13, 10, 14)]
    day = parse_day(write_day(tmp_path / "tracks.x.txt", [track_text("R1", pts)]))
    np.testing.assert_array_equal(day.tracks[0].frames, [1, 2, 2, 14])


def test_day_label() -> None:
    assert day_label("/a/tracks.01Jul.txt") == "01Jul"
    assert day_label("other_name.txt") == "other_name"


MALFORMED = [
    (
        "broken brackets",
        " TRACK.R2=[[1 2 3];[4 5 6];\n",
        "broken brackets in TRACK.R2: expected TRACK.Rk=[[x y t];...;[x y t]];",
    ),
    (
        "broken brackets inside",
        " TRACK.R2=[[1 2 3];[4 5 6];7 8 9]];\n",
        "broken brackets in TRACK.R2 at point 2: expected TRACK.Rk=[[x y t];...;[x y t]];",
    ),
    (
        "non-numeric",
        " TRACK.R2=[[1 2 3];[4 abc 6]];\n",
        "non-numeric field 'abc' at point 2 of TRACK.R2",
    ),
    (
        "field count",
        " TRACK.R2=[[1 2 3];[4 5]];\n",
        "point 2 of TRACK.R2 has 2 fields, expected 3 (x y t)",
    ),
    (
        "decreasing frames",
        " TRACK.R2=[[1 2 30];[4 5 31];[4 5 29]];\n",
        "decreasing frame index in TRACK.R2: 29 after 31 at point 3",
    ),
    (
        "non-integer frame",
        " TRACK.R2=[[1 2 3];[4 5 3.5]];\n",
        "non-integer frame index 3.5 at point 2 of TRACK.R2",
    ),
    ("no points", " TRACK.R2=[];\n", "TRACK.R2 has no points"),
]


@pytest.mark.parametrize(("label", "bad_line", "reason"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_track_raises_with_file_line_reason(
    tmp_path: Path, label: str, bad_line: str, reason: str
) -> None:
    records = [
        track_text("R1", walk(3)),
        "Properties.R2=[2 0 0];\n" + bad_line,
        track_text("R3", walk(3)),
    ]
    f = write_day(tmp_path / "tracks.01Jan.txt", records)
    with pytest.raises(DataFormatError, match=re.escape(f"{f}:6: {reason}")) as info:
        parse_day(f)
    assert info.value.line == 6 and info.value.path == str(f) and info.value.reason == reason


def test_empty_file(tmp_path: Path) -> None:
    f = tmp_path / "tracks.01Jan.txt"
    f.write_text("\n  \n")
    with pytest.raises(
        DataFormatError, match=re.escape(f"{f}:1: empty file (no header, no trajectories)")
    ):
        parse_day(f)
    with pytest.raises(DataFormatError, match="empty file"):
        parse_day(f, lenient=True)


def test_header_count_mismatch(tmp_path: Path) -> None:
    f = write_day(tmp_path / "tracks.01Jan.txt", [track_text("R1", walk(3))], header=5)
    msg = f"{f}:1: header says 5 trajectories but the file has 1"
    with pytest.raises(DataFormatError, match=re.escape(msg)):
        parse_day(f)
    day = parse_day(f, lenient=True)
    assert day.warnings == [msg] and len(day.tracks) == 1


def test_missing_header(tmp_path: Path) -> None:
    f = tmp_path / "tracks.01Jan.txt"
    f.write_text(track_text("R1", walk(3)))
    msg = f"{f}:1: missing header line '% Total number of trajectories in file are N'"
    with pytest.raises(DataFormatError, match=re.escape(msg)):
        parse_day(f)
    assert parse_day(f, lenient=True).header_count == -1


def test_broken_properties_and_orphans(tmp_path: Path) -> None:
    f = write_day(tmp_path / "tracks.01Jan.txt", ["Properties.R1=[1 2 3;\n"])
    with pytest.raises(
        DataFormatError, match=re.escape(f"{f}:3: broken brackets in Properties.R1")
    ):
        parse_day(f)
    g = write_day(
        tmp_path / "tracks.02Jan.txt", ["Properties.R1=[1 2 3];\n", track_text("R2", walk(3))]
    )
    with pytest.raises(
        DataFormatError, match=re.escape(f"{g}:3: Properties.R1 has no TRACK.R1 line")
    ):
        parse_day(g)
    h = write_day(tmp_path / "tracks.03Jan.txt", [track_text("R1", walk(3))] * 2)
    with pytest.raises(DataFormatError, match=re.escape(f"{h}:6: duplicate trajectory id R1")):
        parse_day(h)


def test_lenient_mode_skips_and_counts(tmp_path: Path) -> None:
    records = [
        track_text("R1", walk(3)),
        "Properties.R2=[2 0 0];\n TRACK.R2=[[1 2 3];[4 5 6];\n",  # broken brackets
        "Properties.R3=[2 0 0];\n TRACK.R3=[[1 2 3];[4 x 6]];\n",  # non-numeric
        "Properties.R4=[2 0 0];\n TRACK.R4=[[1 2 9];[4 5 6]];\n",  # decreasing
        "Properties.R5=[2 0 0];\n TRACK.R5=[[1 2 9];[4 5 6]];\n",  # decreasing
        track_text("R6", walk(3)),
    ]
    f = write_day(tmp_path / "tracks.01Jan.txt", records)
    day = parse_day(f, lenient=True)
    assert [t.name for t in day.tracks] == ["R1", "R6"]
    assert day.skipped == {"broken brackets": 1, "non-numeric field": 1, "decreasing frames": 2}
    assert day.n_records == 6 and day.warnings == []


@pytest.mark.realdata
def test_real_files_parse_strictly(data_dir: Path) -> None:
    expected = {
        "01Jul": 1262,
        "24Aug": 664,
        "25Aug": 474,
        "26Aug": 1992,
        "27Aug": 2046,
        "28Aug": 1666,
        "02Sep": 1478,
        "04Sep": 1701,
        "05Sep": 302,
        "06Sep": 185,
        "10Sep": 1266,
        "11Sep": 1054,
        "12Sep": 253,
    }
    for f in sorted(data_dir.glob("tracks.*.txt")):
        day = parse_day(f)
        assert day.header_count == len(day.tracks) and not day.skipped
        if day.day in expected:
            assert len(day.tracks) == expected[day.day]
        if day.day == "01Jul":
            t = day.tracks[0]
            assert t.name == "R1" and t.line == 4 and len(t.frames) == 59
            np.testing.assert_array_equal(t.px[0], [593, 42])
            assert t.frames[0] == 95 and t.frames[-1] == 164


# --- out-of-range values, byte-order mark, non-regular files -------------------------------

OUT_OF_RANGE = [
    ("negative frame", " TRACK.R2=[[1 2 -3];[4 5 -2]];\n",
     "frame index -3 out of range [0, 2000000] at point 1 of TRACK.R2"),
    ("frame 1e12", " TRACK.R2=[[1 2 1000000000000];[4 5 1000000000001]];\n",
     "frame index 1e+12 out of range [0, 2000000] at point 1 of TRACK.R2"),
    ("x = 1e9 px", " TRACK.R2=[[1 2 3];[1000000000 5 4]];\n",
     "point 2 of TRACK.R2 at (1e+09, 5) px is off the 640 x 480 px image (margin 16 px)"),
    ("track off the image", " TRACK.R2=[[2000 2 3];[2005 5 4]];\n",
     "point 1 of TRACK.R2 at (2000, 2) px is off the 640 x 480 px image (margin 16 px)"),
    ("y below the image", " TRACK.R2=[[20 497 3];[25 5 4]];\n",
     "point 1 of TRACK.R2 at (20, 497) px is off the 640 x 480 px image (margin 16 px)"),
    ("nan", " TRACK.R2=[[1 2 3];[nan 5 4]];\n", "non-numeric field 'nan' at point 2 of TRACK.R2"),
    ("underscore", " TRACK.R2=[[1 2 3];[4 5 1_0]];\n",
     "non-numeric field '1_0' at point 2 of TRACK.R2"),
]


@pytest.mark.parametrize(("label", "bad_line", "reason"), OUT_OF_RANGE,
                         ids=[m[0] for m in OUT_OF_RANGE])
def test_out_of_range_values_are_format_errors(
    tmp_path: Path, label: str, bad_line: str, reason: str
) -> None:
    records = [track_text("R1", walk(3)), "Properties.R2=[2 0 0];\n" + bad_line]
    f = write_day(tmp_path / "tracks.01Jan.txt", records)
    with pytest.raises(DataFormatError, match=re.escape(f"{f}:6: {reason}")):
        parse_day(f)


def test_out_of_range_counted_under_own_reason_in_lenient_mode(tmp_path: Path) -> None:
    records = [
        track_text("R1", walk(3)),
        track_text("R2", [(1, 2, -5), (2, 2, -4)]),
        track_text("R3", [(10**9, 2, 5), (2, 2, 6)]),
        track_text("R4", [(650, 490, 5), (-10, -12, 6)]),  # inside the 16 px margin: kept
    ]
    day = parse_day(write_day(tmp_path / "tracks.01Jan.txt", records), lenient=True)
    assert [t.name for t in day.tracks] == ["R1", "R4"]
    assert day.skipped == {"frame out of range": 1, "off the image": 1}


def test_byte_order_mark_is_skipped(tmp_path: Path) -> None:
    f = write_day(tmp_path / "tracks.01Jan.txt", [track_text("R1", walk(3))])
    f.write_bytes(b"\xef\xbb\xbf" + f.read_bytes())
    day = parse_day(f)
    assert day.header_count == 1 and [t.name for t in day.tracks] == ["R1"]


@pytest.fixture
def _no_hang():
    """Fail (not hang) if opening a FIFO blocks: SIGALRM after 10 s."""
    import signal

    def boom(signum, frame):
        raise TimeoutError("blocked on a non-regular file")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(10)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


@pytest.mark.usefixtures("_no_hang")
def test_fifo_is_rejected_without_blocking(tmp_path: Path) -> None:
    import os

    from crowdnav_mif.data import find_day_files, load_dataset

    fifo = tmp_path / "tracks.01Jan.txt"
    os.mkfifo(fifo)
    msg = re.escape(f"{fifo}: not a regular file (a FIFO); track files must be regular files")
    with pytest.raises(DataFormatError, match=msg):
        parse_day(fifo)
    with pytest.raises(DataFormatError, match=msg):
        find_day_files(tmp_path)
    with pytest.raises(DataFormatError, match=msg):
        load_dataset(tmp_path)  # the cache digest would read the FIFO first


@pytest.mark.usefixtures("_no_hang")
def test_symlink_to_device_is_rejected(tmp_path: Path) -> None:
    from crowdnav_mif.cli import main

    link = tmp_path / "tracks.02Jan.txt"
    link.symlink_to("/dev/zero")
    with pytest.raises(DataFormatError, match=re.escape(f"{link}: not a regular file (a device)")):
        parse_day(link)
    assert main(["data", "info", "--data", str(tmp_path)]) == 1
    assert main(["data", "info", "--data", str(link)]) == 1
