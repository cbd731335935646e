"""Shared CLI plumbing: errors, JSON output, common flags, argument checks.

Tables and CSV files are the library's (:mod:`crowdnav_mif.io`); ``markdown_table`` is
re-exported here for the command modules.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterable
from typing import Any

from crowdnav_mif.engine import ENGINES
from crowdnav_mif.io import markdown_table  # noqa: F401  (re-exported for the commands)


class CLIError(Exception):
    """An error to print as one line on stderr with a non-zero exit (no traceback)."""


def check_number(flag: str, value: float | None, low: float | None = None,
                 high: float | None = None, low_ok: bool = True) -> None:
    """Raise :class:`CLIError` unless ``value`` (None: not given) lies in [low, high].

    With ``low_ok=False`` the bound is exclusive (``> low``). The message names the flag:
    ``--episodes must be >= 1, got 0``.
    """
    if value is None:
        return
    if value != value or value in (float("inf"), float("-inf")):
        raise CLIError(f"{flag} must be a finite number, got {value}")
    if low is not None and (value < low or (not low_ok and value == low)):
        raise CLIError(f"{flag} must be {'>=' if low_ok else '>'} {low}, got {value}")
    if high is not None and value > high:
        raise CLIError(f"{flag} must be <= {high}, got {value}")


def check_names(flag: str, names: Iterable[str], known: Iterable[str]) -> None:
    """Raise :class:`CLIError` naming the first unknown name and the known ones."""
    known = list(known)
    for n in names:
        if n not in known:
            raise CLIError(f"{flag}: unknown name '{n}' (known: {', '.join(known)})")


def json_object(flag: str, text: str) -> dict[str, Any]:
    """The JSON object a flag was given; a one-line ``CLIError`` naming ``flag`` otherwise."""
    import json

    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise CLIError(f"{flag} is not JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise CLIError(f"{flag} must be a JSON object, got {text!r}")
    return value


def env_predictor_names() -> list[str]:
    """Predictor names the env's ``observation.predictor`` accepts."""
    from crowdnav_mif.predictors.base import env_predictor_names as names

    return names()


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """``--json``: print one JSON document on stdout instead of tables."""
    parser.add_argument("--json", action="store_true", help="print one JSON document on stdout")


def add_data_flag(parser: argparse.ArgumentParser) -> None:
    """``--data DIR``: the Edinburgh data directory (else $CROWDNAV_MIF_DATA, else default)."""
    parser.add_argument(
        "--data", default=None, metavar="DIR",
        help="Edinburgh data directory (default: $CROWDNAV_MIF_DATA, then ~/.local/share/...)",
    )


def add_engine_flags(parser: argparse.ArgumentParser) -> None:
    """``--engine local|ray`` and ``--ray-address ADDR`` (see :mod:`crowdnav_mif.engine`)."""
    parser.add_argument("--engine", default="local", choices=ENGINES,
                        help="local: a process pool here (default); ray: Ray tasks (the "
                        "optional extra crowdnav-mif[ray])")
    parser.add_argument("--ray-address", default=None, metavar="ADDR",
                        help="join this Ray cluster (auto, HOST:6379); default: start a local "
                        "Ray of --workers CPUs")


def engine_of(args: argparse.Namespace) -> Any:
    """The :class:`crowdnav_mif.engine.Engine` of the flags, checked (Ray importable)."""
    from crowdnav_mif.engine import Engine, EngineError

    try:
        return Engine(args.engine, args.ray_address).check()
    except EngineError as exc:
        raise CLIError(str(exc)) from None


def emit_json(doc: Any) -> None:
    """Write ``doc`` as one JSON document to stdout."""
    json.dump(doc, sys.stdout, indent=2, default=_json_default)
    sys.stdout.write("\n")


def _json_default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)


class ModeHelp(argparse.Action):
    """``-h/--help`` that, after a mode flag (``benchmark --train --help``), shows that mode.

    ``modes`` maps a store-true flag's dest to (description of the mode, dests of the flags
    that do not apply in it); without such a flag before ``--help`` the whole help prints.
    """

    def __init__(self, option_strings: list[str], modes: dict[str, tuple[str, Iterable[str]]],
                 dest: str = argparse.SUPPRESS, default: Any = argparse.SUPPRESS,
                 help: str | None = None) -> None:  # noqa: A002  (argparse's keyword)
        super().__init__(option_strings, dest, default=default, nargs=0, help=help)
        self.modes = modes

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        """Print the help of the mode given before ``--help`` (else all of it) and exit."""
        for flag, (description, hidden) in self.modes.items():
            if getattr(namespace, flag, False):
                hide = set(hidden)
                for action in parser._actions:
                    if action.dest in hide:
                        action.help = argparse.SUPPRESS
                parser.description = description
                break
        parser.print_help()
        parser.exit()
