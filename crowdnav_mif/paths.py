"""Where things live: the data directory and the processed-data cache."""

from __future__ import annotations

import os
from pathlib import Path

DATA_ENV = "CROWDNAV_MIF_DATA"
CACHE_ENV = "CROWDNAV_MIF_CACHE"

HOW_TO_GET_DATA = (
    "Get the Edinburgh Informatics Forum tracks with "
    "`crowdnav-mif data download --days 24Aug,25Aug` (or copy tracks.DDMon.txt files there), "
    f"then set {DATA_ENV}=DIR (a command with a --data flag also takes --data DIR)."
)


class DataNotFoundError(FileNotFoundError):
    """No Edinburgh track files where the data directory points."""


def default_data_dir() -> Path:
    """Per-user default data directory (``$XDG_DATA_HOME/crowdnav-mif/edinburgh``)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "crowdnav-mif" / "edinburgh"


def resolve_data_dir(data: str | os.PathLike[str] | None = None) -> Path:
    """The data directory: ``data`` argument, then ``$CROWDNAV_MIF_DATA``, then the default."""
    if data:
        return Path(data).expanduser()
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env).expanduser()
    return default_data_dir()


def data_requested(data: str | os.PathLike[str] | None = None) -> bool:
    """Whether a data directory was asked for (``data`` or ``$CROWDNAV_MIF_DATA``).

    A directory that was asked for must hold track files: callers raise rather than fall
    back to the synthetic crowd. Only the per-user default may be silently absent.
    """
    return bool(data) or bool(os.environ.get(DATA_ENV))


def data_configured(data: str | os.PathLike[str] | None = None) -> bool:
    """Whether real track files are available (else callers fall back to the synthetic crowd)."""
    d = resolve_data_dir(data)
    return d.is_dir() and any(d.glob("tracks.*.txt"))


def cache_dir() -> Path:
    """Processed-data and forecast cache: ``$CROWDNAV_MIF_CACHE`` or ``~/.cache/crowdnav-mif``."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "crowdnav-mif"
