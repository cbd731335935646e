"""Error of the cached top-1 forecast (the per-intention mean the env stores) by MIF config.

docs/mif.md, "Fast full-strength MIF-WLSTM". Builds the env's forecast cache (4 s horizon,
8 points, top 3, stride 2; ``nti`` 3) of the first ``--tracks`` tracks of a split in memory
for every config and seed, and scores the most probable trajectory against the recorded
positions at 1, 2, 3 and 4 s (cached rows with at least 20 observed points and 4 s of
recording ahead). Validation split by default: model selection never sees test pedestrians.

    CROWDNAV_MIF_DATA=... python scripts/experiments/cache_error_val.py --tracks 150 \
        --seeds 0,1 --configs '{"default": {}, "10 goal samples": {"goal_slots": 10}}'
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import numpy as np
import torch
from crowdnav_mif.envs.cache_build import build_day_cache
from crowdnav_mif.envs.crowd import DayReplay
from crowdnav_mif.envs.forecast_frame import ForecastSpec

from crowdnav_mif.evaluation.pipeline import load_split_tracks
from crowdnav_mif.predictors import make_predictor


def tracks_by_day(split: str, n_tracks: int) -> dict:
    """The first ``n_tracks`` tracks of a split, by day."""
    by_day: dict = {}
    for t in load_split_tracks(split, None, n_tracks):
        by_day.setdefault(t.day, []).append(t)
    return by_day


def cached_rows(by_day: dict, name: str, cfg: dict, spec: ForecastSpec):
    """Each cached row with 20 observed points and 4 s recorded ahead: (cache, row, track, i0).

    ``i0`` is the row's index in the track (its forecast starts after ``tr.xy[i0]``).
    """
    for d, ts in by_day.items():
        day = DayReplay(d, ts)
        kw = {"nti": spec.top_n} if name.startswith("mif") else {}
        a = build_day_cache(day, make_predictor(name, **kw, **cfg), spec)
        j = np.searchsorted(a["offsets"], np.arange(len(a["ped"])), side="right") - 1
        step = a["step0"] + spec.stride * j
        for r, k in enumerate(a["ped"].tolist()):
            tr = day.tracks[k]
            i0 = int(step[r] - tr.start_step)
            if i0 >= 19 and i0 + 1 + spec.sub[-1] < tr.n:
                yield a, r, tr, i0


def errors_weighted(by_day: dict, cfg: dict, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Top-1 errors and probability-weighted errors over the cached trajectories (rows, 8) [m].

    The weighted error is ``sum_k p_k |traj_k - truth|`` over the top-3 trajectories with
    their cached probabilities renormalised: what a planner that weighs the trajectories
    by probability is exposed to.
    """
    spec = ForecastSpec(seed=seed)
    top1, weighted = [], []
    for a, r, tr, i0 in cached_rows(by_day, "mif-wlstm", cfg, spec):
        err = np.linalg.norm(a["traj"][r] - tr.xy[i0 + 1 + spec.sub][None], axis=-1)
        p = np.asarray(a["prob"][r], np.float64)
        top1.append(err[0])
        weighted.append((p[:, None] * err).sum(axis=0) / p.sum())
    return np.array(top1), np.array(weighted)


def parse_run(doc: str, tracks: int, seeds: str, configs_help: str,
              extra: Callable[[argparse.ArgumentParser], None] | None = None):
    """The flags these scripts share: (args, tracks by day, seeds); torch on 1 thread."""
    ap = argparse.ArgumentParser(description=doc.split("\n")[0])
    ap.add_argument("--split", default="val", choices=("val", "train", "test"))
    ap.add_argument("--tracks", type=int, default=tracks)
    ap.add_argument("--seeds", default=seeds)
    ap.add_argument("--configs", required=True, help=configs_help)
    if extra is not None:
        extra(ap)
    args = ap.parse_args()
    torch.set_num_threads(1)
    return args, tracks_by_day(args.split, args.tracks), [int(x) for x in args.seeds.split(",")]


def main() -> None:
    args, by_day, seeds = parse_run(__doc__, 150, "0,1", "JSON: name -> mif-wlstm overrides")
    print(f"{args.split} split, first {args.tracks} tracks, seeds {args.seeds}: top-1 error of "
          "the cached forecast [m], mean over seeds; spread = max - min over seeds\n")
    print("| config | 1 s | 2 s | 3 s | 4 s | cached rows | spread 2 s / 4 s | "
          "probability-weighted 2 s / 4 s | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, cfg in json.loads(args.configs).items():
        means, wmeans, cpu = [], [], []
        for seed in seeds:
            t0 = time.process_time()
            e, w = errors_weighted(by_day, cfg, seed)
            cpu.append(time.process_time() - t0)
            means.append(e.mean(axis=0))
            wmeans.append(w.mean(axis=0))
        m, sp, wm = np.mean(means, axis=0), np.ptp(means, axis=0), np.mean(wmeans, axis=0)
        print(f"| {name} | " + " | ".join(f"{x:.3f}" for x in m[[1, 3, 5, 7]])
              + f" | {len(e)} | {sp[3]:.3f} / {sp[7]:.3f} | {wm[3]:.3f} / {wm[7]:.3f} "
              f"| {np.mean(cpu):.0f} |", flush=True)


if __name__ == "__main__":
    main()
