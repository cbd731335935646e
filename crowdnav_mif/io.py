"""Small I/O helpers: atomic writes, stable hashing, markdown tables and CSV files."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Iterator[IO[Any]]:
    """Write to a temp file beside ``path`` and rename it into place only on success.

    An exception (or Ctrl-C) inside the block removes the temp file: no half-written outputs.
    An ``OSError`` (a full disk, a file over ``ulimit -f``) is raised again naming ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except OSError as exc:  # disk full, file too large (ulimit -f), ...: name the file
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise OSError(exc.errno, f"cannot write {path}: {exc.strerror or exc}") from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def stable_hash(*parts: Any) -> str:
    """Hex SHA-256 of JSON-serialisable parts (dict keys sorted), for cache keys."""
    h = hashlib.sha256()
    for part in parts:
        h.update(json.dumps(part, sort_keys=True, default=str).encode())
        h.update(b"\0")
    return h.hexdigest()


def file_digest(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def git_revision(root: str | os.PathLike[str] | None = None, short: int | None = None) -> str:
    """HEAD's commit of the checkout at ``root`` (default: this source tree).

    Returns ``<sha>`` (``short`` hex digits if given), ``<sha>-dirty`` with uncommitted
    changes to tracked files, or ``"unknown"`` outside a git checkout.
    """
    import subprocess

    where = str(root or Path(__file__).resolve().parents[1])
    args = ["rev-parse", f"--short={short}" if short else "--verify", "HEAD"]
    try:
        sha = subprocess.run(
            ["git", "-C", where, *args], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", where, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{sha}-dirty" if dirty else sha


def markdown_table(rows: list[dict[str, Any]], floatfmt: str = ".3f") -> str:
    """Render a list of dicts (same keys) as a GitHub markdown table."""
    if not rows:
        return "(no rows)"
    keys = list(rows[0])

    def fmt(v: Any) -> str:
        return format(v, floatfmt) if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(keys) + " |", "|" + "|".join("---" for _ in keys) + "|"]
    lines += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    return "\n".join(lines)


def write_csv(path: str | os.PathLike[str], rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write dicts as a CSV file (columns: every key, in order of first appearance).

    Written atomically (temp file + ``os.replace``); no rows give an empty file. A path
    ending in ``.gz`` is written gzip-compressed, reproducibly (no name or time in the gzip
    header), as the per-episode records under ``results/`` are stored. Returns the path.
    """
    import csv
    import gzip
    import io

    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO(newline="")
    if keys:
        w = csv.DictWriter(buf, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    data = buf.getvalue().encode("utf-8")
    if str(path).endswith(".gz"):
        data = gzip.compress(data, compresslevel=9, mtime=0)
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return Path(path)


def open_text(path: str | os.PathLike[str]) -> IO[str]:
    """Open a text file for reading, gzip-decompressed when its name ends in ``.gz``."""
    import gzip

    if str(path).endswith(".gz"):
        return gzip.open(path, "rt", encoding="utf-8", newline="")
    return open(path, encoding="utf-8", newline="")


def read_csv(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The rows of a CSV file (``.csv`` or ``.csv.gz``) as dicts of strings."""
    import csv

    with open_text(path) as fh:
        return list(csv.DictReader(fh))
