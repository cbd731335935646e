"""``crowdnav-mif cache build | info | clear``: the env's on-disk forecast caches.

Thin layer over :mod:`envs.cache_jobs` and :mod:`envs.cache_store`; envs (and torch, for
learned predictors) are imported inside the handlers so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from crowdnav_mif.cli.common import (
    CLIError,
    add_data_flag,
    add_engine_flags,
    add_json_flag,
    emit_json,
    engine_of,
    json_object,
    markdown_table,
)

SPLITS = ("train", "test", "all")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``cache`` command with its build, info and clear actions."""
    p = sub.add_parser(
        "cache", help="build, list or clear the env's forecast caches",
        description="The env's forecast caches (one folder per predictor, day, split and "
        "spec under $CROWDNAV_MIF_CACHE/forecasts, verified on load).",
    )
    acts = p.add_subparsers(dest="action", metavar="ACTION")
    _register_build(acts)
    info = acts.add_parser(
        "info", help="list the caches (predictor, day, split, size)",
        description="One row per forecast cache under $CROWDNAV_MIF_CACHE/forecasts: "
        "predictor, key, day, split, tracks, rows, size, build time and status; --verify "
        "also hashes every file and checks it against the SHA-256 digests and shapes in its "
        "metadata.",
    )
    info.add_argument("--verify", action="store_true", help="hash and check every cache")
    add_json_flag(info)
    info.set_defaults(func=_info)
    clear = acts.add_parser(
        "clear", help="remove caches (all, or by predictor and day)",
        description="Remove forecast caches: all of them, or only those of --predictor "
        "and/or --days. The next env reset on such a day builds its cache again.",
    )
    clear.add_argument("--predictor", default=None, help="only this predictor's caches")
    clear.add_argument("--days", nargs="+", default=None, metavar="DAY", help="only these days")
    add_json_flag(clear)
    clear.set_defaults(func=_clear)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _register_build(acts: argparse._SubParsersAction) -> None:
    b = acts.add_parser(
        "build", help="build the forecast caches of a predictor or an agent setup",
        description="Build every day's forecast cache that an env with this predictor (or "
        "agent setup) loads, busiest days first, in --workers processes, with a progress "
        "bar. Existing valid caches are kept. Only the pedestrians of the requested splits "
        "are forecast: --split test builds what a benchmark needs (a fifth of the tracks).",
    )
    b.add_argument("config", nargs="?", default=None, metavar="CONFIG",
                   help="agent setup name or YAML (its env config), e.g. ppo_mif_wlstm")
    b.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE",
                   help="dotted override of the agent config, e.g. --set env.frame_skip=2")
    b.add_argument("--predictor", default=None,
                   help="predictor name, e.g. mif-wlstm (default: the setup's)")
    b.add_argument("--predictor-config", default=None, metavar="JSON",
                   help='predictor config overrides as JSON, e.g. \'{"goal_slots": 1}\'')
    b.add_argument("--days", nargs="+", default=None, metavar="DAY",
                   help="day labels, e.g. 12Sep 06Sep (default: every day of the data)")
    b.add_argument("--split", nargs="+", default=["train", "test"], choices=SPLITS,
                   help="splits whose pedestrians are forecast (default: train test)")
    b.add_argument("--workers", type=int, default=2,
                   help="processes (or CPUs of a local Ray), one day each (default 2)")
    add_engine_flags(b)
    add_data_flag(b)
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(b)
    b.set_defaults(func=_build)


def env_config_of(args: argparse.Namespace) -> dict[str, Any]:
    """The env config to build for: the setup's env, then --predictor / --predictor-config."""
    env: dict[str, Any] = {}
    if args.config is not None or args.assign:
        from crowdnav_mif.agents.config import load_agent_config

        env = dict(load_agent_config(args.config, assignments=args.assign)["env"])
    obs = dict(env.get("observation", {}))
    if args.predictor is not None:
        obs["predictor"] = args.predictor
        obs.setdefault("predictor_config", {})
    if "predictor" not in obs:
        raise CLIError("name a predictor (--predictor mif-wlstm) or an agent setup (CONFIG)")
    if args.predictor_config is not None:
        obs["predictor_config"] = json_object("--predictor-config", args.predictor_config)
    env["observation"] = obs
    if args.data is not None:
        env["data"] = args.data
    return env


def _build(args: argparse.Namespace) -> int:
    from crowdnav_mif.paths import data_configured

    if args.workers < 1:
        raise CLIError(f"--workers must be >= 1, got {args.workers}")
    engine = engine_of(args)
    env = env_config_of(args)
    if not data_configured(env.get("data")):  # asked-for means required: no synthetic fallback
        from crowdnav_mif.paths import HOW_TO_GET_DATA, resolve_data_dir

        raise CLIError(f"no Edinburgh track files in {resolve_data_dir(env.get('data'))}. "
                       f"{HOW_TO_GET_DATA}")
    from crowdnav_mif.envs.cache_jobs import plan_jobs, run_jobs

    splits = list(dict.fromkeys(args.split))
    jobs = plan_jobs(env, splits, args.days)
    t0 = time.perf_counter()
    rows = run_jobs(jobs, workers=args.workers, progress=not args.no_progress, log=_stderr,
                    engine=engine)
    wall = time.perf_counter() - t0
    obs = env["observation"]
    summary = {
        "predictor": obs["predictor"], "predictor_config": obs.get("predictor_config", {}),
        "spec": jobs[0].spec.__dict__ if jobs else None, "splits": splits,
        "workers": args.workers, "engine": engine.name, "jobs": len(rows),
        "built": sum(r["built"] for r in rows),
        "points_built": sum(r["points"] for r in rows if r["built"]),
        "wall_s": round(wall, 1), "sum_build_s": round(sum(r["seconds"] for r in rows), 1),
        "sum_cpu_s": round(sum(r["cpu_s"] for r in rows), 1),
    }
    if args.json:
        emit_json({"summary": summary, "caches": rows})
        return 0
    table = [{k: r[k] for k in ("day", "split", "tracks", "points", "built", "seconds",
                                "cpu_s", "cpu_ms_per_point")} for r in rows]
    print(markdown_table(table, ".2f"))
    print(f"\n{summary['built']} of {summary['jobs']} caches built "
          f"({summary['points_built']:,} points) in {summary['wall_s']} s wall, "
          f"{summary['sum_build_s']} s summed over {args.workers} worker(s) "
          f"({summary['sum_cpu_s']} s CPU); spec "
          f"{summary['spec']}")
    return 0


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _info(args: argparse.Namespace) -> int:
    from crowdnav_mif.envs.cache_store import forecasts_dir, list_caches

    rows = list_caches(verify_files=args.verify)
    if args.json:
        emit_json({"dir": str(forecasts_dir()), "caches": rows})
        return 0
    keys = ("predictor", "key", "day", "split", "tracks", "rows", "mb", "build_s", "status")
    print(f"{forecasts_dir()}: {len(rows)} cache(s)")
    if rows:
        print(markdown_table([{k: r.get(k, "") for k in keys} for r in rows], ".1f"))
    return 0


def _clear(args: argparse.Namespace) -> int:
    from crowdnav_mif.envs.cache_store import clear_caches, forecasts_dir

    removed = clear_caches(args.predictor, args.days)
    if args.json:
        emit_json({"dir": str(forecasts_dir()), "removed": removed})
    else:
        print(f"removed {len(removed)} entr{'y' if len(removed) == 1 else 'ies'} from "
              f"{forecasts_dir()}")
    return 0
