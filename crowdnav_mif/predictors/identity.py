"""A plug-in predictor's identity: its distribution, version and a digest of its source.

Part of every cache key that a plug-in's outputs go into (forecast caches, benchmark cells),
so that an edited plug-in never reuses stale results. Built-in predictors have no identity
here: their config and weight digests are their key.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import sys
from pathlib import Path
from typing import Any

_IDENTITY: dict[type, dict[str, Any]] = {}


def target_of(cls: type) -> str:
    """``package.module:Class`` of a class."""
    return f"{cls.__module__}:{cls.__qualname__}"


def is_builtin(cls: type) -> bool:
    """Whether ``cls`` is defined in this package."""
    return cls.__module__ == "crowdnav_mif" or cls.__module__.startswith("crowdnav_mif.")


def describe_predictor(cls: type) -> str:
    """``predictor '<name>' (module:Class)``: how messages name a predictor."""
    return f"predictor '{getattr(cls, 'name', '') or cls.__name__}' ({target_of(cls)})"


def predictor_identity(cls: type) -> dict[str, Any] | None:
    """What a plug-in is: ``{"class", "distribution", "version", "source_sha256"}``.

    None for the built-ins. For a class from outside this package: the installed
    distribution of its top-level package and its version (None for code on ``PYTHONPATH``
    without a distribution), and always a SHA-256 over the ``.py`` files of that package (or
    of its module), because an editable install keeps its version while its code changes.
    Computed once per class and process.
    """
    if is_builtin(cls):
        return None
    if cls not in _IDENTITY:
        dist, version = _distribution_of(cls.__module__)
        _IDENTITY[cls] = {"class": target_of(cls), "distribution": dist, "version": version,
                          "source_sha256": _source_digest(cls)}
    return _IDENTITY[cls]


def _distribution_of(module: str) -> tuple[str | None, str | None]:
    """(distribution name, version) that installed ``module``'s top-level package."""
    from importlib.metadata import PackageNotFoundError, packages_distributions, version

    names = packages_distributions().get(module.partition(".")[0], [])
    if not names:
        return None, None
    try:
        return names[0], version(names[0])
    except PackageNotFoundError:
        return names[0], None


def _source_files(module: str) -> list[tuple[str, Path]]:
    """(relative name, path) of the ``.py`` files of ``module``'s top-level package."""
    top_name = module.partition(".")[0]
    top = sys.modules.get(top_name) or importlib.import_module(top_name)
    roots = [Path(p) for p in getattr(top, "__path__", [])]
    if roots:
        return [(str(f.relative_to(r)), f) for r in roots for f in sorted(r.rglob("*.py"))]
    file = getattr(sys.modules.get(module), "__file__", None)
    return [(Path(file).name, Path(file))] if file else []


def _source_digest(cls: type) -> str:
    """SHA-256 of the plug-in's source files (or of the class source, e.g. in a notebook)."""
    from crowdnav_mif.predictors.base import PredictorError

    h = hashlib.sha256()
    files = [] if cls.__module__ == "__main__" else _source_files(cls.__module__)
    for rel, path in files:
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    if not files:
        try:
            h.update(inspect.getsource(cls).encode())
        except (OSError, TypeError) as exc:
            raise PredictorError(f"{describe_predictor(cls)}: cannot read its source to key "
                                 f"its caches: {exc}") from None
    return h.hexdigest()
