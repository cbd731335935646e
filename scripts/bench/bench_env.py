"""Env speed benchmark: single-process steps/s per predictor, density and forecast mode.

Usage::

    nice .venv/bin/python scripts/bench/bench_env.py                  # the table of docs/env.md
    nice .venv/bin/python scripts/bench/bench_env.py --json --steps 5000 --rss-steps 0

Each setting runs ``gym.make("CrowdNavForum-v0", config=...)`` (real data when a data
directory is configured, else the synthetic crowd) under uniform random actions; the
forecast caches are built before timing (their build time is reported separately). The
RSS run steps one env ``--rss-steps`` times and reports the resident set size at the start
and at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import Any

import gymnasium as gym

import crowdnav_mif  # noqa: F401  (registers the env ids)


def rss_mib() -> float:
    """Resident set size of this process [MiB]."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def make(
    predictor: str, density: int, mode: str, days: list[str] | None,
    mif_config: dict[str, Any] | None = None,
) -> gym.Env:
    """The env of one setting (``mif_config``: predictor_config of the MIF predictors)."""
    obs = {"predictor": predictor, "forecast_mode": mode}
    if predictor.startswith("mif") and mif_config:
        obs["predictor_config"] = mif_config
    cfg: dict[str, Any] = {"density": density, "days": days, "observation": obs}
    return gym.make("CrowdNavForum-v0", config=cfg)


def warm_caches(env: gym.Env) -> float:
    """Build every day cache of a cached-forecast env; seconds taken."""
    return float(env.unwrapped.prebuild_forecast_cache())


def run_steps(env: gym.Env, n: int, seed: int = 0, policy: Any = None) -> dict[str, float]:
    """Whole episodes under random actions (or ``policy``) until ``n`` steps; steps/s.

    The episodes are ``agents.rollout.run_episode`` on seeds ``seed + 1, seed + 2, ...``
    after one untimed warm-up episode on ``seed`` (the first reset's one-off work); the
    last episode is finished, so slightly more than ``n`` steps are timed.
    """
    from crowdnav_mif.agents.baselines import RandomPolicy
    from crowdnav_mif.agents.rollout import run_episode

    policy = policy or RandomPolicy(seed)
    run_episode(env, policy, seed)
    steps = episodes = 0
    t0 = time.perf_counter()
    while steps < n:
        episodes += 1
        steps += run_episode(env, policy, seed + episodes).steps
    dt = time.perf_counter() - t0
    return {"steps": steps, "seconds": dt, "steps_per_s": steps / dt, "episodes": episodes}


def register_wlstm_stand_in() -> bool:
    """Register ``mif-wlstm`` with untrained WLSTM weights if the shipped ones are missing.

    Cached-forecast speed does not depend on the weights (only the cache build does).

    Returns:
        Whether the stand-in was registered.
    """
    from crowdnav_mif.predictors import make_predictor, register_predictor
    from crowdnav_mif.predictors.mif import MIFPredictor

    try:
        make_predictor("mif-wlstm")
        return False
    except Exception:  # no shipped checkpoint yet
        from crowdnav_mif.predictors.wlstm import WLSTMModel

        @register_predictor("mif-wlstm")
        class UntrainedMIFWLSTM(MIFPredictor):
            def __init__(self, **config: Any) -> None:
                super().__init__(motion=WLSTMModel.untrained(seed=0), **config)

        return True


def bench(args: argparse.Namespace) -> dict[str, Any]:
    """All settings, then the RSS run."""
    days = args.days.split(",") if args.days else None
    if any("wlstm" in x for x in [*args.settings, args.rss_setting]):
        import torch

        torch.set_num_threads(1)  # the team's 2 shared cores
    stand_in = register_wlstm_stand_in() if args.wlstm_stand_in else False
    rows = []
    for spec in args.settings:
        predictor, density, mode = spec.split(":")
        n = args.online_steps if mode == "online" and predictor.startswith("mif") else args.steps
        try:
            env = make(predictor, int(density), mode, days, args.mif_config)
        except Exception as exc:  # e.g. a predictor whose weights are not there
            rows.append({"predictor": predictor, "density": f"x{density}", "mode": mode,
                         "steps_per_s": float("nan"), "note": f"unavailable: {exc}"[:120]})
            continue
        build = warm_caches(env)
        r = run_steps(env, n)
        env.close()
        rows.append({"predictor": predictor, "density": f"x{density}", "mode": mode,
                     "steps_per_s": round(r["steps_per_s"], 1), "steps": n,
                     "episodes": r["episodes"], "cache_build_s": round(build, 1),
                     "crowd": env.unwrapped.crowd_source.source})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    out: dict[str, Any] = {"rows": rows, "python": platform.python_version(),
                           "cpus": os.cpu_count(), "wlstm_stand_in": stand_in,
                           "mif_config": args.mif_config,
                           "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()]}
    if args.rss_steps:
        predictor, density, mode = args.rss_setting.split(":")
        env = make(predictor, int(density), mode, days, args.mif_config)
        warm_caches(env)
        env.reset(seed=0)
        start = rss_mib()
        half = args.rss_steps // 2
        r1 = run_steps(env, half, seed=1)
        mid = rss_mib()
        r2 = run_steps(env, args.rss_steps - half, seed=2)
        seconds = r1["seconds"] + r2["seconds"]
        out["rss"] = {"setting": args.rss_setting, "steps": args.rss_steps,
                      "rss_start_mib": round(start, 1), "rss_mid_mib": round(mid, 1),
                      "rss_end_mib": round(rss_mib(), 1),
                      "steps_per_s": round((r1["steps"] + r2["steps"]) / seconds, 1),
                      "episodes": r1["episodes"] + r2["episodes"]}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--settings", nargs="+", default=[
        "none:1:auto", "mif-wlstm:1:cached", "none:3:auto", "mif-wlstm:3:cached",
        "cv:1:cached", "cv:1:online", "mif-ilm:1:cached", "mif-wlstm:1:online",
    ], help="predictor:density:forecast_mode entries")
    p.add_argument("--steps", type=int, default=20_000, help="steps per setting")
    p.add_argument("--online-steps", type=int, default=1_000, help="steps for online MIF")
    p.add_argument("--rss-steps", type=int, default=100_000, help="steps of the RSS run (0: skip)")
    p.add_argument("--rss-setting", default="mif-wlstm:1:cached")
    p.add_argument("--days", default=None, help="comma-separated days (default: all)")
    p.add_argument("--wlstm-stand-in", action="store_true",
                   help="use untrained WLSTM weights for mif-wlstm when none are shipped")
    p.add_argument("--mif-config", type=json.loads, default=None, metavar="JSON",
                   help='predictor_config of mif-* settings, e.g. \'{"n_particles": 34}\'')
    p.add_argument("--json", action="store_true", help="one JSON document on stdout")
    args = p.parse_args(argv)
    out = bench(args)
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    from crowdnav_mif.io import markdown_table

    print(markdown_table(out["rows"], floatfmt=".1f"))
    if out["wlstm_stand_in"]:
        print("\nmif-wlstm ran with untrained stand-in weights (no shipped checkpoint)")
    if "rss" in out:
        print("\nRSS:", json.dumps(out["rss"]))
    print("load average (1, 5, 15 min) at the end:", out["load_average_1_5_15"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
