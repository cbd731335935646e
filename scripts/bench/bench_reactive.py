"""Reactive replay against replay: env speed, how often pedestrians yield, collision rates.

Usage::

    nice -n 10 .venv/bin/python scripts/bench/bench_reactive.py speed --days 06Sep
    nice -n 10 .venv/bin/python scripts/bench/bench_reactive.py yield --episodes 100 --density 3

``speed`` steps one env per setting ``pedestrians:predictor:density[:forecast_mode]`` under
uniform random actions or the straight-to-goal robot (resets included; forecast caches built
before timing, as in ``scripts/bench/bench_env.py``). ``yield`` runs the straight-to-goal and the
stay (zero action) robot on the same held-out episodes (seeds 0..N-1, test split) in both
modes and reports success / collision rates and, in reactive mode, the share of episodes in
which some pedestrian left its recorded path and the mean of the episode's largest
deviation [m].
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

import gymnasium as gym
import numpy as np
from bench_env import run_steps  # this folder is on sys.path when run as a script

import crowdnav_mif  # noqa: F401  (registers the env ids)


def make(pedestrians: str, predictor: str, density: int, mode: str, days: list[str] | None,
         split: str = "train", reactive: dict[str, float] | None = None) -> gym.Env:
    """The env of one setting (``reactive``: overrides of the avoidance parameters)."""
    cfg: dict[str, Any] = {"density": density, "days": days, "split": split,
                           "pedestrians": pedestrians, "reactive": reactive or {},
                           "observation": {"predictor": predictor, "forecast_mode": mode}}
    return gym.make("CrowdNavForum-v0", config=cfg)


def speed(args: argparse.Namespace) -> list[dict[str, Any]]:
    """One row per setting."""
    import torch

    torch.set_num_threads(1)  # the shared cores
    days = args.days.split(",") if args.days else None
    policy = None
    if args.policy == "straight":
        from crowdnav_mif.agents.baselines import StraightToGoal

        policy = StraightToGoal()
    rows = []
    for spec in args.settings:
        peds, predictor, density, *rest = spec.split(":")
        mode = rest[0] if rest else "auto"
        online = peds == "reactive" or mode == "online"
        n = args.online_steps.get(predictor, args.steps) if online else args.steps
        env = make(peds, predictor, int(density), mode, days)
        build = env.unwrapped.prebuild_forecast_cache()
        r = run_steps(env, n, policy=policy)
        kind = type(env.unwrapped.forecaster).__name__ if env.unwrapped.forecaster else "-"
        rows.append({"pedestrians": peds, "predictor": predictor, "density": f"x{density}",
                     "forecasts": kind, "policy": args.policy,
                     "steps_per_s": round(r["steps_per_s"], 1),
                     "steps": r["steps"], "episodes": r["episodes"],
                     "cache_build_s": round(build, 1)})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        env.close()
    return rows


def _episode(env: gym.Env, policy: Any, seed: int) -> dict[str, Any]:
    from crowdnav_mif.agents.rollout import run_episode

    rec = run_episode(env, policy, seed)
    u = env.unwrapped
    dev = u.reactive.max_deviation if u.reactive is not None else np.zeros(1)
    return {"success": rec.success, "collision": rec.collision,
            "max_dev": float(dev.max(initial=0.0)), "n_dev": int((dev > 0).sum())}


def yields(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Success, collision and deviation statistics per (mode, policy)."""
    from crowdnav_mif.agents.baselines import Stay, StraightToGoal

    days = args.days.split(",") if args.days else None
    rows = []
    for peds in ("replay", "reactive") if args.with_replay else ("reactive",):
        env = make(peds, "none", args.density, "auto", days, split="test",
                   reactive=args.reactive)
        for name, policy in (("straight", StraightToGoal()), ("stay", Stay())):
            t0 = time.perf_counter()
            eps = [_episode(env, policy, s) for s in range(args.episodes)]
            dev = np.array([e["max_dev"] for e in eps])
            yielded = dev > 0
            rows.append({
                "pedestrians": peds, "reactive": json.dumps(args.reactive) if args.reactive
                and peds == "reactive" else "", "policy": name, "episodes": len(eps),
                "success_pct": round(100 * np.mean([e["success"] for e in eps]), 1),
                "collision_pct": round(100 * np.mean([e["collision"] for e in eps]), 1),
                "yield_episodes_pct": round(100 * yielded.mean(), 1),
                "mean_max_dev_m": round(float(dev.mean()), 3),
                "mean_max_dev_yielded_m": round(float(dev[yielded].mean()), 3)
                if yielded.any() else 0.0,
                "peds_yielding_per_ep": round(float(np.mean([e["n_dev"] for e in eps])), 2),
                "seconds": round(time.perf_counter() - t0, 1),
            })
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
        env.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    s = sub.add_parser("speed", help="steps/s per setting")
    s.add_argument("--settings", nargs="+", default=[
        "replay:none:1", "reactive:none:1", "replay:none:3", "reactive:none:3",
        "replay:cv:1", "replay:cv:1:online", "reactive:cv:1", "replay:cv:3", "reactive:cv:3",
        "replay:mif-ilm:1", "reactive:mif-ilm:1", "reactive:mif-ilm:3", "reactive:mif-wlstm:1",
    ], help="pedestrians:predictor:density[:forecast_mode] entries")
    s.add_argument("--steps", type=int, default=5000, help="steps per setting")
    s.add_argument("--policy", choices=("random", "straight"), default="random",
                   help="uniform random actions or the straight-to-goal robot")
    s.add_argument("--online-steps", type=json.loads, default={"mif-ilm": 1000,
                   "mif-wlstm": 200}, metavar="JSON", help="steps of online MIF settings")
    y = sub.add_parser("yield", help="collisions and deviations, straight and stay")
    y.add_argument("--episodes", type=int, default=100)
    y.add_argument("--density", type=int, default=3)
    y.add_argument("--reactive", type=json.loads, default=None, metavar="JSON",
                   help='overrides of the reactive parameters, e.g. \'{"time_horizon": 1.0}\'')
    y.add_argument("--no-replay", dest="with_replay", action="store_false",
                   help="reactive rows only")
    for q in (s, y):
        q.add_argument("--days", default=None, help="comma-separated days (default: all)")
        q.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = p.parse_args(argv)
    rows = speed(args) if args.what == "speed" else yields(args)
    out = {"rows": rows, "cpus": os.cpu_count(),
           "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()]}
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    from crowdnav_mif.io import markdown_table

    print(markdown_table(rows, floatfmt=".3g"))
    print("load average (1, 5, 15 min) at the end:", out["load_average_1_5_15"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
