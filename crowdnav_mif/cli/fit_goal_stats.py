"""``crowdnav-mif fit-goal-stats``: refit the MIF's learned time-to-go and goal points."""

from __future__ import annotations

import argparse
from pathlib import Path

from crowdnav_mif.cli.common import CLIError, add_data_flag, add_json_flag, emit_json


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``fit-goal-stats`` command."""
    p = sub.add_parser(
        "fit-goal-stats",
        help="fit the MIF's learned time-to-go and end-point goal sampler on the train split",
        description="Fit crowdnav_mif.predictors.goal_stats on the train split of the project "
        "split; report the time-to-go error on the validation split; write the JSON file "
        "(default: the shipped crowdnav_mif/weights/goal_stats.json) and its card (.md).",
    )
    p.add_argument("--out", default=None, metavar="FILE",
                   help="output JSON (default: the shipped goal_stats.json)")
    p.add_argument("--grid", type=int, default=6, help="histogram cells per region side")
    p.add_argument("--alpha", type=float, default=0.5, help="add-alpha smoothing per cell")
    p.add_argument("--stride", type=int, default=5, help="steps between training cuts")
    add_data_flag(p)
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Handler."""
    from crowdnav_mif.data import load_dataset
    from crowdnav_mif.data.splits import PROJECT_SPLIT, project_split
    from crowdnav_mif.io import git_revision
    from crowdnav_mif.predictors import goal_stats as gs

    if args.grid < 1 or args.alpha <= 0 or args.stride < 1:
        raise CLIError("need --grid >= 1, --alpha > 0 and --stride >= 1")
    split = project_split(load_dataset(args.data).labelled())
    if not split.train or not split.val:
        raise CLIError(f"not enough labelled tracks: {len(split.train)} train, "
                       f"{len(split.val)} val")
    card = {"split": {**PROJECT_SPLIT, "fitted_on": "train", "n_train": len(split.train),
                      "n_val": len(split.val), "n_test": len(split.test)},
            "days": sorted({t.day for t in split.train}), "git": git_revision(short=12)}
    stats = gs.fit_goal_stats(split.train, card, args.grid, args.alpha, args.stride)
    val = gs.evaluate_time_to_go(stats, split.val)
    stats = gs.GoalStats(stats.time_to_go, stats.goals, {**stats.card, "val": val})
    out = Path(args.out) if args.out else gs.default_path()
    digest = stats.save(out)
    out.with_suffix(".md").write_text(gs.card_markdown(stats, digest), encoding="utf-8")
    doc = {"command": "fit-goal-stats", "out": str(out), "sha256": digest, "card": stats.card}
    if args.json:
        emit_json(doc)
    else:
        print(gs.card_markdown(stats, digest))
        print(f"wrote {out} and {out.with_suffix('.md')}")
    return 0
