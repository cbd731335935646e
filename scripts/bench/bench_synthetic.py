"""Time the synthetic forum crowd: a 10-minute day of 300 people (target < 10 s).

Usage::

    nice -n 10 .venv/bin/python scripts/bench/bench_synthetic.py [--runs 5] [--json]

Prints the per-run wall times (the first one includes loading pysocialforce and its numba
helpers), their median, and the day's summary figures (crowd_stats).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="timed runs (default 5)")
    parser.add_argument("--duration", type=float, default=600.0, help="day length [s]")
    parser.add_argument("--people", type=int, default=300, help="arrivals in the day")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    args = parser.parse_args()

    t0 = time.perf_counter()
    from crowdnav_mif.data.synthetic import crowd_stats, generate_day

    import_s = time.perf_counter() - t0
    times, ds = [], None
    for _ in range(args.runs):
        t0 = time.perf_counter()
        ds = generate_day(args.seed, args.duration, {"n_people": args.people})
        times.append(time.perf_counter() - t0)
    stats = crowd_stats(ds, window=(min(60.0, args.duration / 2), args.duration))
    result = {
        "people": ds.reports[0].raw,
        "tracks": len(ds.tracks),
        "duration_s": args.duration,
        "import_s": round(import_s, 3),
        "run_s": [round(t, 3) for t in times],
        "median_s": round(statistics.median(times), 3),
        "stats": {k: round(v, 3) if isinstance(v, float) else v for k, v in stats.items()},
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"{result['people']} people, {args.duration:.0f} s day, import {import_s:.2f} s")
    print("runs [s]: " + ", ".join(f"{t:.2f}" for t in times))
    print(f"median: {result['median_s']:.2f} s")
    for key, value in result["stats"].items():
        print(f"  {key}: {value}")


if __name__ == "__main__":
    main()
