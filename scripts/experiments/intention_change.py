"""Paper §IV-E: the MIF belief on synthetic intention-changing tracks, with and without IMM.

Writes ``intention_change.md`` / ``.json`` (switch share, mean time to switch) and
``intention_change.png`` (one track: path and belief over time, like the paper's figure).

    nice -n 10 .venv/bin/python scripts/experiments/intention_change.py --out eval_out
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from crowdnav_mif.data.types import DT
from crowdnav_mif.evaluation import intention_change as ic
from crowdnav_mif.io import markdown_table
from crowdnav_mif.predictors import make_predictor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="eval_out")
    ap.add_argument("--tracks", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--models", default="ilm,wlstm")
    ap.add_argument("--taus", default="1,10")
    args = ap.parse_args()
    torch.set_num_threads(2)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tracks, source = ic.change_tracks(args.tracks, args.seed, min_change=32)
    rows, notes, example = [], [f"tracks from {source} (seed {args.seed})"], {}
    for model in args.models.split(","):
        try:
            from crowdnav_mif.predictors.mif import make_motion_model

            motion = make_motion_model(model)
        except Exception as exc:  # noqa: BLE001 - reported in the notes
            notes.append(f"{model} skipped: {exc}")
            continue
        for tau in (float(v) for v in args.taus.split(",")):
            for p in (0.01, 0.0):
                pred = make_predictor(f"mif-{model}", motion=motion, tau=tau, p_mutation=p)
                beliefs = ic.belief_history(pred, tracks, args.seed)
                label = f"MIF-{model.upper()} tau={tau:g} {'IMM' if p else 'no IMM'}"
                rows.append({"variant": label, **ic.scenario_stats(tracks, beliefs, DT)})
                if tau == 10.0:
                    example[label] = beliefs
                print(json.dumps(rows[-1]), flush=True)
    if example:
        # the example: first track with the first intention before and a switch after
        lab_imm = next(k for k in example if k.endswith(" IMM"))
        k = ic.example_index(tracks, example[lab_imm])
        keep = {lab: b[k] for lab, b in example.items() if lab.startswith(lab_imm[:9])}
        ic.plot_example(tracks[k], keep, out / "intention_change.png", DT)
    md = markdown_table(rows) + "\n" + "".join(f"\nnote: {n}" for n in notes) + "\n"
    (out / "intention_change.md").write_text(md, encoding="utf-8")
    (out / "intention_change.json").write_text(
        json.dumps({"rows": rows, "notes": notes,
                    "changes": [int(t.change_step) for t in tracks]}, indent=2),
        encoding="utf-8")
    print(md)
    print(f"mean change step {np.mean([t.change_step for t in tracks]):.1f}")


if __name__ == "__main__":
    main()
