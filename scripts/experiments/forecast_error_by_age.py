"""Forecast error of the env's forecast observation against the replay's truth, by age.

    .venv/bin/python -m scripts.experiments.forecast_error_by_age --predictors cv lstm mif-ilm \
        --episodes 30 --density 1 [--json]

The planner sees exactly these forecasts (``CrowdNavForumEnv.forecaster``). Replayed
pedestrians do not react to the robot, so the robot stands still here (``stay``) and every
present pedestrian is scored at every action step: the error [m] at 1, 2 and 4 s of the most
probable trajectory and the probability-weighted mean error over the top-N, only where the
pedestrian is still in view at that time, binned by the pedestrian's age (time since its
track began). Episode seeds 0 ... n-1 of the test split, online forecasts.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from typing import Any

import numpy as np

AGE_BINS = (0.0, 1.0, 2.0, 4.0, 8.0, np.inf)  # [s]
HORIZONS = (1.0, 2.0, 4.0)  # [s]


class _ScoringStay:
    """The ``stay`` robot that scores the env's forecasts before each of its actions."""

    name = "stay"

    def __init__(self, cols: list[int], acc: dict[int, list[np.ndarray]]) -> None:
        self.cols, self.acc = cols, acc

    def reset(self, env: Any) -> None:
        """Stateless."""

    def act(self, obs: Any, env: Any) -> np.ndarray:
        """Score the current forecasts, then the zero action."""
        _score(env.unwrapped, self.cols, self.acc)
        return np.zeros(2, np.float32)


def errors(predictor: str, episodes: int, density: int) -> dict[str, Any]:
    """Per age bin: mean top-1 and expected errors [m] at :data:`HORIZONS`, and counts."""
    import torch
    from crowdnav_mif.agents.rollout import make_env, run_episodes

    torch.set_num_threads(1)
    env = make_env("CrowdNavForum-v0", {
        "split": "test", "density": density,
        "observation": {"predictor": predictor, "forecast_mode": "online"}})
    u = env.unwrapped
    times = (u.spec_f.sub + 1) * u.dt
    cols = [int(np.argmin(np.abs(times - h))) for h in HORIZONS]
    acc: dict[int, list[np.ndarray]] = defaultdict(list)
    run_episodes(env, _ScoringStay(cols, acc), range(episodes))
    env.close()
    out = {}
    for b, rows in sorted(acc.items()):
        a = np.concatenate(rows)  # (n, 2 * len(HORIZONS)), NaN where out of view
        label = f"[{AGE_BINS[b]:g}, {AGE_BINS[b + 1]:g}) s"
        out[label] = {"n": int(len(a)), **{
            f"{kind} {h:g} s": round(float(np.nanmean(a[:, 2 * j + k])), 3)
            for j, h in enumerate(HORIZONS) for k, kind in enumerate(("top-1", "expected"))}}
    return out


def _score(u: Any, cols: list[int], acc: dict[int, list[np.ndarray]]) -> None:
    """Errors of the current forecasts of every present pedestrian, into ``acc`` by age."""
    ep, t = u.episode, u.t
    ids = np.flatnonzero(ep.present[t])
    if len(ids) == 0:
        return
    f = u.forecaster.get(t - t % u.frame_skip, ids)
    steps = np.minimum(t + 1 + u.spec_f.sub[cols], ep.pos.shape[0] - 1)
    truth = ep.pos[steps][:, ids].transpose(1, 0, 2)  # (n, len(cols), 2), NaN: out of view
    traj = f.traj[:, :, cols].astype(float)  # (n, N, len(cols), 2)
    err = np.linalg.norm(traj - truth[:, None], axis=-1)  # (n, N, len(cols))
    prob = f.prob.astype(float)
    top = err[np.arange(len(ids)), np.argmax(prob, 1)]
    w = prob / np.maximum(prob.sum(1, keepdims=True), 1e-12)
    expected = np.einsum("nk,nkh->nh", w, np.nan_to_num(err))
    expected[np.isnan(top)] = np.nan
    age = (t - ep.start_rel[ids]) * u.dt
    bins = np.digitize(age, AGE_BINS[1:-1])
    rows = np.stack([top, expected], -1).reshape(len(ids), -1)
    ok = prob.sum(1) > 0
    for b in np.unique(bins[ok]):
        acc[int(b)].append(rows[ok & (bins == b)])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--predictors", nargs="+", default=["cv", "lstm", "mif-ilm"])
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--density", type=int, default=1)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    res = {name: errors(name, args.episodes, args.density) for name in args.predictors}
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    from crowdnav_mif.cli.common import markdown_table

    rows = [{"predictor": name, "age": age, **vals} for name, by in res.items()
            for age, vals in by.items()]
    print(markdown_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
