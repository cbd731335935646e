"""Time one MPC planner decision (agents/planner.py) on a synthetic crowd.

    .venv/bin/python scripts/bench/bench_planner.py --peds 10 --top-n 3 --decisions 2000 [--json]

The observation is the forum env's layout with K = ``--peds`` pedestrian slots, all present
within 4 m of the robot, each with ``--top-n`` forecast trajectories at the default 8
horizon points over 4 s (the env's default forecast spec) and random probabilities. Reports
the median and the 90th percentile of the wall time of ``MPCPlanner.plan`` (the whole
decision: interpolation, candidate costs, choice), one thread, and the median CPU time (on a
shared machine the wall-time tail is other processes' preemption).

``--features`` also times the ``planner_costs`` observation (``agents.obs_wrappers.
PlannerCosts``: the collision risk and proximity cost of the 97 candidates of the
``ppo_bc_costs_*`` setups): both terms from one evaluation (``MPCPlanner.cost_terms``, what
the wrapper does) against a risk-only and a proximity-only planner each evaluating the
distances (what it did before), interleaved, medians of the per-call CPU time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np
from crowdnav_mif.agents.planner import MPCPlanner


def synthetic_obs(rng: np.random.Generator, k: int, n: int, h: int) -> dict[str, np.ndarray]:
    """A forum-like observation: K pedestrians around the robot, walking at ~1.3 m/s."""
    pos = rng.uniform(-4.0, 4.0, (k, 2))
    vel = rng.normal(0.0, 1.0, (k, 2))
    vel *= 1.3 / np.linalg.norm(vel, axis=1, keepdims=True)
    t = np.arange(1, h + 1) * 4.0 / h
    turn = rng.normal(0.0, 0.5, (k, n, 1, 2))  # the N intentions bend away from each other
    traj = pos[:, None, None] + (vel[:, None, None] + turn) * t[None, None, :, None]
    prob = rng.dirichlet(np.ones(n), k)
    peds = np.concatenate([pos, vel], 1)
    return {"robot": np.array([8.0, 1.0, 8.06, 0.5, 0.0, 1.0, 0.0], np.float32),
            "pedestrians": peds.astype(np.float32).ravel(),
            "pedestrians_mask": np.ones(k, np.float32),
            "forecast": traj.astype(np.float32).ravel(),
            "forecast_prob": prob.astype(np.float32).ravel()}


def time_features(args: argparse.Namespace, obs: list[dict[str, np.ndarray]],
                  robot: np.ndarray) -> dict[str, float]:
    """Median CPU ms of the planner_costs features: one pass, and two planners."""
    h = args.points
    only = {"w_progress": 0.0, "w_smooth": 0.0, "n_headings": 24,
            "speeds": (0.25, 0.5, 0.75, 1.0)}
    both = MPCPlanner(w_collision=1.0, w_proximity=1.0, **only)
    risk = MPCPlanner(w_collision=1.0, w_proximity=0.0, **only)
    prox = MPCPlanner(w_collision=0.0, w_proximity=1.0, **only)
    for pl in (both, risk, prox):
        pl.setup(args.peds, (args.peds, args.top_n, h, 2), np.arange(1, h + 1) * 4.0 / h,
                 1.2, 0.3, 0.6, (0.0, 0.0, 15.8, 11.9), 0.3)
    one, two = [], []
    for i in range(args.decisions):
        o = obs[i % len(obs)]
        goal = o["robot"][:2].astype(float)
        cands = both.candidates(goal)[:97]
        fut = both.futures(o)
        c0 = time.process_time()
        both.cost_terms(cands, goal, robot, *fut)
        c1 = time.process_time()
        risk.costs(cands, goal, robot, *fut)
        prox.costs(cands, goal, robot, *fut)
        c2 = time.process_time()
        one.append(c1 - c0)
        two.append(c2 - c1)
    return {"features_one_pass_cpu_ms": round(float(np.median(one)) * 1e3, 3),
            "features_two_planners_cpu_ms": round(float(np.median(two)) * 1e3, 3)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--peds", type=int, default=10)
    p.add_argument("--top-n", type=int, default=3)
    p.add_argument("--points", type=int, default=8)
    p.add_argument("--decisions", type=int, default=2000)
    p.add_argument("--features", action="store_true",
                   help="also time the planner_costs features: one pass against two planners")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rng = np.random.default_rng(0)
    planner = MPCPlanner()
    h = args.points
    planner.setup(args.peds, (args.peds, args.top_n, h, 2), np.arange(1, h + 1) * 4.0 / h,
                  1.2, 0.3, 0.6, (0.0, 0.0, 15.8, 11.9), 0.3)
    obs = [synthetic_obs(rng, args.peds, args.top_n, h) for _ in range(50)]
    robot = np.array([7.9, 6.0])
    for o in obs:  # warm-up
        planner.plan(o, robot)
    times, cpu = [], []
    for i in range(args.decisions):
        t0, c0 = time.perf_counter(), time.process_time()
        planner.plan(obs[i % len(obs)], robot)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    ms = np.asarray(times) * 1e3
    res = {"peds": args.peds, "top_n": args.top_n, "points": h,
           "candidates": len(planner.candidates(np.ones(2))), "plan_times": len(planner.times),
           "decisions": args.decisions, "median_ms": round(float(np.median(ms)), 3),
           "p90_ms": round(float(np.percentile(ms, 90)), 3),
           "median_cpu_ms": round(float(np.median(cpu)) * 1e3, 3),
           "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                      f"load {os.getloadavg()[0]:.1f}"}
    if args.features:
        res.update(time_features(args, obs, robot))
    if args.json:
        print(json.dumps(res))
    else:
        print(" ".join(f"{k}={v}" for k, v in res.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
