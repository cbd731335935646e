"""The training grid: train every setup x density x seed, judge, benchmark, ship the best seed.

Behind ``crowdnav-mif benchmark --train``. Phases (each
resumable: training resumes from checkpoints, finished runs and cells are reused):

1. train every (setup, density, seed) with :func:`agents.train.train`, one task each on an
   engine of :mod:`crowdnav_mif.engine` (local pool or Ray; each task asks for the CPUs and
   GPU of its config, :func:`training_resources`);
2. judge convergence from each EvalCallback curve (held-out seeds of the train split);
3. benchmark the models (best held-out checkpoint) and the baselines on the same
   held-out-pedestrian episodes (split "test") with :func:`agents.benchmark.run_grid`;
4. ship the best seed of each (setup, density) by its *held-out train-split* score (never by
   test results).

Run directories are ``<runs>/<name>-d<density>-s<seed>`` and benchmark cells are cached in
``<out>/cells``, so a grid interrupted in any phase is continued by running it again.
On Ray the run directories are written by the workers: ``runs`` must be on a filesystem the
driver and every worker share (relative paths resolve in the driver's working directory).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.config import load_agent_config, run_name

from crowdnav_mif.engine import Engine, GridError, Resources, TaskFailure, run_tasks

#: setup name -> shipped agent config (agents/configs/<name>.yaml); add setups here
SETUP_CONFIG: dict[str, str] = {
    "none": "ppo_none", "cv": "ppo_cv", "mif-ilm": "ppo_mif_ilm",
    "mif-wlstm": "ppo_mif_wlstm", "oracle": "ppo_oracle",
    # no forecast in the observation, prediction-aware reward from the oracle (the control)
    "oracle-reward": "ppo_oracle_reward",
    # PPO corrects the forecast-driven planner's velocity (agents.residual)
    "residual-cv": "ppo_residual_cv", "residual-mif-wlstm": "ppo_residual_mif_wlstm",
    # the residual setup's forecast ablation: the planner with no forecast / the true futures
    "residual-none": "ppo_residual_none", "residual-oracle": "ppo_residual_oracle",
    # PPO warm-started by cloning the planner that reads the same forecast, with the
    # planner's costs of its candidate velocities in the observation (agents.bc)
    "bc-none": "ppo_bc_costs_none", "bc-cv": "ppo_bc_costs_cv",
    "bc-mif-wlstm": "ppo_bc_costs_mif_wlstm", "bc-oracle": "ppo_bc_costs_oracle",
    # the same with a privileged critic that reads the planner's costs against the true
    # future (the actor as above: agents.features.PrivilegedCriticPolicy)
    "bc-none-privileged": "ppo_bc_costs_none_privileged",
    "bc-cv-privileged": "ppo_bc_costs_cv_privileged",
    "bc-mif-wlstm-privileged": "ppo_bc_costs_mif_wlstm_privileged",
    # the privileged setup cloned from the planner that reads the true future (a teacher)
    "bc-mif-wlstm-teacher": "ppo_bc_costs_mif_wlstm_teacher",
    # the residual on MPC + mif-wlstm with the planner's costs and the privileged critic
    "residual-bc-mif-wlstm-privileged": "ppo_residual_bc_costs_mif_wlstm_privileged",
}


@dataclass
class GridOptions:
    """Everything a training grid is made of (the flags of ``benchmark --train``).

    Attributes:
        setups: names of :data:`SETUP_CONFIG`.
        densities: training densities (one run per setup, density and seed).
        eval_densities: densities every model is evaluated at (None: its own).
        seeds: training seeds.
        steps: env steps per training run (None: each setup's ``train.total_timesteps``).
        envs: envs per training run, stepped in one process (None: each setup's
            ``train.n_envs`` and ``train.vec_env``).
        assign: extra dotted config overrides of every run (``KEY=VALUE``).
        episodes: benchmark episodes per cell.
        baselines: non-learned baselines benchmarked beside the models.
        env_id: the env of every run and cell.
        parallel: local processes (or CPUs of a local Ray) for training and evaluation.
        runs: parent of the training run directories.
        out: tables, plots and the benchmark's cell cache (``<out>/cells``).
        ship: where the best seeds are copied ("" or None: not shipped).
        eval_env: env overrides of every evaluation cell.
        skip_train: only evaluate existing runs.
        train_only: stop after training.
        final: evaluate final, not best, models.
    """

    setups: list[str] = field(default_factory=lambda: ["none", "cv", "mif-wlstm", "oracle"])
    densities: list[int] = field(default_factory=lambda: [3])
    eval_densities: list[int] | None = None
    seeds: list[int] = field(default_factory=lambda: [0])
    steps: int | None = None
    envs: int | None = None
    assign: list[str] = field(default_factory=list)
    episodes: int = 500
    baselines: list[str] = field(default_factory=lambda: ["stay", "straight", "orca"])
    env_id: str = "CrowdNavForum-v0"
    parallel: int = 2
    runs: str = "runs/benchmark"
    out: str = "results/benchmark"
    ship: str | None = "agents/policies"
    eval_env: dict[str, Any] = field(default_factory=dict)
    skip_train: bool = False
    train_only: bool = False
    final: bool = False

    def check(self) -> None:
        """Raise ValueError naming the first bad option (before any run starts)."""
        unknown = [s for s in self.setups if s not in SETUP_CONFIG]
        if unknown:
            raise ValueError(f"unknown setup '{unknown[0]}' (known: {', '.join(SETUP_CONFIG)})")
        for name in ("steps", "envs", "episodes", "parallel"):
            if getattr(self, name) is not None and int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name, low in (("densities", 1), ("eval_densities", 1), ("seeds", 0)):
            bad = [v for v in getattr(self, name) or [] if int(v) < low]
            if bad:
                raise ValueError(f"{name} must be >= {low}, got {bad[0]}")
        if not isinstance(self.eval_env, dict):
            raise ValueError(f"eval_env must be a mapping, got {self.eval_env!r}")


def configs(opts: GridOptions) -> list[dict[str, Any]]:
    """The resolved agent config of every run, densities first (x3 is the headline)."""
    fixed = [f"env_id={opts.env_id}", "train.progress_bar=false"]
    if opts.steps is not None:  # else each setup's own budget (train.total_timesteps)
        fixed.append(f"train.total_timesteps={opts.steps}")
    if opts.envs is not None:  # else each setup's own layout (train.n_envs, train.vec_env)
        fixed += [f"train.n_envs={opts.envs}", "train.vec_env=dummy"]
    return [load_agent_config(SETUP_CONFIG[setup], assignments=[
        f"env.density={d}", f"seed={s}", *fixed, *opts.assign])
        for d in opts.densities for setup in opts.setups for s in opts.seeds]


def training_resources(task: dict[str, Any]) -> Resources:
    """CPUs and GPU of one training task, from its config.

    One CPU per env process (``subproc``; one in all for ``dummy``) and torch's threads;
    ``ppo.device`` "cuda..." requires a GPU, "auto" takes one when the cluster has any.
    """
    cfg = task["config"]
    tr = cfg["train"]
    procs = {"subproc": int(tr["n_envs"]), "sharded": int(tr.get("n_workers", 2))}.get(
        tr["vec_env"], 1)
    device = str(cfg["ppo"].get("device", "cpu"))
    return Resources(num_cpus=float(max(procs, int(tr.get("torch_threads", 1)))),
                     num_gpus=1.0 if device.startswith("cuda") else 0.0,
                     gpu_if_present=device == "auto")


def finished_steps(cfg: dict[str, Any], runs: str | Path) -> int | None:
    """Steps of a finished run of exactly ``cfg`` (its budget reached), else None.

    A finished run is not trained again: resuming it would re-save (re-stamp) its models,
    whose new digests would change the benchmark cells' keys.
    """
    from crowdnav_mif.agents.artifact import read_metadata

    run = Path(runs) / run_name(cfg)
    try:
        saved = json.loads((run / "config.json").read_text(encoding="utf-8"))
        steps = int(read_metadata(run / "final.zip")["timesteps"])
    except (OSError, ValueError, KeyError):
        return None
    same = saved == json.loads(json.dumps(cfg, default=str))
    return steps if same and steps >= int(cfg["train"]["total_timesteps"]) else None


def train_task(task: dict[str, Any]) -> dict[str, Any]:
    """Train (or resume) one run on a worker; its run directory is under ``task["runs"]``."""
    from crowdnav_mif.agents.train import train

    t0 = time.perf_counter()
    steps = finished_steps(task["config"], task["runs"])
    if steps is not None:
        return {"run": run_name(task["config"]), "timesteps": steps, "wall_s": 0.0,
                "steps_per_s": float("nan"), "total_wall_s": time.perf_counter() - t0,
                "skipped": "finished"}
    res = train(task["config"], out_dir=task["runs"], resume=True)
    return {"run": run_name(task["config"]), "timesteps": res.timesteps, "wall_s": res.wall_s,
            "steps_per_s": res.steps_per_s, "total_wall_s": time.perf_counter() - t0}


def train_all(cfgs: list[dict[str, Any]], opts: GridOptions, engine: Engine | None = None,
              say: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    """Train every config; finished runs are printed as they arrive.

    Raises:
        GridError: some runs failed; the others finished (their checkpoints are kept).
    """
    say = say or _print
    tasks = [{"config": c, "runs": opts.runs} for c in cfgs]
    done, failures = [], []
    with contextlib.closing(run_tasks(train_task, tasks, opts.parallel, engine,
                                      training_resources)) as stream:
        for k, r in stream:
            if isinstance(r, TaskFailure):
                failures.append(dataclasses.replace(r, item=run_name(cfgs[k])))
                continue
            say(f"finished earlier: {r['run']} ({r['timesteps']} steps)" if r.get("skipped")
                else f"trained {r['run']}: {r['timesteps']} steps, {r['wall_s']:.0f} s, "
                f"{r['steps_per_s']:.0f} steps/s")
            done.append(r)
    if failures:
        raise GridError(failures, len(tasks), describe=str, where=f" (runs in {opts.runs})")
    return done


def model_of(cfg: dict[str, Any], opts: GridOptions) -> Path | None:
    """The run's model to benchmark: best held-out checkpoint, else final (None: no model)."""
    from crowdnav_mif.agents.artifact import read_metadata

    run = Path(opts.runs) / run_name(cfg)
    best, final = run / "best" / "best_model.zip", run / "final.zip"
    for p in ([final] if opts.final else [best, final]):
        if p.is_file():
            try:
                read_metadata(p)
                return p
            except ValueError:
                continue
    return None


def convergence_table(cfgs: list[dict[str, Any]], opts: GridOptions) -> list[dict[str, Any]]:
    """One row per run: steps, wall time, the convergence verdict and the success curve."""
    from crowdnav_mif.agents.artifact import read_metadata
    from crowdnav_mif.agents.train import judge_convergence, read_curve

    rows = []
    for c in cfgs:
        run = Path(opts.runs) / run_name(c)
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


def ship(cfgs: list[dict[str, Any]], opts: GridOptions) -> list[str]:
    """Copy the best seed of each (setup, density) by held-out train-split return."""
    from crowdnav_mif.agents.train import read_curve

    groups: dict[tuple[str, int], list[tuple[float, Path]]] = {}
    for c in cfgs:
        m = model_of(c, opts)
        curve = read_curve(Path(opts.runs) / run_name(c))
        if m is None or not curve:
            continue
        score = max(r["mean_return"] for r in curve)
        groups.setdefault((c["name"], int(c["env"]["density"])), []).append((score, m))
    dest = Path(str(opts.ship))
    dest.mkdir(parents=True, exist_ok=True)
    shipped = []
    for (name, d), cands in sorted(groups.items()):
        _, m = max(cands, key=lambda t: t[0])
        target = dest / f"{name}-d{d}.zip"
        shutil.copy(m, target)
        shutil.copy(m.with_suffix(".json"), target.with_suffix(".json"))
        shipped.append(str(target))
    return shipped


def eval_cells(cfgs: list[dict[str, Any]], opts: GridOptions) -> list[dict[str, Any]]:
    """Baseline cells (the runs' env without the forecast module) and one cell per model."""
    from crowdnav_mif.agents.benchmark import baseline_cell, model_cell

    base_env = {k: v for k, v in cfgs[0]["env"].items()
                if k not in ("observation", "density", "split")}
    base_env.update(opts.eval_env)
    eval_d = opts.eval_densities or opts.densities
    cells = [baseline_cell(b, d, opts.episodes, opts.env_id, base_env, record_trajectories=1)
             for d in eval_d for b in opts.baselines]
    models = [m for m in (model_of(c, opts) for c in cfgs) if m is not None]
    if opts.eval_densities:
        return cells + [model_cell(m, opts.episodes, d, env=opts.eval_env,
                                   record_trajectories=1) for d in eval_d for m in models]
    return cells + [model_cell(m, opts.episodes, env=opts.eval_env, record_trajectories=1)
                    for m in models]


def grid_reference(results: list[dict[str, Any]]) -> str:
    """The reference row of a training grid's paired table: ``PPO + none`` when trained."""
    from crowdnav_mif.agents.paired import REFERENCE

    labels = {r["cell"]["label"] for r in results}
    return "PPO + none" if "PPO + none" in labels else REFERENCE


def run_training_grid(opts: GridOptions, engine: Engine | None = None, progress: bool = True,
                      say: Callable[[str], None] | None = None) -> dict[str, Any]:
    """All four phases; writes ``<out>/summary.json`` and returns it.

    ``say`` gets the progress lines and tables (stdout by default). With ``train_only`` the
    summary stops after the training rows and is not written.

    Raises:
        GridError: a run or a benchmark cell failed (the rest finished and were kept).
    """
    from crowdnav_mif.agents.benchmark import markdown_rows, pooled_rows, run_grid, write_outputs
    from crowdnav_mif.agents.plots import plot_curves
    from crowdnav_mif.agents.train import read_curve

    from crowdnav_mif.io import markdown_table

    say = say or _print
    opts.check()
    engine = (engine or Engine()).check()
    cfgs = configs(opts)
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"args": dataclasses.asdict(opts), "engine": engine.name}
    if not opts.skip_train:
        summary["training"] = train_all(cfgs, opts, engine, say)
        if opts.train_only:
            return summary
    conv = convergence_table(cfgs, opts)
    summary["convergence"] = conv
    (out / "convergence.md").write_text(markdown_table(conv) + "\n", encoding="utf-8")
    plot_curves({run_name(c): read_curve(Path(opts.runs) / run_name(c)) for c in cfgs},
                out / "learning_curves.png")
    say(markdown_table(conv))
    t0 = time.perf_counter()
    results = run_grid(eval_cells(cfgs, opts), opts.parallel, progress=progress,
                       cache=out / "cells", engine=engine)
    summary["eval_wall_s"] = time.perf_counter() - t0
    summary["files"] = {k: str(v) for k, v in write_outputs(
        results, out, grid_reference(results)).items()}
    summary["rows"] = pooled_rows(results)
    summary["shipped"] = ship(cfgs, opts) if opts.ship else []
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    say(markdown_table(markdown_rows(summary["rows"])))
    say(f"written: {', '.join(summary['files'].values())}; shipped: {summary['shipped']}")
    return summary


def _print(line: str) -> None:
    print(line, flush=True)
