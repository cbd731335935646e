"""``crowdnav-mif runs-status | forecast-swap | ship-weights``: work on finished training runs.

Thin layer over :mod:`agents.runs_status`, :mod:`agents.forecast_swap` and
:mod:`crowdnav_mif.predictors.shipping`; heavy imports happen inside the handlers so
``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from crowdnav_mif.cli.common import (
    CLIError,
    add_data_flag,
    add_json_flag,
    check_names,
    check_number,
    emit_json,
    env_predictor_names,
)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the runs-status, forecast-swap and ship-weights commands."""
    _register_runs_status(sub)
    _register_forecast_swap(sub)
    _register_ship_weights(sub)


def _register_runs_status(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "runs-status", help="where each PPO training run of a folder stands",
        description="One row per training run directory of FOLDER (each holding a "
        "config.json, as `crowdnav-mif train --out FOLDER` writes them): the steps reached "
        "(newest checkpoint or final model) and the budget, whether it finished, the step of "
        "the best held-out "
        "mean return (the model the benchmark uses) and the held-out success of every "
        "evaluation. Reads only. Default output: one JSON line per run.",
    )
    p.add_argument("folder", metavar="FOLDER", type=Path,
                   help="parent of the run directories, e.g. runs or results/training")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--markdown", action="store_true", help="print one Markdown table")
    fmt.add_argument("--files", action="store_true",
                     help="list the files needed to resume or benchmark each run (config, "
                     "curve, best model; the final model of a finished run, else the newest "
                     "checkpoint)")
    p.set_defaults(func=_runs_status)


def _register_forecast_swap(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "forecast-swap", help="evaluate forecast policies with another forecast in their "
        "observation",
        description="The forecast-swap ablation: each saved forecast policy is evaluated on "
        "the same held-out episodes with the forecast in its observation coming from "
        "another source: 'own' (its training predictor), 'held' (every pedestrian held in "
        "place) or a predictor name (cv, mif-wlstm, oracle, ...). Each row is paired with the "
        "policy's own row (McNemar's exact test). Finished cells are kept in OUT/cells and "
        "reused; the tables are OUT/results.md and OUT/results.csv.",
    )
    p.add_argument("models", nargs="+", type=Path, metavar="MODEL",
                   help="saved forecast policies (.zip)")
    p.add_argument("--sources", nargs="+", default=["own", "held", "cv", "mif-wlstm", "oracle"],
                   metavar="SOURCE",
                   help="own, held, or predictor names (default: own held cv mif-wlstm oracle)")
    p.add_argument("--density", type=int, default=3, help="env density (default 3)")
    p.add_argument("--episodes", type=int, default=500,
                   help="held-out episodes per cell (default 500)")
    p.add_argument("--seed-start", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    p.add_argument("--out", type=Path, default=Path("swap_out"),
                   help="output folder (default swap_out)")
    add_json_flag(p)
    p.set_defaults(func=_forecast_swap)


def _register_ship_weights(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ship-weights", help="ship the better checkpoint of each trained predictor",
        description="For each predictor trained under RUNS (RUNS/NAME/best.pt and last.pt, "
        "as `crowdnav-mif train-wlstm/train-lstm/train-ilstm --out RUNS` writes them), "
        "evaluate both checkpoints on the validation split, write the one with the lower "
        "validation loss to DEST/NAME.pt with the fresh metrics in its card, and rebuild "
        "DEST/model_card.json and .md. Never touches the test split.",
    )
    p.add_argument("--runs", type=Path, required=True, metavar="RUNS",
                   help="folder of the predictor training runs")
    p.add_argument("--dest", type=Path, required=True, metavar="DEST",
                   help="weights folder to write, e.g. crowdnav_mif/weights")
    p.add_argument("--names", nargs="+", default=None, metavar="NAME",
                   help="models to ship: wlstm_0, wlstm_25, wlstm_50, wlstm_75, lstm, ilstm "
                   "(default: every one found under RUNS)")
    p.add_argument("--days", default=None,
                   help="comma-separated day labels (default: all); as in training")
    p.add_argument("--synthetic", action="store_true",
                   help="validate on the synthetic day, as `train-* --synthetic`")
    p.add_argument("--max-tracks", type=int, default=None,
                   help="the train-track cap the models were trained with, which also "
                   "caps the validation split (default: none)")
    p.add_argument("--seed", type=int, default=0,
                   help="the synthetic day's seed, as in training (default 0)")
    add_data_flag(p)
    add_json_flag(p)
    p.set_defaults(func=_ship_weights)


def _runs_status(args: argparse.Namespace) -> int:
    from crowdnav_mif.agents.runs_status import find_runs, keep_files, markdown, run_status

    runs = find_runs(args.folder)
    if not runs:
        raise CLIError(f"no run directories (with config.json) in {args.folder}")
    if args.files:
        for r in runs:
            for f in keep_files(r):
                print(f)
        return 0
    rows = [run_status(r) for r in runs]
    if args.markdown:
        print(markdown(rows))
    else:
        for r in rows:
            print(json.dumps(r))
    return 0


def _forecast_swap(args: argparse.Namespace) -> int:
    from crowdnav_mif.agents.forecast_swap import run_swap

    check_number("--density", args.density, 1)
    check_number("--episodes", args.episodes, 1)
    check_number("--seed-start", args.seed_start, 0)
    check_number("--workers", args.workers, 1)
    check_names("--sources", [s for s in args.sources if s not in ("own", "held")],
                env_predictor_names())
    res = run_swap(args.models, args.sources, args.out, args.density, args.episodes,
                   args.seed_start, args.workers,
                   say=lambda line: print(line, file=sys.stderr, flush=True))
    if args.json:
        emit_json({"rows": res.rows, "reused": res.reused, "ran": res.ran,
                   "files": [str(args.out / "results.md"), str(args.out / "results.csv")]})
    else:
        print(res.text)
    return 0


def _ship_weights(args: argparse.Namespace) -> int:
    from crowdnav_mif.predictors.shipping import ship_all
    from crowdnav_mif.predictors.weights import SHIPPED

    names = list(SHIPPED) if args.names is None else args.names
    check_names("--names", names, SHIPPED)
    check_number("--max-tracks", args.max_tracks, 1)
    rows = ship_all(args.runs, args.dest, names, args.data, args.days, args.synthetic,
                    args.max_tracks, args.seed)
    if args.json:
        emit_json(rows)
    else:
        from crowdnav_mif.cli.common import markdown_table

        print(markdown_table(rows))
        print(f"\nwritten: {args.dest}/ (model_card.json, model_card.md)")
    return 0
