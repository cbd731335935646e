"""``crowdnav-mif train-wlstm | train-lstm | train-ilstm``: train the learned predictors.

Thin layer over :mod:`crowdnav_mif.predictors.training`; see docs/models.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from crowdnav_mif.cli.common import (
    CLIError,
    add_data_flag,
    add_json_flag,
    check_number,
    emit_json,
    markdown_table,
)

KINDS = {
    "train-wlstm": ("wlstm", "Warp LSTM, the four stage models (0/25/50/75 % observed)"),
    "train-lstm": ("lstm", "displacement LSTM baseline (last 20 observed steps)"),
    "train-ilstm": ("ilstm", "intention-aware LSTM baseline (goal as input each step)"),
}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the three training commands."""
    for cmd, (kind, help_text) in KINDS.items():
        p = subparsers.add_parser(cmd, help=f"train the {help_text}".replace("%", "%%"),
                                  description=(
            f"Train the {help_text} on the train split (the project split of the labelled "
            "tracks, shared with the environment: its test blocks are never seen), "
            "validating every epoch with early stopping."))
        if kind == "wlstm":
            p.add_argument("--stage", default="all", choices=["0", "25", "50", "75", "all"],
                           help="observed percentage of the stage model to train (default all)")
        _add_common(p, kind)
        p.set_defaults(func=_run, kind=kind)


def _add_common(p: argparse.ArgumentParser, kind: str) -> None:
    add_data_flag(p)
    add_json_flag(p)
    p.add_argument("--days", default=None, help="comma-separated day labels (default: all)")
    p.add_argument("--synthetic", action="store_true", help="train on one synthetic day")
    p.add_argument("--epochs", type=int, default=20, help="maximum epochs (default 20)")
    p.add_argument("--batch-size", type=int, default=32, help="tracks per batch (default 32)")
    p.add_argument("--lr", type=float, default=1e-4, help="Adam learning rate (default 1e-4)")
    p.add_argument("--patience", type=int, default=4,
                   help="early stopping: epochs without val improvement (default 4)")
    p.add_argument("--checkpoint-every", type=int, default=1, metavar="N",
                   help="write last.pt every N epochs (and on Ctrl-C; default 1)")
    p.add_argument("--seed", type=int, default=0, help="torch init and batch-order seed")
    p.add_argument("--device", default="auto", help="cpu, cuda, cuda:N or auto (default)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1: more threads on busy cores spin-wait)")
    p.add_argument("--out", default="runs/predictors", metavar="DIR",
                   help="run directory; each model gets DIR/<name>/ (default runs/predictors)")
    p.add_argument("--resume", action="store_true", help="continue from DIR/<name>/last.pt")
    p.add_argument("--export", default=None, metavar="DIR",
                   help="copy the best weights to DIR/<name>.pt and refresh DIR/model_card.*")
    p.add_argument("--max-tracks", type=int, default=None, help="cap train tracks (quick runs)")
    p.add_argument("--max-batches", type=int, default=None, help="cap batches per epoch")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-tensorboard", action="store_true", help="no TensorBoard scalars")
    if kind != "wlstm":
        p.add_argument("--window", type=int, default=20, help="observed steps (default 20)")
        p.add_argument("--horizon", type=int, default=50,
                       help="closed-loop rollout steps in training (default 50)")


def _device(name: str) -> str:
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise CLIError(f"--device {name}: CUDA is not available on this machine")
    return name


def _run(args: argparse.Namespace) -> int:
    import torch

    from crowdnav_mif.predictors import training as tr

    for flag, val, low in (("--epochs", args.epochs, 1), ("--batch-size", args.batch_size, 1),
                           ("--patience", args.patience, 0),
                           ("--checkpoint-every", args.checkpoint_every, 1),
                           ("--threads", args.threads, 1), ("--max-tracks", args.max_tracks, 1),
                           ("--max-batches", args.max_batches, 1), ("--seed", args.seed, 0),
                           ("--window", getattr(args, "window", None), 1),
                           ("--horizon", getattr(args, "horizon", None), 1)):
        check_number(flag, val, low)
    check_number("--lr", args.lr, 0.0, 1.0, low_ok=False)
    torch.set_num_threads(max(1, args.threads))
    cfg = tr.TrainConfig(
        epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, patience=args.patience,
        checkpoint_every=args.checkpoint_every, seed=args.seed, device=_device(args.device),
        max_batches=args.max_batches, progress=not args.no_progress,
        tensorboard=not args.no_tensorboard,
        window=getattr(args, "window", 20), horizon=getattr(args, "horizon", 50),
    )
    split, fields = tr.load_split(args.data, args.days, args.synthetic, args.max_tracks, args.seed)
    if not split.train or not split.val:
        raise CLIError(f"not enough labelled tracks: {len(split.train)} train, "
                       f"{len(split.val)} val")
    stages = [None] if args.kind != "wlstm" else (
        [0, 25, 50, 75] if args.stage == "all" else [int(args.stage)])
    rows = [_train_one(tr, args, cfg, split, fields, s) for s in stages]
    if args.json:
        emit_json({"command": f"train-{args.kind}", "models": rows})
    else:
        print(markdown_table(rows, floatfmt=".4f"))
    return 0


def _train_one(tr, args, cfg, split, fields, stage) -> dict[str, Any]:
    name = f"wlstm_{stage}" if args.kind == "wlstm" else args.kind
    task = tr.make_task(args.kind, stage, split, cfg)
    res = tr.train(task, cfg, Path(args.out) / name, resume=args.resume, card=fields,
                   log=lambda msg: print(msg, file=sys.stderr, flush=True))
    row = {"name": name, "epochs": res.epochs_run, "best_epoch": res.best_epoch,
           "val_loss": res.best_val, "val_aoe": res.metrics.get("val_aoe", float("nan")),
           "val_foe": res.metrics.get("val_foe", float("nan")), "wall_s": round(res.wall_s, 1),
           "best": str(res.best_path)}
    if args.export:
        row["exported"] = str(tr.export_weights(res.best_path, args.export, name))
    return row
