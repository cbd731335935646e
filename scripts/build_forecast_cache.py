"""Build the environment's on-disk forecast caches of an agent setup, one day per process.

The env builds a day's cache on first use (envs/forecast_cache.py); for a slow predictor
(MIF-WLSTM) that stalls the first training run for a long time. This script builds every
day's cache up front, the busiest days first, in ``--workers`` processes, and prints the
seconds and pedestrian-forecasts per day. The cache key is the day's data, the forecast spec
and the predictor's config and weights, so the caches are exactly those the setup's training
and benchmark runs load.

    CROWDNAV_MIF_DATA=../shared/data/edinburgh nice .venv/bin/python \
        scripts/build_forecast_cache.py ppo_mif_wlstm --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any


def build_day(env_id: str, env_config: dict[str, Any], day: str) -> dict[str, Any]:
    """Build (or find) one day's forecast cache; returns its build seconds (0 when cached)."""
    import gymnasium as gym
    import torch

    import crowdnav_mif  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    env = gym.make(env_id, config={**env_config, "days": [day]})
    t0 = time.perf_counter()
    seconds = env.unwrapped.prebuild_forecast_cache()
    env.close()
    return {"day": day, "seconds": round(seconds, 1), "wall_s": round(time.perf_counter() - t0, 1),
            "pid": os.getpid()}


def main(argv: list[str] | None = None) -> int:
    from agents.config import load_agent_config
    from crowdnav_mif.data import load_dataset

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("config", help="agent setup name or YAML path, e.g. ppo_mif_wlstm")
    p.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--days", nargs="*", default=None, help="day labels (default: all found)")
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args(argv)
    cfg = load_agent_config(args.config, assignments=args.assign)
    env_config = dict(cfg["env"])
    ds = load_dataset()
    points: dict[str, int] = {}
    for t in ds.tracks:
        points[t.day] = points.get(t.day, 0) + t.n
    days = args.days or sorted(points, key=lambda d: -points[d])
    unknown = [d for d in days if d not in points]
    if unknown:
        raise SystemExit(f"--days: no day '{unknown[0]}' in the data (found {sorted(points)})")
    t0 = time.perf_counter()
    rows = []
    with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
        futs = [pool.submit(build_day, cfg["env_id"], env_config, d) for d in days]
        for f in futs:
            r = f.result()
            r["points"] = points[r["day"]]
            r["ms_per_point"] = round(1e3 * r["seconds"] / max(r["points"], 1), 3)
            rows.append(r)
            print(json.dumps(r), flush=True)
    total = time.perf_counter() - t0
    cpu = sum(r["seconds"] for r in rows)
    print(json.dumps({"days": len(rows), "wall_s": round(total, 1), "sum_build_s": round(cpu, 1),
                      "points": sum(r["points"] for r in rows), "workers": args.workers,
                      "predictor": env_config.get("observation", {})}), flush=True)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sys.exit(main())
