"""Compare the synthetic forum crowd with the real days: pedestrians present and speeds.

Usage::

    CROWDNAV_MIF_DATA=/path/to/edinburgh PYTHONPATH=. nice -n 10 .venv/bin/python
        scripts/experiments/calibrate_synthetic.py [--seeds 3] [--duration 1800] [--json]

For the real days (all found) and for the synthetic crowd with the library's defaults and
with the env's calibrated config (``envs.crowdnav_env`` default ``synthetic.config``):

- *present*: pedestrians present per frame, averaged over a 30 s window, for windows
  starting every 10 s at a frame with at least one present (the env's episode windows
  start with ``min_peds`` >= 1): mean and p10/50/90 of the window averages;
- *speed*: per-track median of the per-step speeds [m/s]: p10/50/90 over tracks.

Prints a markdown table (docs/synthetic.md, "Calibration against the real days").
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def presence(tracks, dt: float, window_s: float = 30.0, stride_s: float = 10.0) -> np.ndarray:
    """Window averages of the number present per frame, per day, concatenated."""
    by_day: dict[str, list] = {}
    for t in tracks:
        by_day.setdefault(t.day, []).append(t)
    w, stride, out = int(round(window_s / dt)), int(round(stride_s / dt)), []
    for ts in by_day.values():
        end = max(t.start_step + t.n for t in ts)
        lo = min(t.start_step for t in ts)
        count = np.zeros(end - lo + 1, np.int64)
        for t in ts:
            count[t.start_step - lo] += 1
            count[t.start_step - lo + t.n] -= 1
        count = np.cumsum(count)[:-1]
        for s in range(0, len(count) - w, stride):
            if count[s] >= 1:
                out.append(count[s:s + w].mean())
    return np.asarray(out)


def speeds(tracks, dt: float) -> np.ndarray:
    """Per-track median speed [m/s] (tracks of at least 1 s)."""
    return np.asarray([np.median(np.linalg.norm(np.diff(t.xy, axis=0), axis=1)) / dt
                       for t in tracks if t.n > 10])


def row(name: str, ds) -> dict:
    p, v = presence(ds.tracks, ds.dt), speeds(ds.tracks, ds.dt)
    q = lambda a: "/".join(f"{x:.2f}" for x in np.percentile(a, [10, 50, 90]))  # noqa: E731
    return {"crowd": name, "tracks": len(ds.tracks), "present mean": round(float(p.mean()), 2),
            "present p10/50/90": q(p), "speed p10/50/90 [m/s]": q(v)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3, help="synthetic days (seeds 0..n-1)")
    ap.add_argument("--duration", type=float, default=1800.0, help="synthetic day [s]")
    ap.add_argument("--no-real", action="store_true", help="skip the real days")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    from crowdnav_mif.data import load_dataset
    from crowdnav_mif.data.synthetic import generate_day
    from crowdnav_mif.data.types import Dataset

    rows = []
    if not args.no_real:
        rows.append(row("real (all days)", load_dataset()))
    env_cfg = CrowdNavForumEnv.default_config()["synthetic"]["config"]
    for name, cfg in (("synthetic, library defaults", None), ("synthetic, env config", env_cfg)):
        days = [generate_day(seed=s, duration_s=args.duration, config=cfg) for s in
                range(args.seeds)]
        tracks = [t for i, d in enumerate(days) for t in _renamed(d.tracks, i)]
        rows.append(row(name, Dataset(tracks=tracks, dt=days[0].dt, reports=[],
                                      source="synthetic")))
    if args.json:
        print(json.dumps({"rows": rows, "env_config": env_cfg}, indent=2))
        return
    from crowdnav_mif.io import markdown_table

    print(markdown_table(rows))
    print(f"\nenv synthetic.config: {env_cfg}")


def _renamed(tracks, i: int):
    """Tracks of synthetic day ``i`` under their own day label (days are separate grids)."""
    import dataclasses

    return [dataclasses.replace(t, day=f"synthetic{i}") for t in tracks]


if __name__ == "__main__":
    main()
