"""``crowdnav-mif eval-predictors``: paper Tables I-III, long horizon and figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from crowdnav_mif.cli.common import (
    CLIError,
    add_data_flag,
    add_json_flag,
    check_names,
    check_number,
    emit_json,
)


def _floats(s: str) -> tuple[float, ...]:
    return tuple(float(v) for v in s.split(",") if v)


def _words(s: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in s.split(",") if v.strip())


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``eval-predictors`` command."""
    p = sub.add_parser(
        "eval-predictors",
        help="evaluate CV/LM/LSTM/ILM/WLSTM and MIF-ILM/MIF-WLSTM on the test split",
        description="Paper Tables I-III, long-horizon table and figures (markdown, CSV, PNG, "
        "results.json) on the labelled tracks of the test split of the project split (the "
        "environment's: every 5th 120 s block of a day is test; val is 10 % of the rest).",
    )
    p.add_argument("--out", default="eval_out", help="output directory (default: eval_out)")
    p.add_argument("--split", default="test", choices=("test", "val"),
                   help="split to evaluate (val for development; default: test)")
    p.add_argument("--max-tracks", type=int, default=None, metavar="N",
                   help="only the first N tracks of the split (quick runs)")
    p.add_argument("--seed", type=int, default=0, help="seed of the predictors' Generators")
    p.add_argument("--models", type=_words, default=("ilm", "wlstm"),
                   help="MIF motion models, comma-separated (default: ilm,wlstm)")
    p.add_argument("--taus", type=_floats, default=(1.0, 10.0), help="MIF tau values")
    p.add_argument("--imm", type=_words, default=("on", "off"),
                   help="mutation settings: on,off (default both)")
    p.add_argument("--baselines", type=_words, default=("cv", "lm", "lstm"),
                   help="single-sample baselines on the same windows")
    p.add_argument("--parts", type=_words, default=("table3", "filter", "figures"),
                   help="table3,filter,figures (default: all)")
    p.add_argument("--concurrency", type=int, default=64, help="tracks replayed at once")
    p.add_argument("--stride", type=int, default=10, help="steps between windows of a track")
    p.add_argument("--goal-slots", type=int, default=None,
                   help="MIF goal samples per intention in forecasts (default: predictor's)")
    p.add_argument("--filter-goal-slots", type=int, default=None,
                   help="MIF goal samples per intention in the filter (default: predictor's)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    p.add_argument("--workers", type=int, default=2,
                   help="processes for the filtering part (default 2; 1 = in-process)")
    p.add_argument("--wlstm-weights", default=None, metavar="DIR",
                   help="directory with wlstm_{0,25,50,75}.pt (default: the shipped weights)")
    p.add_argument("--algorithm", default=None, choices=("paper", "tuned"),
                   help="MIF algorithm: paper (Algorithm 2 as published: Tables I-III) or "
                   "tuned (learned time-to-go, empirical goals, CV anchoring); default: the "
                   "predictor's (mif-wlstm: tuned, mif-ilm: paper)")
    p.add_argument("--time-to-go", default=None, choices=("heuristic", "learned"),
                   help="override the algorithm's time-to-go")
    p.add_argument("--goal-sampling", default=None, choices=("uniform", "empirical"),
                   help="override the algorithm's goal sampling")
    p.add_argument("--anchor-steps", type=int, default=None, metavar="N",
                   help="override the algorithm's CV anchoring [steps] (0 = off)")
    p.add_argument("--spread", default=None,
                   choices=("none", "scale", "residual", "distance"),
                   help="override the algorithm's sample calibration (docs/mif.md, "
                   "'Calibrated samples')")
    p.add_argument("--mif-config", default=None, metavar="JSON",
                   help="further MIF config for every MIF variant, a JSON object of "
                   "make_predictor keys (e.g. '{\"backward_window\": 5}'); the flags above "
                   "win over it")
    p.add_argument("--planner-horizons", action="store_true",
                   help="also score 1, 3 and 4 s, and NLL at 1-5 s (NLL is the costly metric)")
    p.add_argument("--chunks", type=int, default=1, metavar="N",
                   help="resumable: the filtering part in N interleaved chunks of the tracks, "
                   "each saved under OUT/chunks/ when done; a rerun reuses them (default 1)")
    p.add_argument("--chunk-limit", type=int, default=None, metavar="K",
                   help="tables from the first K chunks only (a partial result, so labelled)")
    add_data_flag(p)
    add_json_flag(p)
    p.set_defaults(func=run)


def _mif_config(text: str | None, models: tuple[str, ...]) -> dict:
    """``--mif-config``: a JSON object whose keys every selected MIF predictor knows."""
    if text is None:
        return {}
    from crowdnav_mif.cli.common import json_object
    from crowdnav_mif.cli.trust import check_predictor_config

    cfg = json_object("--mif-config", text)
    for key in ("tau", "p_mutation", "nti", "motion", "motion_model"):
        if key in cfg:
            raise CLIError(f"--mif-config: key {key!r} is set by the evaluation "
                           "(--taus, --imm, its NTI subsets, --models)")
    for model in models:
        check_predictor_config(f"mif-{model}", cfg, "--mif-config")
    return cfg


def run(args: argparse.Namespace) -> int:
    """Handler."""
    from crowdnav_mif.evaluation.pipeline import EvalConfig, run_all
    from crowdnav_mif.predictors.base import available_predictors

    check_names("--models", args.models, ("ilm", "wlstm"))
    check_names("--baselines", args.baselines, available_predictors())
    for t in args.taus:
        check_number("--taus", t, 0.0, low_ok=False)
    for flag, val in (("--concurrency", args.concurrency), ("--stride", args.stride),
                      ("--threads", args.threads), ("--workers", args.workers),
                      ("--goal-slots", args.goal_slots), ("--chunks", args.chunks),
                      ("--chunk-limit", args.chunk_limit),
                      ("--filter-goal-slots", args.filter_goal_slots)):
        check_number(flag, val, 1)
    if not args.models and not args.baselines:
        raise CLIError("nothing to evaluate: --models and --baselines are both empty")
    bad = set(args.parts) - {"table3", "filter", "figures"}
    if bad:
        raise CLIError(f"unknown part(s): {', '.join(sorted(bad))}")
    if set(args.imm) - {"on", "off"}:
        raise CLIError("--imm takes on,off")
    if args.anchor_steps is not None and args.anchor_steps < 0:
        raise CLIError("--anchor-steps must be >= 0")
    if args.max_tracks is not None and args.max_tracks < 1:
        raise CLIError("--max-tracks must be >= 1")
    extra = _mif_config(args.mif_config, args.models)
    cfg = EvalConfig(
        split=args.split, max_tracks=args.max_tracks, seed=args.seed, models=args.models,
        taus=args.taus, imm=tuple(v == "on" for v in args.imm), baselines=args.baselines,
        parts=args.parts, concurrency=args.concurrency, stride=args.stride,
        goal_slots=args.goal_slots, filter_goal_slots=args.filter_goal_slots,
        threads=args.threads, workers=args.workers, wlstm_weights=args.wlstm_weights,
        mif_options=extra | {k: v for k, v in (
            ("algorithm", args.algorithm), ("time_to_go", args.time_to_go),
            ("goal_sampling", args.goal_sampling), ("anchor_steps", args.anchor_steps),
            ("spread", args.spread))
            if v is not None},
        chunks=args.chunks, chunk_limit=args.chunk_limit,
        planner_horizons=args.planner_horizons,
    )
    doc = run_all(cfg, Path(args.out), args.data)
    if args.json:
        doc.pop("markdown", None)
        emit_json(doc)
    else:
        print(doc["markdown"])
        for n in doc["notes"]:
            print(f"note: {n}")
        print(f"wrote {args.out}/tables.md, *.csv, results.json")
    return 0
