r"""MIF-WLSTM forecast-cache build speed: early forecast and distinct slots, CPU ms per point.

Usage::

    nice -n 10 python scripts/bench/bench_cache_build.py --day 06Sep --tracks 20 --repeats 2 \
        --out results/mif/bench/cache_build_06Sep

Builds (in memory, nothing written to the cache directory) the batched day cache of the first
``--tracks`` tracks of a day's test split (``envs.cache_build.build_day_cache``, the env's
forecast spec, one torch thread) for every (config, variant), interleaved over ``--repeats``
so that drift on a shared machine hits all alike. Configs: the predictor default and the
``ppo_mif_wlstm`` setup's one goal sample per intention (1/1). Variants:

- ``before``: ``early_forecast="all"``, the predictor's own ``nti`` 1 (the code before the
  two options);
- ``kept``: ``early_forecast="kept"``, ``nti`` 1;
- ``after``: ``early_forecast="kept"``, ``nti`` = the env's ``top_n`` (what the env builds now).

Each cell is appended to ``<out>.jsonl`` when it finishes and reused on a rerun (resumable);
``<out>.md`` is the table of medians.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

CONFIGS: dict[str, dict[str, Any]] = {
    "default (10/3)": {},
    "ppo_mif_wlstm (1/1)": {"goal_slots": 1, "filter_goal_slots": 1},
}
VARIANTS: dict[str, dict[str, Any]] = {
    "before": {"early_forecast": "all", "nti": 1},
    "kept": {"early_forecast": "kept", "nti": 1},
    "after": {"early_forecast": "kept", "nti": None},  # None: the env's top_n
}


def day_subset(day: str, tracks: int) -> tuple[Any, np.ndarray, Any]:
    """The day's replay, the first ``tracks`` test-split track indices, the env's spec."""
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    env = CrowdNavForumEnv({"days": [day], "split": "test",
                            "observation": {"predictor": "mif-wlstm"}})
    members = env.forecaster.members[day][:tracks]
    return env.crowd_source.days[0], members, env.spec_f


def build_once(day: Any, members: np.ndarray, spec: Any, config: dict[str, Any]) -> dict:
    """One batched build; CPU and wall seconds, motion-model rows are not counted."""
    from crowdnav_mif.envs.cache_build import build_day_cache

    from crowdnav_mif.predictors import make_predictor

    pred = make_predictor("mif-wlstm", **config)
    c0, t0 = time.process_time(), time.perf_counter()
    out = build_day_cache(day, pred, spec, members)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    points = int(sum(day.tracks[k].n for k in members.tolist()))
    filled = float(((out["prob"] > 0).sum(1) > 1).mean())
    return {"cpu_s": cpu, "wall_s": wall, "points": points, "rows": len(out["ped"]),
            "cpu_ms_per_point": 1e3 * cpu / points, "multi_slot_share": filled}


def cells(repeats: int) -> list[tuple[int, str, str]]:
    """(repeat, config, variant) in interleaved order."""
    return [(r, c, v) for r in range(repeats) for c in CONFIGS for v in VARIANTS]


def table(rows: list[dict]) -> str:
    """Markdown table of median CPU ms per point per (config, variant), ratio to before."""
    med: dict[tuple[str, str], float] = {}
    for c in CONFIGS:
        for v in VARIANTS:
            xs = [r["cpu_ms_per_point"] for r in rows if (r["config"], r["variant"]) == (c, v)]
            if xs:
                med[c, v] = float(np.median(xs))
    lines = ["| config | variant | CPU ms per point (median) | runs | speed-up vs before "
             "| rows with >= 2 slots filled |", "|---|---|---|---|---|---|"]
    for (c, v), m in med.items():
        share = np.median([r["multi_slot_share"] for r in rows
                           if (r["config"], r["variant"]) == (c, v)])
        n = sum((r["config"], r["variant"]) == (c, v) for r in rows)
        ratio = med.get((c, "before"), np.nan) / m
        lines.append(f"| {c} | {v} | {m:.2f} | {n} | {ratio:.2f}x | {100 * share:.1f} % |")
    return "\n".join(lines) + "\n"


def main() -> None:
    """Run the missing cells, append each to ``<out>.jsonl``, write ``<out>.md``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--day", default="06Sep")
    ap.add_argument("--tracks", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--out", default="bench_out/cache_build")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    log = out.with_suffix(".jsonl")
    rows = [json.loads(s) for s in log.read_text().splitlines()] if log.exists() else []
    done = {(r["repeat"], r["config"], r["variant"]) for r in rows}
    day, members, spec = day_subset(args.day, args.tracks)
    for rep, c, v in cells(args.repeats):
        if (rep, c, v) in done:
            continue
        opts = {k: (spec.top_n if x is None else x) for k, x in VARIANTS[v].items()}
        row = {"repeat": rep, "config": c, "variant": v, "day": args.day,
               "tracks": len(members), **build_once(day, members, spec, {**CONFIGS[c], **opts}),
               "load1": os.getloadavg()[0]}
        print(json.dumps(row), flush=True)
        with log.open("a") as fh:
            fh.write(json.dumps(row) + "\n")
        rows.append(row)
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                         text=True).stdout.strip()
    head = (f"`python scripts/bench/bench_cache_build.py --day {args.day} --tracks {args.tracks} "
            f"--repeats {args.repeats}`; git {rev}; {platform.node()}; one torch thread; "
            f"load average during the cells {min(r['load1'] for r in rows):.1f}-"
            f"{max(r['load1'] for r in rows):.1f}\n\n")
    out.with_suffix(".md").write_text(head + table(rows))
    print(head + table(rows))


if __name__ == "__main__":
    main()
