"""The same benchmark grid on both engines: wall times and whether the records are identical.

    export CROWDNAV_MIF_DATA=/work/shared/data/edinburgh
    nice -n 10 .venv/bin/python scripts/bench/bench_engines.py --out /tmp/engines

Runs ``crowdnav-mif cache build`` (cv forecasts of the test split) and then
``crowdnav-mif benchmark`` (PPO none/cv shipped policies and the mpc planner on none/cv
forecasts, 20 episodes at x3) once per engine, each into its own output folder, each as its
own process (so the Ray figure includes starting and stopping the local Ray), and compares
the per-episode records cell by cell. Prints one JSON document (the figures of docs/agents.md,
"Grids on Ray").
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
GRID = ["--models", str(REPO / "agents/policies/ppo_none-d3.zip"),
        str(REPO / "agents/policies/ppo_cv-d3.zip"), "--baselines", "--planners", "none", "cv",
        "--densities", "3", "--trajectories", "0"]


def timed(cmd: list[str], env: dict[str, str]) -> dict[str, float | str]:
    """Run ``cmd``; its wall time and the 1-min load average before and after."""
    load0, t0 = os.getloadavg()[0], time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return {"wall_s": round(time.perf_counter() - t0, 1), "load_before": round(load0, 2),
            "load_after": round(os.getloadavg()[0], 2), "command": " ".join(cmd[2:])}


def records(out: Path) -> dict[str, str]:
    """Each cell's records (JSON text, NaN kept) by cell key."""
    return {p.stem: json.dumps(json.loads(p.read_text())["records"], sort_keys=True)
            for p in sorted((out / "cells").glob("*.json"))}


def _caches(root: Path) -> list[str]:
    return sorted(p.name for p in root.glob("forecasts/*") if not p.name.startswith("."))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="scratch folder (caches and outputs)")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    out = Path(args.out)
    env = {**os.environ, "CROWDNAV_MIF_CACHE": str(out / "cache")}
    cli = [sys.executable, "-m", "crowdnav_mif"]
    doc: dict[str, object] = {"cpus": os.cpu_count(), "episodes": args.episodes,
                              "workers": args.workers}
    for engine in ("ray", "local"):  # caches: ray first into a fresh folder, then local
        env_e = {**env, "CROWDNAV_MIF_CACHE": str(out / f"cache-{engine}")}
        doc[f"cache_build_{engine}"] = timed([*cli, "cache", "build", "--predictor", "cv",
                                              "--split", "test", "--workers",
                                              str(args.workers), "--engine", engine,
                                              "--no-progress"], env_e)
    env["CROWDNAV_MIF_CACHE"] = str(out / "cache-local")
    doc["caches_before"] = _caches(out / "cache-local")
    for engine in ("local", "ray"):
        doc[f"benchmark_{engine}"] = timed([*cli, "benchmark", *GRID, "--episodes",
                                            str(args.episodes), "--workers", str(args.workers),
                                            "--engine", engine, "--out", str(out / engine),
                                            "--json"], env)
    doc["caches_after"] = _caches(out / "cache-local")  # none built inside the cells
    a, b = records(out / "local"), records(out / "ray")
    doc["cells"] = len(a)
    doc["same_cell_keys"] = sorted(a) == sorted(b)
    doc["records_identical"] = a == b
    json.dump(doc, sys.stdout, indent=2)
    print()
    return 0 if a == b else 1


if __name__ == "__main__":
    sys.exit(main())
