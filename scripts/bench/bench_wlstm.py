"""Speed of ``WLSTMModel.predict_future`` (docs/models.md): fast exact path vs the plain one.

Rows as the MIF builds them for one pedestrian with a 60-point history (real validation
track when a data directory is configured, else a synthetic walk): goals sampled in the
regions of ``--distinct`` (intention, slot) pairs, time-to-go to the region centres, output
20 steps. Reports the median wall time over ``--repeats`` calls and the largest difference
between the two paths. "fast" clears the forward-prefix cache before each call; "warm"
repeats the call, so the history's forward state is cached (as when the MIF extends a
history by a few points between calls).

    nice -n 10 .venv/bin/python scripts/bench/bench_wlstm.py --threads 1 2
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch

from crowdnav_mif.forum import REGION_CENTRES, sample_in_regions
from crowdnav_mif.predictors.ilm import time_to_go
from crowdnav_mif.predictors.wlstm import WLSTMModel


def _history(t_obs: int) -> tuple[np.ndarray, str]:
    try:
        from crowdnav_mif.data import load_dataset, project_split

        val = project_split(load_dataset().labelled()).val
        tr = next(t for t in val if t.n >= 3 * t_obs)
        return tr.xy[:t_obs], f"val track {tr.track_id}"
    except Exception:  # noqa: BLE001 - no data: a synthetic walk
        rng = np.random.default_rng(0)
        return np.array([3.0, 3.0]) + np.cumsum(rng.normal(0.1, 0.02, (t_obs, 2)), 0), "walk"


def _rows(hist: np.ndarray, n_peds: int, distinct: int, total: int, rng):
    """``n_peds`` pedestrians x ``total`` rows, of which ``distinct`` distinct per pedestrian."""
    obs, goals, tgo = [], [], []
    for p in range(n_peds):
        h = hist + 0.01 * p
        regions = np.arange(distinct) % 34
        g = sample_in_regions(regions, rng)
        t = time_to_go(h, REGION_CENTRES)[regions]
        pick = np.arange(total) % distinct
        obs += [h] * total
        goals.append(g[pick])
        tgo.append(t[pick])
    return obs, np.concatenate(goals), np.concatenate(tgo)


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    """Median wall and process-CPU time [ms] (CPU time is robust to a loaded machine)."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)


def main() -> None:
    """Run the benchmark and print one JSON document."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--cases", type=int, default=5, help="run the first N cases")
    ap.add_argument("--untrained", action="store_true", help="random weights (no shipped ones)")
    args = ap.parse_args()
    model = WLSTMModel.untrained(seed=0) if args.untrained else WLSTMModel.pretrained()
    hist, source = _history(60)
    rng = np.random.default_rng(0)
    cases = [(1, 340, 340), (1, 340, 170), (1, 340, 34), (10, 340, 34), (10, 340, 340)]
    cases = cases[: args.cases]
    results = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        for n_peds, total, distinct in cases:
            obs, g, t = _rows(hist, n_peds, distinct, total, rng)
            def cold(o=obs, g=g, t=t):
                for stage in model._fast:  # no forward-prefix cache hits
                    stage._prefix.clear()
                return model.predict_future(o, g, t, 20)

            fast, fast_cpu = _median_ms(cold, args.repeats)
            warm, warm_cpu = _median_ms(
                lambda o=obs, g=g, t=t: model.predict_future(o, g, t, 20), args.repeats)
            ref, ref_cpu = _median_ms(
                lambda o=obs, g=g, t=t: model.predict_future_reference(o, g, t, 20),
                max(3, args.repeats // 5))
            diff = np.abs(model.predict_future(obs, g, t, 20)
                          - model.predict_future_reference(obs, g, t, 20)).max()
            results.append({"threads": threads, "peds": n_peds, "rows": n_peds * total,
                            "distinct_rows": n_peds * distinct, "mean_t_go": float(t.mean()),
                            "fast_ms": round(fast, 2), "fast_cpu_ms": round(fast_cpu, 2),
                            "warm_ms": round(warm, 2), "warm_cpu_ms": round(warm_cpu, 2),
                            "plain_ms": round(ref, 2), "plain_cpu_ms": round(ref_cpu, 2),
                            "max_abs_diff_m": float(diff)})
            print(json.dumps(results[-1]), flush=True)
    print(json.dumps({"history": source, "t_obs": 60, "weights": model.cache_key(),
                      "results": results}, indent=2))


if __name__ == "__main__":
    main()
