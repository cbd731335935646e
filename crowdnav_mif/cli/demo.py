"""crowdnav-mif demo: the quickstart's main job on the embedded default.

1. The forum crowd: the real Edinburgh days when a data directory is configured
   (--data / $CROWDNAV_MIF_DATA), else the seeded synthetic forum crowd; prints the
   data summary table and writes trajectories.png.
2. A small comparison of the shipped PPO policies (each at the density it was trained for;
   skipped without the real data they were trained on), the baselines and the mpc
   planner with CV forecasts on the same held-out episodes (no training).
3. A GIF of one of those episodes, chosen by the rule it prints: the first row present of
   PPO + mif-wlstm, PPO residual + mif-wlstm, mpc + cv (so mpc + cv without the real
   data), on the first episode seed on which it reaches the goal.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from crowdnav_mif.cli.common import (
    add_data_flag,
    add_json_flag,
    check_number,
    emit_json,
    markdown_table,
)
from crowdnav_mif.cli.trust import add_trust_flag


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    p = subparsers.add_parser(
        "demo", help="data summary + plot, an episode GIF, shipped-policy comparison",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_data_flag(p)
    add_json_flag(p)
    add_trust_flag(p)
    p.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    p.add_argument("--episodes", type=int, default=10,
                   help="held-out episodes per policy in the comparison (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic crowd / episode")
    p.add_argument("--skip-comparison", action="store_true",
                   help="only the data and the mpc + cv row with its GIF")
    p.set_defaults(func=run)


def _say(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns the exit code."""
    check_number("--episodes", args.episodes, 1)
    check_number("--seed", args.seed, 0)
    if args.data:  # the env (and the pool's workers) read the data directory from here
        import os

        from crowdnav_mif.paths import DATA_ENV

        os.environ[DATA_ENV] = str(Path(args.data).resolve())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quiet = bool(args.json)
    doc: dict[str, Any] = {"out": str(out)}
    doc["data"] = _data_step(args, out, quiet)
    doc["comparison"] = _comparison_step(args, out, quiet)
    doc["episode"] = doc["comparison"]["gif"]
    if quiet:
        emit_json(doc)
    return 0


def _data_step(args: argparse.Namespace, out: Path, quiet: bool) -> dict[str, Any]:
    from crowdnav_mif import paths
    from crowdnav_mif.cli.data import summary_rows
    from crowdnav_mif.data import load_forum
    from crowdnav_mif.data.plot import plot_dataset

    t0 = time.perf_counter()
    real = paths.data_requested(args.data) or paths.data_configured(args.data)
    _say("== 1. forum crowd: " + (f"real Edinburgh days from {paths.resolve_data_dir(args.data)}"
         if real else "synthetic forum crowd (no data directory configured)"), quiet)
    ds = load_forum(args.data, seed=args.seed)
    rows = summary_rows(ds)
    _say(markdown_table(rows, floatfmt=".1f"), quiet)
    png = plot_dataset(ds, out / "trajectories.png", seed=args.seed)
    _say(f"wrote {png} ({len(ds.tracks)} tracks) in {time.perf_counter() - t0:.1f} s", quiet)
    return {"source": ds.source, "rows": rows, "plot": str(png)}


def _comparison_step(args: argparse.Namespace, out: Path, quiet: bool) -> dict[str, Any]:
    from crowdnav_mif.agents.demo import run_demo

    if args.skip_comparison:
        _say("\n== 2. the mpc planner with CV forecasts on held-out episodes", quiet)
        res = run_demo(out, episodes=args.episodes, baselines=(), policy_dir=None)
    else:
        _say("\n== 2. shipped policies (at their training density) vs baselines and the mpc "
             "planner (same held-out episodes, no training)", quiet)
        res = run_demo(out, episodes=args.episodes)
    _say(res["table"], quiet)
    for n in res["notes"]:
        print(f"note: {n}", file=sys.stderr)
    g = res["gif"]
    if g is not None:
        _say(f"\n== 3. one of those episodes\nwrote {g['gif']} ({g['frames']} frames): "
             f"{g['rule']}", quiet)
    return {"table": res["table"], "policies": res["policies"], "gif": g,
            "notes": res["notes"]}
