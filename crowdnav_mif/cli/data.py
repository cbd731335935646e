"""``crowdnav-mif data info | plot | download``: the data pipeline from the command line."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from crowdnav_mif.cli.common import (
    CLIError,
    add_data_flag,
    add_json_flag,
    emit_json,
    markdown_table,
)

#: Drop reasons always shown as columns of the info table (others appear when present).
BASE_REASONS = ("short_duration", "short_path", "teleport", "stationary", "long_gap")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``data`` command and its subcommands."""
    p = subparsers.add_parser(
        "data",
        help="Edinburgh Forum data: info, plot, download",
        description="Inspect, plot and download the Edinburgh Forum data.",
    )
    sub = p.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda args: _usage(p))

    info = sub.add_parser(
        "info", help="per-day table: raw, kept, dropped by reason, %% in region",
        description="Load every day of the data directory (or --days, or the synthetic day) "
        "through the pipeline and print one row per day: trajectories read, kept, dropped "
        "by each cleaning rule, the share of end points inside a goal region and the "
        "labelled count, with a total row.",
    )
    _add_source_flags(info)
    add_json_flag(info)
    info.add_argument(
        "--lenient",
        action="store_true",
        help="skip malformed trajectories (counted) instead of failing",
    )
    info.add_argument("--no-cache", action="store_true", help="ignore the processed-data cache")
    info.set_defaults(func=cmd_info)

    plot = sub.add_parser(
        "plot", help="PNG of tracks and the 34 goal regions",
        description="Draw a seeded sample of the cleaned tracks (--max-tracks of them as "
        "lines, every end point as a dot) over the forum floor and its 34 goal regions, "
        "into one PNG.",
    )
    _add_source_flags(plot)
    plot.add_argument("--out", required=True, metavar="FILE.png", help="output PNG")
    plot.add_argument(
        "--max-tracks",
        type=int,
        default=1500,
        help="tracks drawn as lines (seeded sample; all end points are drawn)",
    )
    plot.add_argument("--dpi", type=int, default=120, help="resolution [dots per inch]")
    plot.set_defaults(func=cmd_plot)

    dl = sub.add_parser(
        "download", help="download day zips from the dataset's page",
        description="Download the zips of the given days from the dataset's page (or "
        "--url-template) and unpack their tracks.DDMon.txt files into the data directory; "
        "days already there are skipped unless --force.",
    )
    add_data_flag(dl)
    add_json_flag(dl)
    dl.add_argument(
        "--days",
        required=True,
        metavar="DAYS",
        help="comma-separated DDMon labels, e.g. 01Jul,24Aug",
    )
    dl.add_argument(
        "--url-template",
        default=None,
        metavar="URL",
        help="zip URL with {mon} {dd} {day} fields (default: $CROWDNAV_MIF_DATA_URL, "
        "then the official page)",
    )
    dl.add_argument("--force", action="store_true", help="download days already present")
    dl.add_argument("--timeout", type=float, default=60.0, help="socket timeout [s]")
    dl.set_defaults(func=cmd_download)


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


def _add_source_flags(p: argparse.ArgumentParser) -> None:
    add_data_flag(p)
    p.add_argument(
        "--days",
        default=None,
        metavar="DAYS",
        help="comma-separated day labels (default: all in the data directory)",
    )
    p.add_argument(
        "--synthetic",
        action="store_true",
        help="use the synthetic default day instead of real data",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic day / plot sample")


def _load(args: argparse.Namespace) -> Any:
    """The dataset the flags ask for; a clear error when no real data is there."""
    from crowdnav_mif import paths

    if args.synthetic:
        from crowdnav_mif.data.synthetic import generate_day

        return generate_day(seed=args.seed)
    root = paths.resolve_data_dir(args.data)
    if not (root.exists() and not root.is_dir() or paths.data_configured(args.data)):
        raise CLIError(
            f"no Edinburgh track files (tracks.DDMon.txt) in {root}. "
            f"{paths.HOW_TO_GET_DATA} Or pass --synthetic."
        )
    from crowdnav_mif.data import load_dataset

    return load_dataset(
        args.data,
        days=args.days,
        use_cache=not getattr(args, "no_cache", False),
        lenient=getattr(args, "lenient", False),
    )


def summary_rows(dataset: Any) -> list[dict[str, Any]]:
    """One row per day plus a total row: raw, kept, dropped by reason, % in region, labelled."""
    from crowdnav_mif.data.types import DayReport

    reports = list(dataset.reports)
    if not reports:  # e.g. a synthetic dataset: nothing was cleaned
        for day in dataset.days:
            tr = dataset.by_day(day)
            reports.append(
                DayReport(day=day, raw=len(tr), kept=len(tr), labelled=sum(t.labelled for t in tr))
            )
    extra = sorted({k for r in reports for k in r.dropped} - set(BASE_REASONS))
    reasons = list(BASE_REASONS) + extra
    total = DayReport(day="total")
    rows = []
    for r in [*reports, total]:
        if r is not total:
            total.raw, total.kept, total.labelled = (
                total.raw + r.raw,
                total.kept + r.kept,
                total.labelled + r.labelled,
            )
            for k, n in r.dropped.items():
                total.drop(k, n)
        row: dict[str, Any] = {"day": r.day, "raw": r.raw, "kept": r.kept}
        row.update({k: r.dropped.get(k, 0) for k in reasons})
        row["in_region_%"] = round(r.pct_in_region, 1)
        row["labelled"] = r.labelled
        rows.append(row)
    return rows


def cmd_info(args: argparse.Namespace) -> int:
    """``data info``: the per-day cleaning table."""
    ds = _load(args)
    rows = summary_rows(ds)
    warnings = [w for r in ds.reports for w in getattr(r, "warnings", [])]
    if args.json:
        emit_json(
            {
                "source": ds.source,
                "dt": ds.dt,
                "days": rows[:-1],
                "total": rows[-1],
                "warnings": warnings,
            }
        )
        return 0
    print(markdown_table(rows, floatfmt=".1f"))
    tot = rows[-1]
    print(
        f"\n{tot['labelled']} labelled trajectories (end inside one of the 34 goal regions) "
        f"of {tot['kept']} kept, {tot['raw']} raw; dt = {ds.dt} s; source: {ds.source}"
    )
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """``data plot``: write the dataset figure."""
    from crowdnav_mif.data.plot import plot_dataset

    ds = _load(args)
    if not ds.tracks:
        raise CLIError("no tracks to plot")
    path = plot_dataset(ds, args.out, max_tracks=args.max_tracks, seed=args.seed, dpi=args.dpi)
    print(f"wrote {path} ({len(ds.tracks)} tracks, {len(ds.days)} day(s))")
    return 0


def cmd_download(args: argparse.Namespace) -> int:
    """``data download``: fetch day zips into the data directory."""
    from crowdnav_mif import paths
    from crowdnav_mif.data.download import download_days

    root = paths.resolve_data_dir(args.data)
    bar = _ProgressBar(enabled=not args.json and sys.stderr.isatty())
    try:
        status = download_days(
            args.days,
            root,
            template=args.url_template,
            force=args.force,
            timeout=args.timeout,
            progress=bar.update,
        )
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    finally:
        bar.close()
    if args.json:
        emit_json({"data_dir": str(root), "days": status})
    else:
        for day, what in status.items():
            print(f"{day}: {what} -> {root / f'tracks.{day}.txt'}")
    return 0


class _ProgressBar:
    """A tqdm bar per day on stderr (only on a terminal)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled, self.day, self.bar = enabled, None, None

    def update(self, day: str, got: int, total: int) -> None:
        if not self.enabled:
            return
        if day != self.day:
            self.close()
            from tqdm import tqdm

            self.day = day
            self.bar = tqdm(
                total=total if total > 0 else None,
                unit="B",
                unit_scale=True,
                desc=day,
                file=sys.stderr,
                leave=False,
            )
        self.bar.update(got - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.day, self.bar = None, None
