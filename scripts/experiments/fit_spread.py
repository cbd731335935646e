r"""Fit the MIF's sample calibration on the train split; compare methods on the validation split.

docs/mif.md, "Calibrated samples". The tuned MIF-WLSTM (``spread`` "none") is replayed over
the evaluation windows (cuts at 22, 32, ... observed points, >= 20 future points; tau 10,
IMM, NTI 1) of the first ``--train-tracks`` train and ``--val-tracks`` validation tracks;
each window's top-1 samples (distinct rows, summed weights) and the next <= 50 true
positions are kept in ``--cache`` (data-derived, not committed). The spread's per-step
values are fitted on the train windows by maximum likelihood (the mean KDE NLL of
:mod:`crowdnav_mif.metrics` at each step, over a grid), then every method is scored on the
validation windows: NLL and mean AOE at 1-5 s. The calibration changes no filter state and
draws no random numbers, so applying it to the recorded samples gives the predictor's output
with ``spread`` on (tested).

    CROWDNAV_MIF_DATA=... python scripts/experiments/fit_spread.py --train-tracks 150 \
        --val-tracks 150 --params crowdnav_mif/weights/spread.json \
        --out results/mif/calibration_val
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

from crowdnav_mif import metrics
from crowdnav_mif.evaluation.pipeline import load_split_tracks
from crowdnav_mif.evaluation.windows import WindowSpec, distinct_samples, run_filtering
from crowdnav_mif.predictors.mif import MIFPredictor, make_motion_model
from crowdnav_mif.predictors.spread import FITTED_METHODS, SpreadParams, apply_spread

H_MAX = 50  # [steps] longest scored horizon (5 s)
HORIZONS = (10, 20, 30, 40, 50)  # [steps] 1-5 s
GRIDS = {"scale": np.geomspace(1.0, 200.0, 48),
         "residual": np.r_[0.0, np.geomspace(0.002, 3.0, 47)],  # [m]
         "distance": np.r_[0.0, np.geomspace(0.001, 2.0, 47)]}  # [-]


class RecordingMIF(MIFPredictor):
    """The MIF, keeping each forecast's top-1 samples (first ``H_MAX`` steps) per window."""

    def __init__(self, *args, **kw) -> None:
        super().__init__(*args, **kw)
        self.records: list[tuple] = []

    def _predict(self, ids, histories, horizon):
        p = super()._predict(ids, histories, horizon)
        for i, pid in enumerate(ids.tolist()):
            w = p.weights[i] * metrics.top_k_mask(p.belief[i], p.intention[i], 1)
            if not w.sum() > 0:  # belief tie broken unlike the MIF's: unscored, as in eval
                continue
            w = w / w.sum()
            uniq, inv = distinct_samples(p.positions[i, :, :H_MAX])
            wu = np.bincount(inv, weights=w, minlength=len(uniq))
            used = wu > 0
            self.records.append((pid, len(histories[i]), uniq[used], wu[used],
                                 float(np.sum(w**2)), histories[i][-1].copy()))
        return p


def collect(split: str, n_tracks: int, cache: Path, motion) -> list[dict]:
    """Windows of ``split`` (recorded once per predictor config, then read from ``cache``)."""
    # all particles forecast, scored on the top-1 subset (as the evaluation's tables)
    pred = RecordingMIF(motion=motion, motion_model="wlstm", algorithm="tuned",
                        spread="none", nti=34)
    key = hashlib.sha256(json.dumps(pred.cache_key(), sort_keys=True, default=str)
                         .encode()).hexdigest()[:12]  # a changed default records anew
    path = cache / f"{split}{n_tracks}-{key}.npz"
    if not path.exists():
        tracks = load_split_tracks(split, None, n_tracks)
        spec = WindowSpec(horizons=(20,), end=False, ntis=(1,), nll_horizons=())
        run_filtering(tracks, {"mif": pred}, spec, seed=0,
                      progress=lambda k: print(".", end="", file=sys.stderr, flush=True))
        arrays = {}
        for j, (pid, t, pos, w, v2, last) in enumerate(pred.records):
            arrays[f"pos{j}"], arrays[f"w{j}"] = pos, w
            arrays[f"truth{j}"] = tracks[pid].xy[t : t + H_MAX]
            arrays[f"v2{j}"], arrays[f"last{j}"] = np.array(v2), last
        cache.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, n=np.array(len(pred.records)), **arrays)
    z = np.load(path, allow_pickle=False)
    wins = [{"pos": z[f"pos{j}"], "w": z[f"w{j}"], "truth": z[f"truth{j}"],
             "v2": float(z[f"v2{j}"]), "last": z[f"last{j}"]} for j in range(int(z["n"]))]
    return [w for w in wins if len(w["w"]) and np.all(np.isfinite(w["w"]))]


def nll_steps(s: np.ndarray, t: np.ndarray, w: np.ndarray, v2: float) -> np.ndarray:
    """Per-step NLL (H,) of :func:`metrics.nll_fast` (its mean is ``nll_fast``; tested)."""
    mu = np.einsum("i,ihd->hd", w, s)
    d = s - mu[None]
    kcov = np.einsum("i,ihd,ihe->hde", w, d, d) / max(1.0 - v2, 1e-300) * v2 ** (1 / 3)
    ok = np.linalg.cond(kcov) < metrics.MAX_COND if len(s) >= 2 else np.zeros(len(t), bool)
    diff = t[None] - s
    logp = np.empty(len(t))
    if ok.any():
        kc = kcov[ok]
        m2 = np.einsum("ihd,hde,ihe->ih", diff[:, ok], np.linalg.inv(kc), diff[:, ok])
        lk = -0.5 * m2 - 0.5 * np.log(np.linalg.det(kc))[None] - np.log(2 * np.pi)
        logp[ok] = np.logaddexp.reduce(lk + np.log(w)[:, None], axis=0)
    if (~ok).any():
        b = metrics.MIN_BANDWIDTH
        lk = -np.sum(diff[:, ~ok] ** 2, -1) / (2 * b * b) - np.log(2 * np.pi * b * b)
        logp[~ok] = np.logaddexp.reduce(lk + np.log(w)[:, None], axis=0)
    return -np.log(np.exp(logp) + metrics.NLL_EPS)


def transformed(win: dict, method: str, params: SpreadParams | None) -> np.ndarray:
    """The window's samples (U, n, 2) after ``apply_spread``."""
    n = len(win["truth"])
    pos = win["pos"][None, :, :n].copy()
    inten = np.zeros((1, len(win["w"])), np.int64)
    return apply_spread(pos, win["w"][None], inten, method, params, win["last"][None])[0]


def step_scores(wins: list[dict], method: str, params: SpreadParams | None):
    """Per-window per-step NLL and offset error: (n_win, H_MAX) arrays, NaN past the truth."""
    nll = np.full((len(wins), H_MAX), np.nan)
    oe = np.full((len(wins), H_MAX), np.nan)
    for j, win in enumerate(wins):
        s, t = transformed(win, method, params), win["truth"]
        nll[j, : len(t)] = nll_steps(s, t, win["w"], win["v2"])
        oe[j, : len(t)] = win["w"] @ np.linalg.norm(s - t[None], axis=-1)
    return nll, oe


def grid_tables(wins: list[dict], method: str) -> tuple[np.ndarray, np.ndarray]:
    """Mean per-step NLL and mean offset error [m] of every grid value: two (G, H_MAX)."""
    grid = GRIDS[method]
    nll_t, oe_t = np.empty((len(grid), H_MAX)), np.empty((len(grid), H_MAX))
    for g, v in enumerate(grid):
        nll, oe = step_scores(wins, method, SpreadParams(values={method: np.full(H_MAX, v)}))
        nll_t[g], oe_t[g] = np.nanmean(nll, axis=0), np.nanmean(oe, axis=0)
    return nll_t, oe_t


def fit(method: str, nll_t: np.ndarray, oe_t: np.ndarray, budget: float | None):
    """Per-step values minimising ``NLL_k + lam * OE_k`` on the train windows.

    ``budget`` None: ``lam = 0`` (maximum likelihood). Otherwise the smallest ``lam`` on a
    grid whose train mean AOE at 2 s and at 5 s rises by at most ``budget`` [m] over the
    uncalibrated samples (grid value 0 / 1 = unchanged). Returns (values, lam).
    """
    grid = GRIDS[method]
    base = oe_t[0]  # the first grid value leaves the samples unchanged
    for lam in ([0.0] if budget is None else np.r_[0.0, np.geomspace(0.1, 1e4, 81)]):
        pick = np.argmin(nll_t + lam * oe_t, axis=0)
        rise = [np.mean(oe_t[pick[:h], np.arange(h)] - base[:h]) for h in (20, 50)]
        if budget is None or max(rise) <= budget:
            return grid[pick], float(lam)
    return grid[np.zeros(H_MAX, int)], float("inf")


def summary(wins: list[dict], method: str, params: SpreadParams | None) -> dict:
    """NLL and mean AOE at 1-5 s (windows with at least that many future steps)."""
    nll, oe = step_scores(wins, method, params)
    row = {}
    for h in HORIZONS:
        full = ~np.isnan(nll[:, h - 1])
        row[f"NLL {h // 10} s"] = float(np.mean(nll[full, :h].mean(axis=1)))
        row[f"AOE {h // 10} s"] = float(np.mean(oe[full, :h].mean(axis=1)))
        row[f"windows {h // 10} s"] = int(full.sum())
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train-tracks", type=int, default=150)
    ap.add_argument("--val-tracks", type=int, default=150)
    ap.add_argument("--cache", default=".cache/calibration", help="recorded windows")
    ap.add_argument("--params", default=None, help="write the fitted values here (JSON)")
    ap.add_argument("--out", default=None, help="folder for the result tables")
    ap.add_argument("--aoe-budget", type=float, default=0.003,
                    help="[m] allowed rise of the train mean AOE at 2 s and 5 s (shipped)")
    ap.add_argument("--budgets", default="0.01,0.02,0.03,0.05",
                    help="further budgets [m] scored on the validation split")
    args = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.time()
    motion = make_motion_model("wlstm")
    train = collect("train", args.train_tracks, Path(args.cache), motion)
    val = collect("val", args.val_tracks, Path(args.cache), motion)
    tables = {m: grid_tables(train, m) for m in FITTED_METHODS}
    fits = {}  # variant -> (method, values, lam)
    budgets = sorted({args.aoe_budget, *(float(b) for b in args.budgets.split(",") if b)})
    for m in FITTED_METHODS:
        fits[f"{m} ML"] = (m, *fit(m, *tables[m], None))
        for b in budgets:
            fits[f"{m} AOE +{b:g} m"] = (m, *fit(m, *tables[m], b))
    rev = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    card = {"split": "train (project split)", "train_tracks": args.train_tracks,
            "train_windows": len(train),
            "fit": ("per-step grid argmin of the mean KDE NLL + lam x mean offset error; lam "
                    f"the smallest whose train mean AOE at 2 s and 5 s rises <= "
                    f"{args.aoe_budget} m"),
            "aoe_budget": args.aoe_budget,
            "lam": {m: fits[f"{m} AOE +{args.aoe_budget:g} m"][2] for m in FITTED_METHODS},
            "grids": {k: [float(x) for x in v] for k, v in GRIDS.items()},
            "git_revision": rev.strip(), "date": time.strftime("%Y-%m-%d")}
    shipped = SpreadParams(values={m: fits[f"{m} AOE +{args.aoe_budget:g} m"][1]
                                   for m in FITTED_METHODS},
                           card=card)
    variants = {k: (m, SpreadParams(values={m: v})) for k, (m, v, _) in fits.items()}
    rows = [{"variant": "none (tuned as before)", **summary(val, "none", None)}]
    rows += [{"variant": k, **summary(val, m, p)} for k, (m, p) in variants.items()]
    train_rows = [{"variant": "none", **summary(train, "none", None)}]
    train_rows += [{"variant": k, **summary(train, m, p)} for k, (m, p) in variants.items()]
    values = {k: v for k, (_, v, _) in fits.items()}
    from crowdnav_mif.io import markdown_table

    def fmt(rs):
        return markdown_table([{k: (round(v, 3) if isinstance(v, float) else v)
                                for k, v in r.items()} for r in rs])

    md = (f"validation split, first {args.val_tracks} tracks, {len(val)} windows "
          f"(fitted on the first {args.train_tracks} train tracks, {len(train)} windows); "
          f"{time.time() - t0:.0f} s wall\n\n{fmt(rows)}\n\ntrain windows (in-sample):\n\n"
          f"{fmt(train_rows)}\n\nfitted values per step (1..50):\n\n"
          + "\n".join(f"- {m}: {np.round(v, 3).tolist()}" for m, v in values.items()) + "\n")
    print(md)
    if args.params:
        shipped.save(args.params)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "calibration_val.md").write_text(md, encoding="utf-8")
        doc = {"rows": rows, "train_rows": train_rows, "card": card,
               "values": {k: v.tolist() for k, v in values.items()}}
        (out / "calibration_val.json").write_text(json.dumps(doc, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
