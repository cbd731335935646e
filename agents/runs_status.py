"""Where each training run of a folder stands: steps, budget, held-out curve, best checkpoint.

Behind ``crowdnav-mif runs-status``. One row per run directory
(``<name>-d<density>-s<seed>``, any folder holding a ``config.json``): the steps reached
(newest checkpoint or final model) and the run's budget (``config.json``), whether it
finished (its final model's metadata ``final.json`` at the budget), the held-out
(train-split) success rate of every evaluation, and the step of the best held-out mean
return (the checkpoint the benchmark uses). Reads only; a run with an unreadable part says
which file.

:func:`keep_files` lists what a later machine needs to resume or benchmark a run (its
config, curve, best model, and the final model of a finished run or the newest checkpoint
of an unfinished one).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.train import judge_convergence, latest_checkpoint, read_curve


def find_runs(folder: Path) -> list[Path]:
    """The run directories (holding a ``config.json``) directly under ``folder``, sorted."""
    if not folder.is_dir():
        return []
    return sorted(d for d in folder.iterdir() if (d / "config.json").is_file())


def _final_steps(run: Path) -> int:
    """Steps of the run's final model by its metadata (``final.json``), 0 without one."""
    path = run / "final.json"
    if not path.is_file():
        return 0
    try:
        return int(json.loads(path.read_text(encoding="utf-8"))["timesteps"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: {type(exc).__name__}: {exc}") from None


def _progress(run: Path) -> tuple[int, int, bool]:
    """(steps, budget, finished) of a run, from its files.

    The steps are the newest checkpoint's, or the final model's (``final.json``) where that
    is more: a run kept without its checkpoints and models (as under ``results/``) still
    reads as finished.
    """
    try:
        cfg = json.loads((run / "config.json").read_text(encoding="utf-8"))
        budget = int(cfg["train"]["total_timesteps"])
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{run / 'config.json'}: {type(exc).__name__}: {exc}") from None
    ckpt = latest_checkpoint(run)
    steps = int(re.search(r"ckpt_(\d+)_steps", ckpt.name).group(1)) if ckpt else 0
    final = _final_steps(run)
    return max(steps, final), budget, final >= budget


def run_status(run: Path) -> dict[str, Any]:
    """The status row of one run directory."""
    steps, budget, finished = _progress(run)
    curve = read_curve(run)
    judged = judge_convergence(curve)
    best = max(curve, key=lambda r: r["mean_return"]) if curve else None
    return {"run": run.name, "steps": steps, "budget": budget, "finished": finished,
            "evals": len(curve),
            "best_at": best["timesteps"] if best else None,
            "best_success": best.get("success_rate") if best else None,
            "last3_success": judged["last_success"],
            "curve": " ".join(f"{r.get('success_rate', float('nan')):.2f}" for r in curve)}


def keep_files(run: Path) -> list[Path]:
    """The files of a run that resuming (``--resume``) and the benchmark read."""
    out = [run / "config.json", run / "eval" / "evaluations.npz",
           run / "best" / "best_model.zip", run / "best" / "best_model.json"]
    if _progress(run)[2]:
        out += [run / "final.zip", run / "final.json"]
    elif (ckpt := latest_checkpoint(run)) is not None:
        out.append(ckpt)
    return [p for p in out if p.is_file()]


def markdown(rows: list[dict[str, Any]]) -> str:
    """The status rows of :func:`run_status` as one Markdown table."""
    lines = ["| run | steps / budget | finished | best held-out return at | its success | "
             "last 3 evals success | held-out success per evaluation |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        bs = "-" if r["best_success"] is None else f"{r['best_success']:.2f}"
        lines.append(f"| {r['run']} | {r['steps']:,} / {r['budget']:,} | "
                     f"{'yes' if r['finished'] else 'no'} | {r['best_at'] or '-'} | {bs} | "
                     f"{r['last3_success']:.2f} | {r['curve']} |")
    return "\n".join(lines)
