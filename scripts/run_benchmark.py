"""The real navigation benchmark: train PPO per observation setup, evaluate, ship policies.

    nice -n 5 .venv/bin/python scripts/run_benchmark.py \
        --setups none cv mif-wlstm oracle --densities 3 --eval-densities 3 1 --seeds 0 \
        --steps 200000 --episodes 500 --parallel 2 --out results/benchmark

Phases (each resumable: training resumes from checkpoints, finished runs are skipped):
1. train every (setup, density, seed) with `agents.train.train` in a process pool;
2. judge convergence from each EvalCallback curve (held-out seeds of the train split);
3. benchmark the models (best held-out checkpoint) and the baselines on the same
   held-out-pedestrian episodes (split "test"), in a process pool;
4. ship the best seed of each (setup, density) by its *held-out train-split* score (never
   by test results) to agents/policies/.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from agents.artifact import read_metadata
from agents.benchmark import (
    baseline_cell,
    markdown_rows,
    model_cell,
    pooled_rows,
    run_grid,
    write_outputs,
)
from agents.config import load_agent_config, run_name
from agents.plots import plot_curves
from agents.pool import worker_pool
from agents.train import judge_convergence, read_curve, train
from crowdnav_mif.io import markdown_table

SETUP_CONFIG = {"none": "ppo_none", "cv": "ppo_cv", "mif-ilm": "ppo_mif_ilm",
                "mif-wlstm": "ppo_mif_wlstm", "oracle": "ppo_oracle"}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--setups", nargs="+", default=["none", "cv", "mif-wlstm", "oracle"],
                   choices=list(SETUP_CONFIG))
    p.add_argument("--densities", nargs="+", type=int, default=[3],
                   help="training densities (one run per setup, density and seed)")
    p.add_argument("--eval-densities", nargs="+", type=int, default=None,
                   help="densities every model is evaluated at (default: its own)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--steps", type=int, default=100_000, help="env steps per training run")
    p.add_argument("--envs", type=int, default=1, help="envs per training run")
    p.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE",
                   help="extra config override for every run")
    p.add_argument("--episodes", type=int, default=500, help="benchmark episodes per cell")
    p.add_argument("--baselines", nargs="*", default=["stay", "straight", "orca"])
    p.add_argument("--env-id", default="CrowdNavForum-v0")
    p.add_argument("--parallel", type=int, default=2, help="processes for train and eval")
    p.add_argument("--runs", default="runs/benchmark", help="training run directories")
    p.add_argument("--out", default="results/benchmark", help="tables and plots")
    p.add_argument("--ship", default="agents/policies", help="where to copy best policies")
    p.add_argument("--eval-env", default="{}", metavar="YAML",
                   help="env overrides of every evaluation cell, e.g. '{days: [24Aug, 25Aug]}'")
    p.add_argument("--skip-train", action="store_true", help="only evaluate existing runs")
    p.add_argument("--train-only", action="store_true", help="stop after training")
    p.add_argument("--final", action="store_true", help="evaluate final, not best, models")
    return p.parse_args(argv)


def configs(args: argparse.Namespace) -> list[dict[str, Any]]:
    out = []
    for d in args.densities:  # densities first: x3 is the headline
        for setup in args.setups:
            for s in args.seeds:
                out.append(load_agent_config(SETUP_CONFIG[setup], assignments=[
                    f"env.density={d}", f"seed={s}", f"train.total_timesteps={args.steps}",
                    f"train.n_envs={args.envs}", "train.vec_env=dummy", f"env_id={args.env_id}",
                    "train.progress_bar=false", *args.assign]))
    return out


def _train_one(cfg: dict[str, Any], runs: str) -> dict[str, Any]:
    t0 = time.perf_counter()
    res = train(cfg, out_dir=runs, resume=True)
    return {"run": run_name(cfg), "timesteps": res.timesteps, "wall_s": res.wall_s,
            "steps_per_s": res.steps_per_s, "total_wall_s": time.perf_counter() - t0}


def train_all(cfgs: list[dict[str, Any]], args: argparse.Namespace) -> list[dict[str, Any]]:
    done = []
    with worker_pool(args.parallel) as pool:
        futs = [pool.submit(_train_one, c, args.runs) for c in cfgs]
        for f in futs:
            r = f.result()
            print(f"trained {r['run']}: {r['timesteps']} steps, {r['wall_s']:.0f} s, "
                  f"{r['steps_per_s']:.0f} steps/s", flush=True)
            done.append(r)
    return done


def model_of(cfg: dict[str, Any], args: argparse.Namespace) -> Path | None:
    run = Path(args.runs) / run_name(cfg)
    best, final = run / "best" / "best_model.zip", run / "final.zip"
    for p in ([final] if args.final else [best, final]):
        if p.is_file():
            try:
                read_metadata(p)
                return p
            except ValueError:
                continue
    return None


def convergence_table(cfgs: list[dict[str, Any]], args: argparse.Namespace) -> list[dict]:
    rows = []
    for c in cfgs:
        run = Path(args.runs) / run_name(c)
        curve = read_curve(run)
        j = judge_convergence(curve)
        meta = read_metadata(run / "final.zip") if (run / "final.zip").is_file() else {}
        rows.append({"run": run_name(c), "timesteps": meta.get("timesteps"),
                     "train_wall_s": round(float(meta.get("wall_s", float("nan"))), 1),
                     "evals": j["evaluations"], "best_return_at": j["best_return_at"],
                     "last3_success": j["last_success"], "prev3_success": j["previous_success"],
                     "converged": j["converged"],
                     "curve": " ".join(f"{r.get('success_rate', float('nan')):.2f}"
                                       for r in curve)})
    return rows


def ship(cfgs: list[dict[str, Any]], args: argparse.Namespace) -> list[str]:
    """Copy the best seed of each (setup, density) by held-out train-split return."""
    groups: dict[tuple[str, int], list[tuple[float, Path]]] = {}
    for c in cfgs:
        m = model_of(c, args)
        curve = read_curve(Path(args.runs) / run_name(c))
        if m is None or not curve:
            continue
        score = max(r["mean_return"] for r in curve)
        groups.setdefault((c["name"], int(c["env"]["density"])), []).append((score, m))
    dest = Path(args.ship)
    dest.mkdir(parents=True, exist_ok=True)
    shipped = []
    for (name, d), cands in sorted(groups.items()):
        _, m = max(cands, key=lambda t: t[0])
        target = dest / f"{name}-d{d}.zip"
        shutil.copy(m, target)
        shutil.copy(m.with_suffix(".json"), target.with_suffix(".json"))
        shipped.append(str(target))
    return shipped


def run_cached(cells: list[dict[str, Any]], workers: int, cache: Path) -> list[dict[str, Any]]:
    """run_grid, reusing results of identical cells from earlier runs (cells are pure)."""
    return run_grid(cells, workers, cache=cache)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    cfgs = configs(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"args": vars(args)}
    if not args.skip_train:
        summary["training"] = train_all(cfgs, args)
        if args.train_only:
            return 0
    conv = convergence_table(cfgs, args)
    summary["convergence"] = conv
    (out / "convergence.md").write_text(markdown_table(conv) + "\n", encoding="utf-8")
    plot_curves({run_name(c): read_curve(Path(args.runs) / run_name(c)) for c in cfgs},
                out / "learning_curves.png")
    print(markdown_table(conv), flush=True)
    # baselines run in the same env as the PPO runs, without the forecast module
    extra = yaml.safe_load(args.eval_env) or {}
    base_env = {k: v for k, v in cfgs[0]["env"].items()
                if k not in ("observation", "density", "split")}
    base_env.update(extra)
    eval_d = args.eval_densities or args.densities
    cells = [baseline_cell(b, d, args.episodes, args.env_id, base_env, record_trajectories=1)
             for d in eval_d for b in args.baselines]
    models = [m for m in (model_of(c, args) for c in cfgs) if m is not None]
    if args.eval_densities:
        cells += [model_cell(m, args.episodes, d, env=extra, record_trajectories=1)
                  for d in eval_d for m in models]
    else:
        cells += [model_cell(m, args.episodes, env=extra, record_trajectories=1)
                  for m in models]
    t0 = time.perf_counter()
    results = run_cached(cells, args.parallel, out / "cells")
    summary["eval_wall_s"] = time.perf_counter() - t0
    paths = write_outputs(results, out)
    summary["rows"] = pooled_rows(results)
    summary["shipped"] = ship(cfgs, args) if args.ship else []
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    print(markdown_table(markdown_rows(summary["rows"])))
    print(f"written: {', '.join(map(str, paths.values()))}; shipped: {summary['shipped']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
