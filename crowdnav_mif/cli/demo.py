"""``crowdnav-mif demo``: the quickstart's main job on the embedded default.

1. The forum crowd: the real Edinburgh days when a data directory is configured
   (``--data`` / ``$CROWDNAV_MIF_DATA``), else the seeded synthetic forum crowd; prints the
   data summary table and writes ``trajectories.png``.
2. An environment episode (the shipped PPO policy with the richest predictor: MIF-WLSTM,
   else MIF-ILM, else CV; the straight-to-goal baseline when none is shipped) written as
   ``episode.gif``.
3. A small comparison of the shipped policies and the baselines on the same held-out
   episodes (no training).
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


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    p = subparsers.add_parser(
        "demo", help="data summary + plot, an episode GIF, shipped-policy comparison",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_data_flag(p)
    add_json_flag(p)
    p.add_argument("--out", default="demo_out", help="output folder (default: demo_out)")
    p.add_argument("--episodes", type=int, default=10,
                   help="held-out episodes per policy in the comparison (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic crowd / episode")
    p.add_argument("--skip-comparison", action="store_true", help="only data + one episode")
    p.set_defaults(func=run)


def _say(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns the exit code."""
    check_number("--episodes", args.episodes, 1)
    check_number("--seed", args.seed, 0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quiet = bool(args.json)
    doc: dict[str, Any] = {"out": str(out)}
    doc["data"] = _data_step(args, out, quiet)
    doc["episode"] = _episode_step(args, out, quiet)
    if not args.skip_comparison:
        doc["comparison"] = _comparison_step(args, out, quiet)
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


def _episode_step(args: argparse.Namespace, out: Path, quiet: bool) -> dict[str, Any]:
    from agents.demo import record_gif, shipped_policies

    _say("\n== 2. one episode", quiet)
    # PPO with the richest shipped predictor: MIF-WLSTM, else MIF-ILM, else CV
    shipped = shipped_policies()
    policies = [p for key in ("mif_wlstm", "mif_ilm", "cv") for p in shipped if key in p.stem]
    if policies:
        info = record_gif(policies[0], out / "episode.gif", seed=args.seed)
        info["policy"] = str(policies[0])
    else:  # no shipped policy: the straight-to-goal baseline
        from agents.rollout import policy_setup, record_episode

        _, rec = record_episode(out / "episode.gif", policy_setup(
            "straight", {"observation": {"predictor": "cv"}}), seed=args.seed)
        end = rec["info"]
        info = {"gif": rec["out"], "frames": rec["frames"], "policy": "straight",
                "success": bool(end.get("success")), "collision": bool(end.get("collision"))}
    _say(f"wrote {info.get('gif', out / 'episode.gif')} — policy {info['policy']}, "
         f"success={info.get('success')}, collision={info.get('collision')}", quiet)
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in info.items()}


def _comparison_step(args: argparse.Namespace, out: Path, quiet: bool) -> dict[str, Any]:
    from agents.demo import run_demo

    _say("\n== 3. shipped policies vs baselines (same held-out episodes, no training)", quiet)
    res = run_demo(out, episodes=args.episodes, gif=False)
    _say(res["table"], quiet)
    if not res["policies"]:
        print("note: no shipped PPO policies found in agents/policies/", file=sys.stderr)
    return {"table": res["table"], "policies": res["policies"]}
