"""``crowdnav-mif train | evaluate | benchmark``: PPO agents, baselines and the benchmark.

Thin layer over :mod:`agents.train`, :mod:`agents.evaluate` and :mod:`agents.benchmark`;
heavy imports happen inside the handlers so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crowdnav_mif.cli.common import (
    CLIError,
    ModeHelp,
    add_engine_flags,
    add_json_flag,
    check_names,
    check_number,
    emit_json,
    engine_of,
    json_object,
    markdown_table,
)
from crowdnav_mif.cli.trust import add_trust_flag, check_out, check_predictor_config


def check_predictors(flag: str, names: list[str]) -> None:
    """Raise :class:`CLIError` unless every name resolves to a predictor here.

    A name is a built-in, ``none`` / ``oracle``, an entry point of the group
    ``crowdnav_mif.predictors`` or a ``package.module:Class``; its class is imported now, in
    the parent, so a typo or a broken plug-in fails before any worker starts.
    """
    from crowdnav_mif.predictors import predictor_class, predictor_entry

    for name in names:
        try:
            if predictor_entry(name).has_class:
                predictor_class(name)
        except KeyError as exc:
            raise CLIError(f"{flag}: {exc.args[0]}") from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add the train, evaluate and benchmark commands."""
    _register_train(sub)
    _register_evaluate(sub)
    _register_benchmark(sub)


def _register_train(sub: argparse._SubParsersAction) -> None:
    from crowdnav_mif.agents.config import CONFIG_DIR

    shipped = ", ".join(sorted(f.stem for f in CONFIG_DIR.glob("*.yaml")))
    p = sub.add_parser(
        "train", help="train SB3 PPO from an agent config (YAML)",
        description="Train PPO (MultiInputPolicy) on the forum env. CONFIG is a YAML file or "
        f"a shipped config name ({shipped}).",
    )
    p.add_argument("config", metavar="CONFIG",
                   help=f"a YAML agent config file, or a shipped config name ({shipped})")
    p.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE",
                   help="dotted override, e.g. --set env.density=3 (repeatable)")
    p.add_argument("--seed", type=int, default=None, help="training seed")
    p.add_argument("--density", type=int, default=None, help="env density (x1, x2, x3 ...)")
    p.add_argument("--steps", type=int, default=None, help="total env steps")
    p.add_argument("--envs", type=int, default=None,
                   help="parallel envs (train.n_envs; the vec env is the config's train.vec_env)")
    p.add_argument("--out", default="runs", help="parent of the run directory (default runs)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a run already in the run folder (default: an error)")
    add_trust_flag(p)  # for --resume from checkpoints you made before digests
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(p)
    p.set_defaults(func=_train)


def _register_evaluate(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate", help="evaluate a saved PPO model or a baseline on held-out episodes",
        description="Evaluate MODEL.zip on fixed episode seeds with the env config it carries "
        "(split 'test': held-out pedestrians), or a baseline by name (stay, straight, orca, "
        "mpc; mpc reads the forecasts of --predictor), printing rates with 95% Wilson CIs. A "
        "model saved by crowdnav-mif train (or benchmark --train) is needed: it carries its "
        "env config and observation options, which a zip of rl_zoo3 or plain SB3 does not.",
    )
    p.add_argument("model", metavar="MODEL", help="MODEL.zip or a baseline name")
    p.add_argument("--predictor", default="none",
                   help="forecasts the mpc planner reads (none, cv, oracle, mif-wlstm, ..., an "
                   "installed plug-in's name, or package.module:Class)")
    p.add_argument("--episodes", type=int, default=100,
                   help="held-out episodes, seeds --seed-start onwards (default 100)")
    p.add_argument("--seed-start", type=int, default=0, help="first episode seed")
    p.add_argument("--density", type=int, default=None, help="override the density")
    p.add_argument("--csv", default=None, metavar="PATH", help="write per-episode records")
    add_trust_flag(p)
    add_json_flag(p)
    p.set_defaults(func=_evaluate)


def _register_benchmark(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "benchmark", help="policies x observation modules x seeds x densities",
        description="Evaluate saved PPO models and non-learned baselines on the same held-out "
        "episodes; writes results.md/.csv/.json (with every row paired against --reference), "
        "cells.csv, episodes.csv.gz, why.csv.gz (collisions and near misses) and plots. With "
        "--train: the training grid (train every setup x density x seed, judge convergence, "
        "benchmark, ship the best seed; `benchmark --train --help` lists its flags).",
        add_help=False,
    )
    p.add_argument("-h", "--help", action=ModeHelp, modes={"train": (_TRAIN_HELP, _EVAL_ONLY)},
                   help="show this help message and exit (after --train: the training "
                   "grid's)")
    p.add_argument("--models", nargs="*", default=None, metavar="PATH",
                   help="model zips, or folders searched for *.zip: of a training run folder only "
                   "its best/best_model.zip (else final.zip), never checkpoints/ (default: "
                   "shipped policies)")
    p.add_argument("--baselines", nargs="*", default=["stay", "straight", "orca"],
                   metavar="BASELINE",
                   help="non-learned policies, one row each: stay, straight, orca, random "
                   "(default: stay straight orca; the flag alone: none; mpc rows: --planners)")
    p.add_argument("--planners", nargs="*", default=[], metavar="PREDICTOR",
                   help="one mpc row per predictor whose forecasts it reads (none, cv, oracle, "
                   "lstm, mif-ilm, mif-wlstm, ..., an installed plug-in's name from the entry-"
                   "point group crowdnav_mif.predictors, or package.module:Class)")
    p.add_argument("--forecast-mode", default="auto", choices=["auto", "cached", "online"],
                   help="how planner cells get forecasts (online: no day cache is built; for "
                   "slow predictors on a few episodes)")
    p.add_argument("--online-forecasts", nargs="*", default=[], metavar="PREDICTOR",
                   help="planner cells of these predictors use online forecasts, whatever "
                   "--forecast-mode says")
    p.add_argument("--predictor-config", action="append", default=[], metavar="PRED=JSON",
                   help="predictor config of the planner cells of PRED, e.g. "
                   "'mif-wlstm={\"goal_slots\": 1}' (repeatable; default: its defaults)")
    p.add_argument("--pedestrians", default="replay", choices=["replay", "reactive"],
                   help="replayed pedestrians (default) or reactive ones that yield to the "
                   "robot (env config 'pedestrians')")
    p.add_argument("--densities", nargs="+", type=int, default=None,
                   help="densities (default 1 3; with --train: training densities, default 3)")
    p.add_argument("--episodes", type=int, default=None,
                   help="episodes per cell (default 100; with --train 500)")
    p.add_argument("--seed-start", type=int, default=0,
                   help="first episode seed of every cell (default 0)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes, or CPUs of the local Ray (default: cores)")
    p.add_argument("--trajectories", type=int, default=1, help="episodes to plot per cell")
    p.add_argument("--env-id", default="CrowdNavForum-v0", help="env of the baselines")
    p.add_argument("--all-densities", action="store_true",
                   help="evaluate each model at every density, not only its training one")
    p.add_argument("--chunk", type=int, default=None, metavar="N",
                   help="run each cell as cells of N episodes (slow cells keep finished parts)")
    p.add_argument("--out", default=None,
                   help="output folder (default benchmark_out; with --train results/benchmark)")
    p.add_argument("--cache", default=None, metavar="DIR",
                   help="finished cells are written here and reused (default: OUT/cells)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the results of another grid in --out (default: an error)")
    add_trust_flag(p)
    p.add_argument("--reference", default=None, metavar="ROW",
                   help="the row every row is paired against in the outputs (exact McNemar p, "
                   "paired bootstrap interval; default: mpc + cv)")
    p.add_argument("--sweep", action="store_true",
                   help="the standard table (agents.benchmark.SWEEP): x1 x3 x6 x10, 500 "
                   "episodes at x1/x3 and 1000 at x6/x10, planners none cv lm lstm mif-ilm "
                   "mif-wlstm oracle, stay straight orca and the shipped policies at every "
                   "density, in chunks of 50 (resumable) into results/benchmark/sweep; "
                   "--densities, --episodes, --planners, --chunk and --out narrow or move it")
    add_engine_flags(p)
    _register_training_grid(p)
    add_json_flag(p)
    p.set_defaults(func=_benchmark)


#: ``benchmark --train --help``: what the training grid does
_TRAIN_HELP = (
    "The training grid (agents.grid): train every setup x density x seed (--setups, "
    "--densities, --seeds; each run as `crowdnav-mif train` would), judge convergence on "
    "the held-out curves, benchmark each run's best model (--final: its final one) beside "
    "the baselines on the same held-out episodes (--eval-densities, --episodes), and copy "
    "the best seed of each setup to --ship. Every phase resumes: finished runs and cells are "
    "reused. Defaults with --train: --densities 3, --episodes 500, --out results/benchmark, "
    "--workers: the cores."
)
#: flags of the training grid only: dest -> default
_TRAIN_ONLY = {"setups": None, "seeds": [0], "steps": None, "envs": None, "assign": [],
               "runs": "runs/benchmark", "ship": "agents/policies", "eval_densities": None,
               "eval_env": "{}", "skip_train": False, "train_only": False, "final": False}
#: flags of the evaluation-only benchmark: dest -> default
_EVAL_ONLY = {"models": None, "planners": [], "forecast_mode": "auto", "online_forecasts": [],
              "predictor_config": [], "pedestrians": "replay", "seed_start": 0,
              "trajectories": 1, "all_densities": False, "chunk": None, "cache": None,
              "overwrite": False, "reference": None, "sweep": False}


def _register_training_grid(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("training grid (--train; agents.grid)")
    g.add_argument("--train", action="store_true",
                   help="train every setup x density x seed, then benchmark and ship")
    g.add_argument("--setups", nargs="+", default=None, metavar="SETUP",
                   help="setups to train, names of agents.grid.SETUP_CONFIG (default: none cv "
                   "mif-wlstm oracle)")
    g.add_argument("--seeds", nargs="+", type=int, default=[0], help="training seeds")
    g.add_argument("--steps", type=int, default=None,
                   help="env steps per training run (default: each setup's config)")
    g.add_argument("--envs", type=int, default=None,
                   help="envs per training run, in one process (default: the config's layout)")
    g.add_argument("--set", dest="assign", action="append", default=[], metavar="KEY=VALUE",
                   help="extra config override of every run (repeatable)")
    g.add_argument("--runs", default="runs/benchmark", help="training run directories")
    g.add_argument("--ship", default="agents/policies",
                   help="where the best seeds are copied ('' : not shipped)")
    g.add_argument("--eval-densities", nargs="+", type=int, default=None,
                   help="densities every model is evaluated at (default: its own)")
    g.add_argument("--eval-env", default="{}", metavar="YAML",
                   help="env overrides of every evaluation cell, e.g. '{days: [24Aug]}'")
    g.add_argument("--skip-train", action="store_true", help="only evaluate existing runs")
    g.add_argument("--train-only", action="store_true", help="stop after training")
    g.add_argument("--final", action="store_true", help="evaluate final, not best, models")


def _train(args: argparse.Namespace) -> int:
    import sys

    from crowdnav_mif.agents.config import load_agent_config
    from crowdnav_mif.agents.train import TrainingInterrupted, train

    assign = list(args.assign)
    for key, val in (("seed", args.seed), ("env.density", args.density),
                     ("train.total_timesteps", args.steps), ("train.n_envs", args.envs)):
        if val is not None:
            assign.append(f"{key}={val}")
    if args.no_progress or args.json:
        assign.append("train.progress_bar=false")
    cfg = load_agent_config(args.config, assignments=assign)
    try:
        res = train(cfg, out_dir=args.out, resume=args.resume, overwrite=args.overwrite)
    except TrainingInterrupted as exc:
        print(f"crowdnav-mif train: {exc}", file=sys.stderr)
        return 130
    doc = {"run_dir": str(res.run_dir), "final_model": str(res.final_model),
           "best_model": str(res.best_model) if res.best_model else None,
           "timesteps": res.timesteps, "wall_s": round(res.wall_s, 1),
           "steps_per_s": round(res.steps_per_s, 1), "curve": res.curve,
           "resumed_from": str(res.resumed_from) if res.resumed_from else None,
           "notes": res.notes, "data_source": res.data_source}
    if args.json:
        emit_json(doc)
        return 0
    print(f"trained {res.timesteps} steps in {res.wall_s:.0f} s ({res.steps_per_s:.0f} steps/s)"
          f" on the {res.data_source or 'n/a'} crowd")
    print(f"final model: {res.final_model}\nbest model:  {res.best_model}")
    if res.curve:
        print(markdown_table(res.curve))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from crowdnav_mif.agents.evaluate import evaluate_model
    from crowdnav_mif.agents.stats import RATE_KEYS, summarize, summary_row

    check_number("--episodes", args.episodes, 1)
    check_number("--seed-start", args.seed_start, 0)
    check_number("--density", args.density, 1)
    check_predictors("--predictor", [args.predictor])
    if not Path(args.model).is_file():
        rows, meta = _evaluate_baseline(args)
    else:
        over = {"density": args.density} if args.density is not None else None
        recs, meta = evaluate_model(args.model, args.episodes, args.seed_start, over,
                                    progress=not args.json)
        rows = [r.as_row() for r in recs]
    summary = summarize(rows)
    if args.csv:
        from crowdnav_mif.io import write_csv

        write_csv(args.csv, rows)
    if args.json:
        emit_json({"model": args.model, "git_revision": meta.get("git_revision"),
                   "seed": meta.get("seed"), "data_source": meta.get("eval_data_source"),
                   "trained_on": meta.get("data_source"), "summary": summary_row(summary)})
        return 0
    table = [{"metric": k, "value [95% CI]": e.fmt(percent=k in RATE_KEYS), "n": e.n}
             for k, e in summary.items()]
    print(f"{args.model}: {len(rows)} episodes (seeds {args.seed_start}.."
          f"{args.seed_start + len(rows) - 1}), git {meta.get('git_revision')}; "
          f"crowd: {meta.get('eval_data_source') or 'n/a'}")
    print(markdown_table(table))
    return 0


def _evaluate_baseline(args: argparse.Namespace) -> tuple[list[dict[str, Any]], dict]:
    from crowdnav_mif.agents.baselines import BASELINES
    from crowdnav_mif.agents.benchmark import baseline_cell, planner_cell, run_cell

    if args.model.endswith(".zip"):
        raise CLIError(f"no model file at {args.model}")
    if args.model not in BASELINES:
        raise CLIError(f"no model file at {args.model} and no baseline of that name "
                       f"(known: {', '.join(BASELINES)})")
    from crowdnav_mif.agents.config import env_density

    density = args.density or env_density({})
    if args.model == "mpc":
        cell = planner_cell(args.predictor, density, args.episodes, seed_start=args.seed_start)
    else:
        cell = baseline_cell(args.model, density, args.episodes, seed_start=args.seed_start)
    from crowdnav_mif.io import git_revision

    records = run_cell(cell)["records"]
    crowd = records[0].get("data_source") if records else None
    return records, {"git_revision": git_revision(), "seed": None, "eval_data_source": crowd}


def _forecast_env(args: argparse.Namespace, predictor: str) -> dict[str, Any]:
    """Env overrides of a planner cell: its forecast mode (none for "auto")."""
    mode = "online" if predictor in args.online_forecasts else args.forecast_mode
    obs: dict[str, Any] = {} if mode == "auto" else {"forecast_mode": mode}
    for item in args.predictor_config:
        name, sep, text = item.partition("=")
        if not sep:
            raise CLIError(f"--predictor-config wants PRED=JSON, got {item!r}")
        if name != predictor:
            continue
        cfg = json_object(f"--predictor-config {name}", text)
        check_predictor_config(name, cfg)
        obs["predictor_config"] = cfg
    return {"observation": obs} if obs else {}


def _run_models(zips: list[Path]) -> list[Path]:
    """The zips of a folder search, one per training run.

    A run's checkpoints/ are skipped, and its final.zip when it has best/best_model.zip (the
    model the grid benchmarks).
    """
    out = []
    for z in zips:
        if z.parent.name == "checkpoints":
            continue
        if z.name == "final.zip" and (z.parent / "best" / "best_model.zip").is_file():
            continue
        out.append(z)
    return out


def _find_models(paths: list[str] | None) -> list[Path]:
    from crowdnav_mif.agents.artifact import PolicyLoadError, read_metadata
    from crowdnav_mif.agents.demo import POLICY_DIR

    if paths is None:
        paths = [str(POLICY_DIR)]
    found: list[Path] = []
    for p in map(Path, paths):
        cand = _run_models(sorted(p.rglob("*.zip"))) if p.is_dir() else [p]
        for c in cand:
            try:
                read_metadata(c)
            except PolicyLoadError as exc:  # a torn policy is an error, never skipped
                raise CLIError(str(exc)) from exc
            except (ValueError, FileNotFoundError) as exc:  # a zip that is not a policy
                if not p.is_dir():
                    raise CLIError(str(exc)) from exc
                continue
            found.append(c)
    return found


def _check_benchmark(args: argparse.Namespace) -> None:
    """The benchmark's arguments, checked before any cell or worker starts."""
    from crowdnav_mif.agents.baselines import BASELINES

    check_names("--baselines", args.baselines, BASELINES)
    check_predictors("--planners", args.planners)
    check_predictors("--online-forecasts", args.online_forecasts)
    for d in args.densities:
        check_number("--densities", d, 1)
    check_number("--episodes", args.episodes, 1)
    check_number("--seed-start", args.seed_start, 0)
    check_number("--workers", args.workers, 1)
    check_number("--trajectories", args.trajectories, 0)
    check_number("--chunk", args.chunk, 1)
    for item in args.predictor_config:
        name = item.partition("=")[0]
        if name not in args.planners:
            raise CLIError(f"--predictor-config {name}: no planner row of that predictor "
                           f"(--planners: {' '.join(args.planners) or 'none'})")
        _forecast_env(args, name)  # JSON errors now, not in a worker


def _check_mode(args: argparse.Namespace) -> None:
    """Flags of one mode given in the other are errors, not silently ignored."""
    wrong = _EVAL_ONLY if args.train else _TRAIN_ONLY
    for dest, default in wrong.items():
        if getattr(args, dest) != default:
            flag = "--" + {"assign": "set"}.get(dest, dest).replace("_", "-")
            raise CLIError(f"{flag} {'does not apply to' if args.train else 'needs'} --train")


def _benchmark(args: argparse.Namespace) -> int:
    _check_mode(args)
    if args.train:
        return _training_grid(args)
    if args.sweep:
        _apply_sweep(args)
    args.densities = [1, 3] if args.densities is None else args.densities
    args.episodes = 100 if args.episodes is None else args.episodes
    args.out = "benchmark_out" if args.out is None else args.out
    _check_benchmark(args)
    engine = engine_of(args)
    from crowdnav_mif.agents.benchmark import (
        baseline_cell,
        markdown_rows,
        model_cell,
        planner_cell,
        pooled_rows,
        run_grid,
        split_cell,
        write_outputs,
    )

    cells: list[dict[str, Any]] = []
    peds = {"pedestrians": args.pedestrians} if args.pedestrians != "replay" else {}
    n_eps = getattr(args, "episodes_by_density", {})
    for d in args.densities:
        n = n_eps.get(d, args.episodes)
        cells += [baseline_cell(b, d, n, args.env_id, env=peds, seed_start=args.seed_start,
                                record_trajectories=args.trajectories) for b in args.baselines]
        cells += [planner_cell(p, d, n, args.env_id, env={**_forecast_env(args, p), **peds},
                               seed_start=args.seed_start, record_trajectories=args.trajectories)
                  for p in args.planners]
    for m in _find_models(args.models):
        for d in args.densities:
            c = model_cell(m, n_eps.get(d, args.episodes), d if args.all_densities else None,
                           args.seed_start, env=peds, record_trajectories=args.trajectories)
            if args.all_densities or c["density"] == d:
                cells.append(c)
    if args.reference is not None and args.reference not in {c["label"] for c in cells}:
        raise CLIError(f"--reference '{args.reference}': no such row (rows: "
                       f"{', '.join(dict.fromkeys(c['label'] for c in cells))})")
    if not cells:
        raise CLIError("nothing to benchmark: no models found and no baselines given")
    if args.chunk:
        if args.chunk < 1:
            raise CLIError(f"--chunk must be >= 1, got {args.chunk}")
        parts = [part for c in cells for part in split_cell(c, args.chunk)]
        # chunk by chunk across the rows, so that a stopped grid has the same seeds in each
        cells = sorted(parts, key=lambda c: c["episodes"]["start"])
    check_out(args.out, cells, args.cache, args.overwrite)
    results = run_grid(cells, args.workers, progress=not args.json,
                       cache=args.cache or Path(args.out) / "cells", engine=engine)
    paths = write_outputs(results, args.out, args.reference)
    pooled = pooled_rows(results)
    if args.json:
        emit_json({"rows": pooled, "files": {k: str(v) for k, v in paths.items()}})
        return 0
    print(markdown_table(markdown_rows(pooled)))
    print(f"\nwritten: {', '.join(str(v) for v in paths.values())}")
    return 0


def _apply_sweep(args: argparse.Namespace) -> None:
    """``--sweep``: :data:`agents.benchmark.SWEEP`, narrowed by the flags given with it."""
    from crowdnav_mif.agents.benchmark import SWEEP

    args.densities = list(SWEEP["densities"]) if args.densities is None else args.densities
    args.episodes_by_density = {d: args.episodes or SWEEP["episodes"].get(d, 1000)
                                for d in args.densities}
    args.episodes = max(args.episodes_by_density.values())
    args.planners = args.planners or list(SWEEP["planners"])
    args.all_densities = True
    args.chunk = args.chunk or SWEEP["chunk"]
    args.out = args.out or SWEEP["out"]


def _training_grid(args: argparse.Namespace) -> int:
    """``benchmark --train``: :func:`agents.grid.run_training_grid` from the flags."""
    import os
    import sys

    import yaml

    from crowdnav_mif.agents.grid import GridOptions, run_training_grid

    try:
        eval_env = yaml.safe_load(args.eval_env) or {}
    except yaml.YAMLError as exc:
        raise CLIError(f"--eval-env is not YAML: {exc}") from None
    opts = GridOptions(
        setups=GridOptions().setups if args.setups is None else args.setups,
        densities=[3] if args.densities is None else args.densities,
        eval_densities=args.eval_densities, seeds=args.seeds, steps=args.steps,
        envs=args.envs, assign=args.assign,
        episodes=500 if args.episodes is None else args.episodes,
        baselines=args.baselines, env_id=args.env_id,
        parallel=(os.cpu_count() or 1) if args.workers is None else args.workers,
        runs=args.runs,
        out="results/benchmark" if args.out is None else args.out, ship=args.ship,
        eval_env=eval_env,
        skip_train=args.skip_train, train_only=args.train_only, final=args.final)
    from crowdnav_mif.agents.baselines import BASELINES

    check_names("--baselines", args.baselines, BASELINES)
    try:
        opts.check()
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    engine = engine_of(args)
    say = (lambda line: print(line, file=sys.stderr, flush=True)) if args.json else None
    summary = run_training_grid(opts, engine, progress=not args.json, say=say)
    if args.json:
        emit_json(summary)
    return 0
