"""The CLI's trust and overwrite rules: ``--trust-pickle``, ``--overwrite``, early checks.

- ``--trust-pickle`` (evaluate, benchmark, render-episode, demo): load policy zips the SB3
  way, running the pickles inside them (:mod:`agents.safe_load`). Only for files you made:
  a crafted zip runs any code it likes. Without it a zip that would need unpickling is
  refused. The flag holds for the one command (and the worker processes it starts, through
  ``$CROWDNAV_MIF_TRUST_PICKLE``).
- ``benchmark --out`` holding another grid's cells is refused unless ``--overwrite``.
- ``--predictor-config`` keys are checked against the predictor's config in the parent,
  before any worker starts.
"""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.cli.common import CLIError

TRUST_HELP = ("load policy zips the SB3 way, running the pickles inside them: only for files "
              "you made yourself, since a crafted zip runs any code it likes (default: "
              "pickle-free, refusing a zip that would need unpickling)")


def add_trust_flag(parser: argparse.ArgumentParser) -> None:
    """Add ``--trust-pickle``."""
    parser.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)


@contextlib.contextmanager
def trust_scope(args: argparse.Namespace) -> Iterator[None]:
    """``$CROWDNAV_MIF_TRUST_PICKLE=1`` while a command with ``--trust-pickle`` runs."""
    from crowdnav_mif.agents.safe_load import TRUST_ENV

    if not getattr(args, "trust_pickle", False):
        yield
        return
    old = os.environ.get(TRUST_ENV)
    os.environ[TRUST_ENV] = "1"
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(TRUST_ENV, None)
        else:
            os.environ[TRUST_ENV] = old


def check_predictor_config(name: str, config: Mapping[str, Any],
                           flag: str = "--predictor-config") -> None:
    """Unknown keys of a ``--predictor-config`` (or ``flag``) are an error now, not in a worker."""
    from crowdnav_mif.config import ConfigError, merge_config
    from crowdnav_mif.predictors.base import predictor_defaults

    try:
        merge_config(predictor_defaults(name), config, where=f"{flag} {name}")
    except (ConfigError, KeyError) as exc:
        raise CLIError(str(exc).strip("'\"")) from None


def check_out(out: str | Path, cells: Sequence[Mapping[str, Any]], cache: str | Path | None,
              overwrite: bool) -> None:
    """Refuse a benchmark ``--out`` whose cells/ holds cells that are not this grid's.

    Rerunning the same grid reuses its finished cells (resuming); a different grid would
    overwrite the tables of the one that is there. Only the default cache (``OUT/cells``)
    counts: a ``--cache`` given on purpose may be shared by several grids.
    """
    if overwrite or cache is not None:
        return
    from crowdnav_mif.agents.benchmark import cell_key

    folder = Path(out) / "cells"
    if not folder.is_dir():
        return
    mine = {f"{cell_key(c)}.json" for c in cells}
    other = sorted(p.name for p in folder.glob("*.json")
                   if p.name != "failed.json" and p.name not in mine)
    if other:
        raise CLIError(f"--out {out} holds another grid's results ({len(other)} cells in "
                       f"{folder} that this grid does not have, e.g. {other[0]}); choose "
                       "another --out or pass --overwrite to replace its tables")
