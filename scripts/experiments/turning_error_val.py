"""Error of the cached top-1 forecast on turning and straight pedestrians, by predictor.

docs/mif.md, "Turning pedestrians". The dense benchmark's collision records
(results/benchmark/dense, ``why.csv.gz``) put MIF-WLSTM behind the LSTM on pedestrians that
turn before contact. This scores what the env stores (the 4 s, 8-point, top-3 forecast
cache) against the recording, per cached row, split by what the pedestrian does over the
forecast horizon:

- ``turning``: the heading of the displacement over the last second of the horizon differs
  by more than 30 deg from the heading over its first second (both at >= 0.3 m/s);
- ``speed change``: not turning, and the mean speed of the last second is < 0.5x or > 2x
  that of the first;
- ``straight``: the rest.

``top-1`` is the most probable stored trajectory, ``best-of-3`` the closest of the three,
``weighted`` the probability-weighted distance. Validation split by default: model
selection never sees test pedestrians.

    CROWDNAV_MIF_DATA=... python scripts/experiments/turning_error_val.py --tracks 300 \
        --configs '{"lstm": ["lstm", {}], "mif default": ["mif-wlstm", {}]}'
"""

from __future__ import annotations

import json
import time

import numpy as np
from cache_error_val import cached_rows, parse_run  # this folder (run as a script)
from crowdnav_mif.envs.forecast_frame import ForecastSpec

CLASSES = ("turning", "speed change", "straight")


def behaviour(fut: np.ndarray, now: np.ndarray, per_s: int) -> str:
    """The class of a recorded future (``per_s * 4`` points after ``now``)."""
    a = fut[per_s - 1] - now
    b = fut[-1] - fut[-1 - per_s]
    sa, sb = np.linalg.norm(a), np.linalg.norm(b)
    if sa >= 0.3 and sb >= 0.3:
        cos = float(np.dot(a, b) / (sa * sb))
        if np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) > 30.0:
            return "turning"
    if sb < 0.5 * sa or sb > 2.0 * sa:
        return "speed change"
    return "straight"


def errors(by_day: dict, name: str, cfg: dict, seed: int) -> dict[str, np.ndarray]:
    """Per class: (rows, 3 kinds, 8 points) errors [m] of one predictor config and seed."""
    spec = ForecastSpec(seed=seed)
    per_s = (int(spec.sub[-1]) + 1) // 4  # points per second (the horizon is 4 s)
    out: dict[str, list] = {c: [] for c in CLASSES}
    for a, r, tr, i0 in cached_rows(by_day, name, cfg, spec):
        dist = np.linalg.norm(a["traj"][r] - tr.xy[i0 + 1 + spec.sub][None], axis=-1)
        p = a["prob"][r]
        valid = p > 0
        best = dist[valid].min(axis=0) if valid.any() else dist[0]
        w = (p[valid, None] * dist[valid]).sum(0) / p[valid].sum() if valid.any() else dist[0]
        c = behaviour(tr.xy[i0 + 1: i0 + 1 + 4 * per_s], tr.xy[i0], per_s)
        out[c].append(np.stack([dist[0], best, w]))
    return {c: np.array(v).reshape(-1, 3, len(spec.sub)) for c, v in out.items()}


def main() -> None:
    args, by_day, seeds = parse_run(
        __doc__, 300, "0",
        'JSON: row name -> [predictor, overrides], e.g. {"lstm": ["lstm", {}]}',
        lambda ap: ap.add_argument("--json", help="also write the figures here"))
    print(f"{args.split} split, first {args.tracks} tracks, seeds {args.seeds}: error of the "
          "cached forecast at 1 / 2 / 4 s [m], mean over rows and seeds\n")
    print("| row | class | rows | top-1 | best-of-3 | weighted | CPU s |")
    print("|---|---|---|---|---|---|---|")
    record = {}
    for row, (name, cfg) in json.loads(args.configs).items():
        t0 = time.process_time()
        runs = [errors(by_day, name, cfg, s) for s in seeds]
        cpu = (time.process_time() - t0) / len(seeds)
        record[row] = {}
        for c in (*CLASSES, "all"):
            e = np.concatenate([r[c] for r in runs]) if c != "all" else np.concatenate(
                [r[k] for r in runs for k in CLASSES])
            m = e.mean(axis=0)[:, [1, 3, 7]]  # 1, 2, 4 s
            record[row][c] = {"rows": len(e) // len(seeds), "mean": m.tolist()}
            cells = [" / ".join(f"{x:.2f}" for x in m[q]) for q in range(3)]
            print(f"| {row} | {c} | {len(e) // len(seeds)} | " + " | ".join(cells)
                  + f" | {cpu:.0f} |", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"args": vars(args), "rows": record}, fh, indent=1)


if __name__ == "__main__":
    main()
