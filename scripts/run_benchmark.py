"""The real navigation benchmark: train PPO per observation setup, evaluate, ship policies.

    nice -n 5 .venv/bin/python scripts/run_benchmark.py \
        --setups none cv mif-wlstm oracle --densities 3 --eval-densities 3 1 --seeds 0 \
        --steps 200000 --episodes 500 --parallel 2 --out results/benchmark

A thin wrapper of :func:`agents.grid.run_training_grid` (the same as
``crowdnav-mif benchmark --train ...``): train every (setup, density, seed), judge
convergence, benchmark the models and the baselines on held-out pedestrians, ship the best
seed of each setup. Every phase resumes; ``--engine ray [--ray-address ADDR]`` runs the
trainings and cells as Ray tasks (docs/agents.md).
"""

from __future__ import annotations

import argparse
import sys

import yaml

from agents.grid import SETUP_CONFIG, GridOptions, run_training_grid
from crowdnav_mif.engine import ENGINES, Engine


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--setups", nargs="+", default=["none", "cv", "mif-wlstm", "oracle"],
                   choices=list(SETUP_CONFIG))
    p.add_argument("--densities", nargs="+", type=int, default=[3],
                   help="training densities (one run per setup, density and seed)")
    p.add_argument("--eval-densities", nargs="+", type=int, default=None,
                   help="densities every model is evaluated at (default: its own)")
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--steps", type=int, default=None,
                   help="env steps per training run (default: each setup's config)")
    p.add_argument("--envs", type=int, default=None,
                   help="envs per training run, in one process (default: the config's layout)")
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
    p.add_argument("--engine", default="local", choices=ENGINES)
    p.add_argument("--ray-address", default=None, metavar="ADDR")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = vars(parse_args(argv))
    engine = Engine(args.pop("engine"), args.pop("ray_address"))
    args["eval_env"] = yaml.safe_load(args["eval_env"]) or {}
    run_training_grid(GridOptions(**args), engine)
    return 0


if __name__ == "__main__":
    sys.exit(main())
