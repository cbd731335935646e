"""What limits the MIF at 2 s? The motion models given the *true* intention (docs/mif.md).

On the windows of the filtering evaluation (cuts at 22, 32, ... observed points, at least
``--horizon`` future steps, default 20), the mean AOE over ``--horizon`` steps of:

* CV and LM (the baselines of Table I);
* ILM and WLSTM toward ``--goal-samples`` goals drawn uniformly in the *true* region, with
  the MIF's heuristic time-to-go (Algorithm 2: distance to the region centre over the mean
  observed step): the MIF's forecast if its top-1 intention were always right;
* the same toward the track's true last point with the heuristic time-to-go, and with the
  true remaining steps (Table III's inputs, here scored over the horizon only);
* the tuned MIF's choices (``algorithm="tuned"``): goals from the empirical end-point
  distribution with the learned time-to-go (``crowdnav_mif/weights/goal_stats.json``),
  without and with the 30-step constant-velocity anchoring;

and the ratio of the heuristic time-to-go to the true remaining steps. Validation split by
default (a diagnostic, not a test-split figure).

    CROWDNAV_MIF_DATA=... python scripts/experiments/diag_given_intention.py --tracks 400 \
        --out diag_out
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from crowdnav_mif.data import load_dataset
from crowdnav_mif.data.splits import project_split
from crowdnav_mif.evaluation.windows import WindowSpec
from crowdnav_mif.forum import REGION_CENTRES, sample_in_regions
from crowdnav_mif.io import markdown_table
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.goal_stats import GoalStats
from crowdnav_mif.predictors.ilm import ILMModel, time_to_go
from crowdnav_mif.predictors.wlstm import WLSTMModel


def aoe(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean over samples and steps of the offset error; ``pred`` (S, H, 2), truth (H, 2)."""
    return float(np.linalg.norm(pred - truth, axis=-1).mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="val", choices=("train", "val", "test"))
    ap.add_argument("--tracks", type=int, default=400, help="first N tracks of the split")
    ap.add_argument("--goal-samples", type=int, default=10)
    ap.add_argument("--horizon", type=int, default=20, help="scored future steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="diag_out")
    args = ap.parse_args()
    torch.set_num_threads(1)
    tracks = getattr(project_split(load_dataset().labelled()),
                     args.split)[: args.tracks]
    hz = args.horizon
    spec = WindowSpec(horizons=(hz,), end=False)
    models = {"ILM": ILMModel(), "WLSTM": WLSTMModel.pretrained()}
    baselines = {n: make_predictor(n) for n in ("cv", "lm")}
    rng = np.random.default_rng(args.seed)
    k = args.goal_samples
    stats = GoalStats.load()
    anchor = 30  # [steps] the tuned MIF's anchor_steps
    blend = np.minimum(np.arange(1, hz + 1) / anchor, 1.0)[None, :, None]
    err: dict[str, list[float]] = {}
    ratio, ratio_learned = [], []
    for tr in tracks:
        for cut in spec.cuts(tr.n):
            h, truth = tr.xy[:cut], tr.xy[cut : cut + hz]
            for name, p in baselines.items():
                f = p.predict_offline([h], hz, np.random.default_rng(0)).positions[0]
                err.setdefault(name.upper(), []).append(aoe(f, truth))
            goals = sample_in_regions(np.full(k, tr.intention), rng)
            t_heur = int(time_to_go(h, REGION_CENTRES)[tr.intention])
            t_goal = int(time_to_go(h, tr.xy[-1][None])[0])
            t_true = tr.n - cut
            ratio.append(t_heur / t_true)
            g_emp = stats.goals.sample(np.full(k, tr.intention), rng)
            t_learned = stats.time_to_go.predict(h, g_emp)
            ratio_learned.append(float(np.median(t_learned)) / t_true)
            cv = h[-1] + np.arange(1, hz + 1)[:, None] * (h[-1] - h[-3]) / 2
            for name, m in models.items():
                tuned = m.predict_future([h] * k, g_emp, t_learned, max_steps=hz)
                err.setdefault(f"{name}, true region, empirical goals, learned T_g",
                               []).append(aoe(tuned, truth))
                err.setdefault(f"{name}, the same + CV anchor {anchor} steps", []).append(
                    aoe(cv[None] + blend * (tuned - cv[None]), truth))
                rows = {
                    f"{name}, true region, heuristic T_g":
                        m.predict_future([h] * k, goals, np.full(k, t_heur), max_steps=hz),
                    f"{name}, true last point, heuristic T_g":
                        m.predict_future([h], tr.xy[-1][None], [t_goal], max_steps=hz),
                    f"{name}, true last point, true T_g":
                        m.predict_future([h], tr.xy[-1][None], [t_true], max_steps=hz),
                }
                for label, f in rows.items():
                    err.setdefault(label, []).append(aoe(f, truth))
    table = [{"forecast": n, f"mean AOE {hz / 10:g} s [m]": round(float(np.mean(v)), 3),
              "windows": len(v)} for n, v in err.items()]
    r, rl = np.asarray(ratio), np.asarray(ratio_learned)
    doc = {"split": args.split, "tracks": len(tracks), "table": table,
           "t_go_heuristic_over_true": {"median": float(np.median(r)), "mean": float(r.mean()),
                                        "share_below_1": float((r < 1).mean())},
           "t_go_learned_over_true": {"median": float(np.median(rl)), "mean": float(rl.mean()),
                                      "share_below_1": float((rl < 1).mean())}}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"diag_given_intention_h{hz}"
    (out / f"{stem}.json").write_text(json.dumps(doc, indent=2), encoding="utf-8")
    md = (f"{args.split} split, first {len(tracks)} tracks\n\n{markdown_table(table)}\n\n"
          f"heuristic T_g / true remaining steps: median {np.median(r):.3f}, mean "
          f"{r.mean():.3f}, below 1 in {100 * (r < 1).mean():.1f} % of windows\n"
          f"learned T_g (median over the goal samples) / true: median {np.median(rl):.3f}, "
          f"mean {rl.mean():.3f}, below 1 in {100 * (rl < 1).mean():.1f} % of windows\n")
    (out / f"{stem}.md").write_text(md, encoding="utf-8")
    print(md)


if __name__ == "__main__":
    main()
