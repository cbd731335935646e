"""``crowdnav-mif compare``: paired statistics and why-it-loses tables of an existing run.

Thin layer over :mod:`agents.paired` and :mod:`agents.why`; they are imported in the handler
so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from crowdnav_mif.cli.common import CLIError, add_json_flag, check_number, emit_json


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command."""
    p = sub.add_parser(
        "compare", help="paired statistics of a benchmark run's rows against a reference row",
        description="Compare every row of a benchmark run with a reference row on the episodes "
        "both ran: episodes only this row / only the reference solved, McNemar's exact p and "
        "the success difference with a 95% paired bootstrap interval. EPISODES is a run's "
        "episodes.csv.gz (or an older episodes.csv), or the run's folder.",
    )
    p.add_argument("episodes", metavar="EPISODES", help="episodes.csv[.gz] or a run folder")
    p.add_argument("--reference", default="mpc + cv", metavar="ROW",
                   help="the reference row's label (default: mpc + cv)")
    p.add_argument("--density", type=int, nargs="+", default=None,
                   help="only these densities (default: every density with the reference)")
    p.add_argument("--why", nargs="?", const="", default=None, metavar="WHY_CSV",
                   help="also the why-it-loses table: the pedestrian and forecast error at "
                   "each collision and near miss (default file: why.csv.gz beside EPISODES)")
    p.add_argument("--bootstrap", type=int, default=10_000, metavar="N",
                   help="bootstrap resamples (default 10000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    add_json_flag(p)
    p.set_defaults(func=_compare)


def _episodes_file(arg: str) -> Path:
    from crowdnav_mif.agents.paired import episodes_path

    p = Path(arg)
    path = episodes_path(p) if p.is_dir() else p
    if not path.is_file():
        raise CLIError(f"no episodes table at {path}")
    return path


def _why_file(arg: str, episodes: Path) -> Path:
    from crowdnav_mif.agents.paired import episodes_path

    path = Path(arg) if arg else episodes_path(episodes.parent, "why")
    if not path.is_file():
        raise CLIError(f"no why table at {path} (benchmark runs write why.csv.gz beside "
                       "episodes.csv.gz; cells cached before the probe have none)")
    return path


def _compare(args: argparse.Namespace) -> int:
    from crowdnav_mif.agents.paired import (
        missing_reference,
        paired_by_density,
        paired_markdown_rows,
        read_table,
    )
    from crowdnav_mif.io import markdown_table

    check_number("--bootstrap", args.bootstrap, 1)
    path = _episodes_file(args.episodes)
    records = read_table(path)
    densities = sorted({int(r["density"]) for r in records})
    wanted = args.density or densities
    unknown = sorted(set(wanted) - set(densities))
    if unknown:
        raise CLIError(f"--density {unknown[0]}: not in {path} (densities: {densities})")
    if not set(wanted) - set(missing_reference(records, args.reference)):
        rows = sorted({r["policy"] for r in records})
        raise CLIError(f"--reference '{args.reference}': no such row at "
                       f"{', '.join(f'x{d}' for d in wanted)} in {path} (rows: {', '.join(rows)})")
    paired = paired_by_density(records, args.reference, args.bootstrap, args.seed, wanted)
    why = _why_rows(args, path, records, wanted) if args.why is not None else None
    if args.json:
        emit_json({"episodes": str(path), "reference": args.reference, "paired": paired,
                   **({"why": why} if why is not None else {})})
        return 0
    print(markdown_table(paired_markdown_rows(paired)))
    if why is not None:
        print("\n" + (markdown_table(why, floatfmt="g") if why else "no collisions or near misses"))
    return 0


def _why_rows(args: argparse.Namespace, episodes: Path, records: list[dict[str, str]],
              densities: list[int]) -> list[dict[str, object]]:
    from crowdnav_mif.agents.paired import read_table
    from crowdnav_mif.agents.why import why_table

    events = [e for e in read_table(_why_file(args.why, episodes))
              if int(e["density"]) in densities]
    n_eps: dict[tuple[str, int], int] = {}
    for r in records:
        key = (r["policy"], int(r["density"]))
        n_eps[key] = n_eps.get(key, 0) + 1
    return why_table(events, n_eps)
