"""A seeded generator of corrupted Edinburgh track files and the rule every outcome must meet.

Each variant starts from a small valid day file and applies one corruption: a semantic one
whose verdict is known (a frame of 1e12 must be rejected, a byte-order mark must be
accepted) or a blind byte-level one (flip, insert, delete, truncate) whose verdict is not.
The parser is run in strict and lenient mode and the outcome classified:

- good: a ``DataFormatError`` whose message is ``<file>:<line>: <reason>`` (strict), a
  lenient parse whose skipped trajectories are counted, or acceptance of a file whose
  every accepted value lies in the documented domain (and, for semantic variants, whose
  verdict is "valid");
- bad: any other exception (a traceback), more than a few seconds (a hang), a parse that
  keeps values outside the domain or accepts a variant known to be invalid, or a valid
  variant rejected.

The domain bounds are written here, independently of the parser's constants.
"""

from __future__ import annotations

import re
import signal
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np

IMAGE_W, IMAGE_H, MARGIN_PX = 640, 480, 16  # [px] image and the documented margin
MAX_FRAME = 2_000_000  # largest documented frame index
TIME_LIMIT_S = 5


def base_records(rng: np.random.Generator, n_tracks: int = 6) -> list[list[tuple[int, int, int]]]:
    """Valid tracks: straight walks inside the image, frames increasing (some repeated)."""
    out = []
    for _ in range(n_tracks):
        n = int(rng.integers(16, 40))
        x0, y0 = rng.integers(40, 600), rng.integers(40, 440)
        vx, vy = rng.integers(-5, 6, size=2)
        t0 = int(rng.integers(0, 50_000))
        pts, t = [], t0
        for i in range(n):
            x = int(np.clip(x0 + vx * i, 2, 635))
            y = int(np.clip(y0 + vy * i, 2, 457))
            pts.append((x, y, t))
            t += int(rng.choice([0, 1, 1, 1, 2]))
        out.append(pts)
    return out


def render(tracks: list[list[tuple[int, int, int]]], header: int | None = None) -> str:
    """The text of a day file holding ``tracks`` (header count ``header``, default right)."""
    n = len(tracks) if header is None else header
    lines = [f"% Total number of trajectories in file are  {n} ", ""]
    for k, pts in enumerate(tracks, start=1):
        hist = " ".join(["0.00"] * 64)
        lines.append(f"Properties.R{k}=[{len(pts)} {pts[0][2]} {pts[-1][2]} 1.0 2.0 3.0 {hist} ];")
        body = ";".join(f"[{x} {y} {t}]" for x, y, t in pts)
        lines.append(f" TRACK.R{k}=[{body}];")
        lines.append("")
    return "\n".join(lines) + "\n"


# --- semantic corruptions: (name, verdict, fn(rng, tracks) -> bytes) -----------------------


def _set_point(rng, tracks, field, value):
    j = int(rng.integers(len(tracks)))
    k = int(rng.integers(len(tracks[j])))
    pts = [list(p) for p in tracks[j]]
    pts[k][field] = value
    if field == 2:  # keep frames non-decreasing so only the range is wrong
        if value < pts[0][2]:
            k, pts[0][2] = 0, value
        else:
            for m in range(k, len(pts)):
                pts[m][2] = max(pts[m][2], value)
    t2 = [list(map(tuple, pts)) if i == j else t for i, t in enumerate(tracks)]
    return render(t2).encode()


def _shift_track(rng, tracks, dx, dy, dt=0):
    j = int(rng.integers(len(tracks)))
    t2 = [[(x + dx, y + dy, t + dt) for x, y, t in tr] if i == j else tr
          for i, tr in enumerate(tracks)]
    return render(t2).encode()


def _replace_token(rng, tracks, token):
    text = render(tracks)
    lines = text.split("\n")
    idx = [i for i, s in enumerate(lines) if s.startswith(" TRACK")]
    i = int(rng.choice(idx))
    nums = list(re.finditer(r"-?\d+", lines[i].split("=", 1)[1]))
    m = nums[int(rng.integers(len(nums)))]
    off = len(lines[i].split("=", 1)[0]) + 1
    lines[i] = lines[i][: off + m.start()] + token + lines[i][off + m.end():]
    return "\n".join(lines).encode()


def _swap_points(rng, tracks):
    j = int(rng.integers(len(tracks)))
    pts = list(tracks[j])
    k = int(rng.integers(len(pts) - 1))
    while pts[k][2] == pts[k + 1][2]:
        k = (k + 1) % (len(pts) - 1)
    pts[k], pts[k + 1] = pts[k + 1], pts[k]
    return render([pts if i == j else t for i, t in enumerate(tracks)]).encode()


def _drop_line(rng, tracks, prefix):
    lines = render(tracks).split("\n")
    idx = [i for i, s in enumerate(lines) if s.lstrip().startswith(prefix)]
    del lines[int(rng.choice(idx))]
    return "\n".join(lines).encode()


def _dup_record(rng, tracks):
    lines = render(tracks).split("\n")
    starts = [i for i, s in enumerate(lines) if s.startswith("Properties")]
    i = starts[int(rng.integers(len(tracks)))]
    return "\n".join(lines[: i + 2] + lines[i: i + 2] + lines[i + 2:]).encode()


SEMANTIC: list[tuple[str, str, Callable]] = [
    ("negative frames", "invalid", lambda r, t: _shift_track(r, t, 0, 0, -(10**5))),
    ("frame 1e12", "invalid", lambda r, t: _shift_track(r, t, 0, 0, 10**12)),
    ("frame above max", "invalid",
     lambda r, t: _set_point(r, t, 2, MAX_FRAME + 1 + int(r.integers(10**6)))),
    ("x = 1e9 px", "invalid", lambda r, t: _set_point(r, t, 0, 10**9)),
    ("y = -1e9 px", "invalid", lambda r, t: _set_point(r, t, 1, -(10**9))),
    ("track off the image", "invalid", lambda r, t: _shift_track(r, t, 2000, 0)),
    ("track above the image", "invalid", lambda r, t: _shift_track(r, t, 0, -1000)),
    ("x just outside margin", "invalid", lambda r, t: _set_point(r, t, 0, IMAGE_W + MARGIN_PX + 1)),
    ("x inside margin", "valid", lambda r, t: _set_point(r, t, 0, IMAGE_W + MARGIN_PX - 1)),
    ("nan token", "invalid", lambda r, t: _replace_token(r, t, "nan")),
    ("inf token", "invalid", lambda r, t: _replace_token(r, t, "inf")),
    ("junk token", "invalid", lambda r, t: _replace_token(r, t, "x1")),
    ("underscore number", "invalid", lambda r, t: _replace_token(r, t, "1_0")),
    ("non-integer frame", "invalid", lambda r, t: _set_point(r, t, 2, 1234.5)),
    ("decreasing frames", "invalid", _swap_points),
    ("byte-order mark", "valid", lambda r, t: b"\xef\xbb\xbf" + render(t).encode()),
    ("CRLF line ends", "valid", lambda r, t: render(t).replace("\n", "\r\n").encode()),
    ("tabs for spaces", "valid", lambda r, t: render(t).replace(" ", "\t").encode()),
    ("no final newline", "valid", lambda r, t: render(t).rstrip("\n").encode()),
    ("missing header", "invalid", lambda r, t: render(t).split("\n", 1)[1].encode()),
    ("wrong header count", "invalid",
     lambda r, t: render(t, len(t) + 1 + int(r.integers(5))).encode()),
    ("missing TRACK line", "invalid", lambda r, t: _drop_line(r, t, "TRACK")),
    ("duplicate record", "invalid", _dup_record),
    ("empty file", "invalid", lambda r, t: b""),
    ("blank lines only", "invalid", lambda r, t: b"\n \n\t\n"),
    ("binary garbage", "invalid", lambda r, t: r.integers(0, 256, 2000, dtype=np.uint8).tobytes()),
]


# --- blind byte-level corruptions ------------------------------------------------------------


def _flip(rng, data):
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        i = int(rng.integers(len(b)))
        b[i] ^= 1 << int(rng.integers(8))
    return bytes(b)


def _insert(rng, data):
    i = int(rng.integers(len(data)))
    junk = rng.choice(list(b"0123456789-+.eE[];, \n\tnaifx\xff\x00"), int(rng.integers(1, 6)))
    return data[:i] + bytes(junk.tolist()) + data[i:]


def _delete(rng, data):
    i = int(rng.integers(len(data)))
    return data[:i] + data[i + int(rng.integers(1, 20)):]


def _truncate(rng, data):
    return data[: int(rng.integers(len(data)))]


BLIND: list[tuple[str, Callable]] = [
    ("bit flips", _flip), ("byte insertion", _insert), ("byte deletion", _delete),
    ("truncation", _truncate),
]


def variants(seed: int, n: int):
    """``n`` variants ``(name, verdict, bytes)``; verdict "valid", "invalid" or "unknown"."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        tracks = base_records(rng)
        if i % 2 == 0:
            name, verdict, fn = SEMANTIC[(i // 2) % len(SEMANTIC)]
            yield name, verdict, fn(rng, tracks)
        else:
            name, fn = BLIND[(i // 2) % len(BLIND)]
            yield name, "unknown", fn(rng, render(tracks).encode())


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang()


def _nonsense(parsed) -> str | None:
    """Why an accepted parse keeps values outside the domain (None when it does not)."""
    for tr in parsed.tracks:
        f, px = np.asarray(tr.frames), np.asarray(tr.px)
        if f.dtype.kind not in "iu" or len(f) == 0:
            return f"{tr.name}: frames {f.dtype} / empty"
        if f.min() < 0 or f.max() > MAX_FRAME or np.any(np.diff(f) < 0):
            return f"{tr.name}: frames out of range or decreasing"
        if not np.all(np.isfinite(px)):
            return f"{tr.name}: non-finite coordinates"
        lo, hi = -MARGIN_PX, np.array([IMAGE_W + MARGIN_PX, IMAGE_H + MARGIN_PX])
        if px.min() < lo or np.any(px.max(axis=0) > hi):
            return f"{tr.name}: coordinates off the image"
    return None


def classify(path: Path, verdict: str, parse_day: Callable, process_day: Callable | None,
             error_type: type) -> tuple[bool, str]:
    """Run strict and lenient parses of ``path``; (good, what happened)."""
    line_re = re.compile(rf"^{re.escape(str(path))}:(\d+): \S")
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(TIME_LIMIT_S)
    try:
        try:
            strict = parse_day(path)
        except error_type as exc:
            if not line_re.match(str(exc)):
                return False, f"error without file:line: {exc}"
            if verdict == "valid":
                return False, f"valid file rejected: {exc}"
            strict = None
        if strict is not None:
            if verdict == "invalid":
                return False, "invalid file accepted in strict mode"
            why = _nonsense(strict)
            if why:
                return False, f"accepted nonsense (strict): {why}"
        try:
            lenient = parse_day(path, lenient=True)
        except error_type as exc:
            return bool(line_re.match(str(exc))), f"lenient file-level error: {exc}"
        why = _nonsense(lenient)
        if why:
            return False, f"accepted nonsense (lenient): {why}"
        if process_day is not None:
            process_day(path, lenient=True)
        return True, "ok"
    except _Hang:
        return False, f"hang (> {TIME_LIMIT_S} s)"
    except Exception as exc:  # a traceback: exactly what must not happen
        return False, f"traceback: {type(exc).__name__}: {exc}"
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def run_fuzz(tmp: Path, seed: int, n: int, parse_day, process_day, error_type):
    """Counts ``{"tried", "good", "bad"}`` and the bad cases ``[(name, what)]``."""
    counts: Counter = Counter()
    bad = []
    for i, (name, verdict, data) in enumerate(variants(seed, n)):
        path = tmp / f"tracks.F{i:04d}.txt"
        path.write_bytes(data)
        good, what = classify(path, verdict, parse_day, process_day, error_type)
        counts["tried"] += 1
        counts["good" if good else "bad"] += 1
        if not good:
            bad.append((name, what))
        path.unlink()
    return counts, bad
