"""MIF configuration ablation on the validation split (docs/mif.md, "Paper and tuned").

Every variant is a predictor config (JSON: name -> make_predictor overrides, ``"base"`` the
registry name, default ``mif-wlstm``); all run on the same windows of the first ``--tracks``
tracks of ``--split`` (tau 10, IMM, NTI 1 unless overridden; forecasts from all particles,
scored on the top-1 subset), and one line per variant gives mean AOE / FOE at 2 s, 5 s and
to the end of the track and IEA top-1 (last window, all windows) and top-3 (last window).

    CROWDNAV_MIF_DATA=... python scripts/experiments/ablate_mif.py --tracks 150 --variants
        '{"lstm": {"base": "lstm"}, "tuned": {}, "paper": {"algorithm": "paper"}}'
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

from crowdnav_mif.evaluation.pipeline import load_split_tracks
from crowdnav_mif.evaluation.windows import WindowSpec, run_filtering_parallel
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.mif import make_motion_model


def build(variants: dict) -> dict:
    """Predictors of the variants; MIF motion models shared (one load per model)."""
    motions, preds = {}, {}
    for name, cfg in variants.items():
        cfg = dict(cfg)
        base = cfg.pop("base", "mif-wlstm")
        if base.startswith("mif-"):
            kind = base.split("-", 1)[1]
            prec = cfg.get("precision") or "fp32"  # both algorithms default to fp32
            if (kind, prec) not in motions:
                motions[kind, prec] = make_motion_model(kind, precision=prec)
            cfg = {"motion": motions[kind, prec], "nti": 34, **cfg}
        preds[name] = make_predictor(base, **cfg)
    return preds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="val", choices=("val", "test", "train"))
    ap.add_argument("--tracks", type=int, default=150, help="first N tracks of the split")
    ap.add_argument("--variants", required=True, help="JSON: name -> predictor overrides")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=None, help="write <out>.json and <out>.md")
    ap.add_argument("--seeds", default="0",
                    help="comma-separated predictor seeds; >1: mean over seeds, and the "
                         "spread (max - min) of AOE 2 s / 5 s and IEA1 final")
    args = ap.parse_args()
    seeds = [int(x) for x in args.seeds.split(",") if x.strip()]
    torch.set_num_threads(1)
    tracks = load_split_tracks(args.split, None, args.tracks)
    preds = build(json.loads(args.variants))
    t0 = time.time()
    runs = [run_filtering_parallel(
        tracks, preds, WindowSpec(ntis=(1,), nll_horizons=()), seed=seed,
        workers=args.workers, progress=lambda k: print(".", end="", file=sys.stderr))
        for seed in seeds]
    per_seed = [_rows(r, preds) for r in runs]
    rows = per_seed[0]
    if len(seeds) > 1:
        rows = []
        for i, row in enumerate(per_seed[0]):
            same = [ps[i] for ps in per_seed]  # this variant under each seed
            agg = {"variant": row["variant"]}
            for k in row:
                if k != "variant":
                    agg[k] = sum(r[k] for r in same) / len(same)
            for k in ("AOE 2 s", "AOE 5 s", "IEA1 final %"):
                agg[f"{k} spread"] = max(r[k] for r in same) - min(r[k] for r in same)
            rows.append(agg)
    run = runs[-1]
    from crowdnav_mif.io import markdown_table

    seeds_txt = f"seeds {args.seeds} (mean; spread = max - min over seeds)" if len(seeds) > 1 \
        else f"seed {seeds[0]}"
    md = (f"{args.split} split, first {args.tracks} tracks: {run.n_tracks} with a window, "
          f"{run.n_windows} windows; {seeds_txt}; {time.time() - t0:.0f} s wall\n\n"
          f"{markdown_table(rows)}\n")
    print(md)
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        doc = {"split": args.split, "tracks": args.tracks, "windows": run.n_windows,
               "seeds": seeds, "variants": json.loads(args.variants), "rows": rows,
               "per_seed": per_seed,
               "predictors": {k: p.cache_key() for k, p in preds.items()}}
        out.with_suffix(".json").write_text(json.dumps(doc, indent=2, default=str),
                                            encoding="utf-8")
        out.with_suffix(".md").write_text(md, encoding="utf-8")


def _rows(run, preds: dict) -> list[dict]:
    """One row per variant of a run."""
    rows = []
    for name, p in preds.items():
        nti = "1" if p.uses_intentions else "-"
        row = {"variant": name}
        for h, label in (("h20", "2 s"), ("h50", "5 s"), ("end", "end")):
            for m in ("aoe", "foe"):
                row[f"{m.upper()} {label}"] = run.acc.mean((name, nti, h), f"mean_{m}")
        for key, metric, label in (("final", "iea1", "IEA1 final %"),
                                   ("all", "iea1", "IEA1 all %"),
                                   ("final", "iea3", "IEA3 final %")):
            row[label] = 100 * run.acc.mean((name, "iea", key), metric)
        row["predictor s"] = run.seconds[name]
        rows.append(row)
    return rows


if __name__ == "__main__":
    main()
