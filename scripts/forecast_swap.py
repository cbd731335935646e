"""Forecast-swap ablation: does a trained policy read what its forecast says?

    .venv/bin/python -m scripts.forecast_swap \
        results/training/ppo_mif_wlstm-d3-s*/best/best_model.zip \
        --sources own held cv mif-wlstm oracle --density 3 --episodes 500 \
        --out results/ablation/forecast_swap [--workers 2]

Every saved forecast policy is evaluated on the same held-out (test-split) episodes with the
forecast in its observation coming from another source than the one it was trained with:

- ``own``: its training predictor (the benchmark's row);
- ``held``: every pedestrian held at its current position (``agents.obs_wrappers.
  HeldForecast``): a forecast that says nothing about motion;
- a predictor name (``cv``, ``mif-wlstm``, ``oracle``, ...): that predictor's forecast, same
  layout (top-3 intentions x 8 points; the agent-side reductions apply unchanged).

If a policy's success does not move between ``held`` and ``oracle``, the policy ignores the
forecast's content, and no better predictor can help it; if it rises with ``oracle``, the
learner does use forecasts and their accuracy limits it. Each row is paired with the
policy's ``own`` row on the same episodes (McNemar's exact test on the discordant pairs).

Each finished cell (policy x source) is a CSV under ``OUT/cells``, reused when the script runs
again (interrupted work resumes); the tables are ``OUT/results.md`` and ``OUT/results.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from agents.stats import mcnemar_p

#: predictor_config of a swapped-in predictor (mif-wlstm: the settings its caches are built for)
SOURCE_CONFIG: dict[str, dict[str, Any]] = {
    "mif-wlstm": {"goal_slots": 1, "filter_goal_slots": 1},
}


def run_tag(path: Path) -> str:
    """``<run>/<file stem>`` of a saved model (``ppo_cv-d3-s0/best_model``)."""
    run = path.parent.parent if path.parent.name in ("best", "checkpoints") else path.parent
    return f"{run.name}/{path.stem}"


def cell_path(out: Path, model: Path, source: str, density: int, episodes: int,
              seed_start: int) -> Path:
    """Where a finished cell is stored."""
    tag = run_tag(model).replace("/", "__")
    return out / "cells" / f"{tag}__{source}__d{density}__n{episodes}__s{seed_start}.csv"


def swapped_setup(model: str | Path, source: str, density: int) -> Any:
    """The saved policy's :class:`agents.rollout.PolicySetup` with ``source``'s forecast.

    Raises:
        ValueError: the policy has no forecast in its observation.
    """
    from agents.rollout import load_policy

    setup = load_policy(model, {"density": density})
    obs = setup.env_config["observation"]
    if obs.get("predictor", "none") == "none":
        raise ValueError(f"{model}: trained without a forecast in its observation "
                         f"(observation.predictor 'none'): nothing to swap")
    if source == "held":
        setup.obs_options["held_forecast"] = True
    elif source != "own":
        obs["predictor"] = source
        obs["predictor_config"] = dict(SOURCE_CONFIG.get(source, {}))
    return setup


def evaluate_cell(model: str, source: str, density: int, episodes: int, seed_start: int,
                  path: str) -> str:
    """Evaluate one policy with one forecast source and write its episodes (atomically)."""
    import torch

    from agents.evaluate import episode_seeds
    from agents.rollout import run_episodes
    from crowdnav_mif.io import write_csv

    torch.set_num_threads(1)
    setup = swapped_setup(model, source, density)
    env = setup.make_env()
    try:
        records = run_episodes(env, setup.policy, episode_seeds(episodes, seed_start))
    finally:
        env.close()
    rows = [{"model": run_tag(Path(model)), "source": source, "density": density,
             **r.as_row()} for r in records]
    write_csv(path, rows)
    return path


def _read(path: Path) -> dict[int, dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return {int(r["seed"]): r for r in csv.DictReader(fh)}


def _pct(k: int, n: int) -> str:
    from agents.stats import wilson_interval

    return wilson_interval(k, n).fmt(percent=True)


def summarize(cells: dict[tuple[str, str], Path], sources: list[str]) -> list[dict[str, Any]]:
    """One row per (policy, source), paired with the policy's ``own`` row."""
    rows = []
    for (tag, source), path in cells.items():
        eps = _read(path)
        own = _read(cells[(tag, "own")]) if (tag, "own") in cells else {}
        n = len(eps)
        won = {s: r["success"] == "True" for s, r in eps.items()}
        common = sorted(set(eps) & set(own))
        only = sum(won[s] and own[s]["success"] != "True" for s in common)
        only_own = sum(not won[s] and own[s]["success"] == "True" for s in common)
        p = mcnemar_p(only, only_own)
        count = {k: sum(r[k] == "True" for r in eps.values())
                 for k in ("success", "collision", "at_fault", "timeout")}
        rows.append({
            "policy": tag, "forecast in obs": source, "episodes": n,
            "success % [95% CI]": _pct(count["success"], n),
            "at-fault %": f"{100 * count['at_fault'] / n:.1f}",
            "collision %": f"{100 * count['collision'] / n:.1f}",
            "timeout %": f"{100 * count['timeout'] / n:.1f}",
            "only this / only own": "-" if source == "own" else f"{only} / {only_own}",
            "McNemar p": "-" if source == "own" else (f"{p:.3f}" if p >= 0.001 else "< 0.001"),
        })
    order = {s: i for i, s in enumerate(sources)}
    rows.sort(key=lambda r: (r["policy"], order.get(r["forecast in obs"], math.inf)))
    return rows


def pivot(rows: list[dict[str, Any]], sources: list[str]) -> list[dict[str, Any]]:
    """Success % per policy (rows) and forecast source (columns) from :func:`summarize`.

    A value differing from the policy's own row with McNemar p < 0.05 is marked ``*``.
    """
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        cell = r["success % [95% CI]"].split(" [")[0]
        if r["McNemar p"] not in ("-", "") and (r["McNemar p"] == "< 0.001"
                                                or float(r["McNemar p"]) < 0.05):
            cell += " *"
        out.setdefault(r["policy"], {"policy": r["policy"]})[r["forecast in obs"]] = cell
    return [{"policy": p, **{s: v.get(s, "") for s in sources}} for p, v in out.items()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="+", type=Path, help="saved forecast policies (.zip)")
    ap.add_argument("--sources", nargs="+", default=["own", "held", "cv", "mif-wlstm", "oracle"],
                    help="own, held, or predictor names (default: %(default)s)")
    ap.add_argument("--density", type=int, default=3)
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed-start", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("results/ablation/forecast_swap"))
    args = ap.parse_args(argv)
    from crowdnav_mif.io import markdown_table, write_csv

    missing = [str(m) for m in args.models if not m.is_file()]
    if missing:
        ap.error(f"no such model file: {missing[0]}")
    if "own" not in args.sources:
        args.sources = ["own", *args.sources]
    cells = {(run_tag(m), s): cell_path(args.out, m, s, args.density, args.episodes,
                                        args.seed_start)
             for m in args.models for s in args.sources}
    todo = [(str(m), s) for m in args.models for s in args.sources
            if not cells[(run_tag(m), s)].is_file()]
    print(f"{len(cells) - len(todo)} cells reused, {len(todo)} to run", file=sys.stderr)
    jobs = [(m, s, args.density, args.episodes, args.seed_start,
             str(cells[(run_tag(Path(m)), s)])) for m, s in todo]
    if args.workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            for done in pool.map(evaluate_cell, *zip(*jobs, strict=True)):
                print(f"finished {done}", file=sys.stderr)
    else:
        for job in jobs:
            print(f"finished {evaluate_cell(*job)}", file=sys.stderr)
    rows = summarize(cells, args.sources)
    write_csv(args.out / "results.csv", rows)
    text = (f"Forecast swap at x{args.density}, {args.episodes} held-out episodes per cell "
            f"(seeds {args.seed_start}..{args.seed_start + args.episodes - 1}); "
            f"paired with each policy's own forecast.\n\n{markdown_table(rows)}\n\n"
            f"Success % by the forecast in the observation (* differs from the policy's own "
            f"forecast, McNemar p < 0.05):\n\n"
            f"{markdown_table(pivot(rows, args.sources))}\n")
    from crowdnav_mif.io import atomic_write

    with atomic_write(args.out / "results.md", "w") as fh:
        fh.write(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
