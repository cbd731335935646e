"""Choose each training run's checkpoint by navigation on train-split pedestrians.

docs/agents.md, "Choosing the checkpoint by success". Every checkpoint of each run from
``--from-steps`` on, thinned to one per ``--every`` steps, drives the same ``--episodes``
episodes of the train split (episode seeds from ``--seed-start``, apart from the runs'
EvalCallback seeds and the test seeds 0-999) at ``--density``, beside the planner with
``--planner``'s forecasts on the same episodes. Each run's checkpoint with the most successes
is chosen (ties: fewer at-fault collisions, then the earlier checkpoint). Writes the
benchmark's tables (every checkpoint paired against the planner), ``cells/`` (resumable) and
``selected.json`` (run -> chosen checkpoint, its counts, and the path to pass to
``crowdnav-mif benchmark --models``). The test split is never read.

    CROWDNAV_MIF_DATA=... python scripts/experiments/select_checkpoints.py \
        runs/dense/ppo_residual_bc_costs_mif_wlstm_privileged-d10-s{0,1,2} \
        --density 10 --episodes 400 --from-steps 600000 --every 200000 --out select_out
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.benchmark import (
    markdown_rows,
    model_cell,
    planner_cell,
    pooled_rows,
    run_grid,
    split_cell,
    write_outputs,
)
from crowdnav_mif.agents.train import checkpoints as train_checkpoints

from crowdnav_mif.io import atomic_write, markdown_table

CKPT = re.compile(r"ckpt_(\d+)_steps\.zip$")


def checkpoints(run: Path, from_steps: int, every: int) -> list[tuple[int, Path]]:
    """The run's checkpoints at or after ``from_steps``, at least ``every`` steps apart.

    Args:
        run: a training run folder (holding ``checkpoints/ckpt_<steps>_steps.zip``).
        from_steps: the first step count considered.
        every: the least gap in steps between two kept checkpoints (0: keep all).
    """
    found = [(int(CKPT.search(p.name).group(1)), p) for p in reversed(train_checkpoints(run))]
    if not found:
        sys.exit(f"{run}: no checkpoints/ckpt_<steps>_steps.zip")
    kept: list[tuple[int, Path]] = []
    for steps, path in found:
        if steps >= from_steps and (not kept or steps - kept[-1][0] >= every):
            kept.append((steps, path))
    if not kept:
        sys.exit(f"{run}: no checkpoint at or after {from_steps} steps (newest {found[-1][0]})")
    return kept


def choose(results: list[dict[str, Any]], labels: dict[str, tuple[str, int, Path]]
           ) -> dict[str, dict[str, Any]]:
    """Each run's checkpoint with the most successes (then fewer at-fault, then earlier).

    Args:
        results: the grid's cell results.
        labels: row label -> (run name, steps, checkpoint path).
    """
    counts: dict[str, list[int]] = {}
    for res in results:
        label = res["cell"]["label"]
        if label in labels:
            c = counts.setdefault(label, [0, 0, 0])
            for r in res["records"]:
                c[0] += bool(r["success"])
                c[1] += bool(r.get("at_fault"))
                c[2] += 1
    best: dict[str, dict[str, Any]] = {}
    for label, (run, steps, path) in labels.items():
        ok, fault, n = counts[label]
        row = {"checkpoint": str(path), "steps": steps, "successes": ok, "at_fault": fault,
               "episodes": n}
        cur = best.get(run)
        if cur is None or (-ok, fault, steps) < (-cur["successes"], cur["at_fault"],
                                                 cur["steps"]):
            best[run] = row
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="training run folders")
    ap.add_argument("--density", type=int, default=10)
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--seed-start", type=int, default=2_000_000,
                    help="first episode seed (default apart from EvalCallback's 1,000,000+)")
    ap.add_argument("--from-steps", type=int, default=0)
    ap.add_argument("--every", type=int, default=0, help="least steps between two checkpoints")
    ap.add_argument("--planner", default="mif-wlstm", help="the planner row's predictor")
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    env = {"split": "train"}
    ref = planner_cell(args.planner, args.density, args.episodes, seed_start=args.seed_start,
                       env=env)
    cells = split_cell(ref, args.chunk)
    labels: dict[str, tuple[str, int, Path]] = {}
    for run in args.runs:
        for steps, path in checkpoints(run, args.from_steps, args.every):
            c = model_cell(path, args.episodes, density=args.density,
                           seed_start=args.seed_start, env=env)
            c["label"] = f"{run.name} @ {steps}"
            labels[c["label"]] = (run.name, steps, path)
            cells += split_cell(c, args.chunk)
    print(f"{len(labels)} checkpoints of {len(args.runs)} runs, {args.episodes} train-split "
          f"episodes each at x{args.density}, beside {ref['label']}", flush=True)
    results = run_grid(cells, args.workers, cache=args.out / "cells")
    write_outputs(results, args.out, ref["label"])
    print(markdown_table(markdown_rows(pooled_rows(results))))
    chosen = choose(results, labels)
    with atomic_write(args.out / "selected.json", "w") as fh:
        fh.write(json.dumps(chosen, indent=2) + "\n")
    for run, row in chosen.items():
        print(f"{run}: {row['steps']} steps, {row['successes']}/{row['episodes']} successes, "
              f"{row['at_fault']} at fault -> {row['checkpoint']}")


if __name__ == "__main__":
    main()
