"""The whole predictor evaluation behind ``crowdnav-mif eval-predictors``."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from crowdnav_mif.evaluation import report
from crowdnav_mif.evaluation.goal_given import (
    default_forecasters,
    evaluate_goal_given,
    motion_forecaster,
)
from crowdnav_mif.evaluation.windows import (
    PLANNER_HORIZONS,
    FilterRun,
    WindowSpec,
    run_filtering_parallel,
)
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.base import Predictor


@dataclass
class EvalConfig:
    """What to evaluate.

    Attributes:
        split: "test" (default) or "val" (development: never tune on the test split).
        max_tracks: keep only the first N tracks of the split (quick runs); None = all.
        seed: seed of every predictor's Generator.
        models: MIF motion models ("ilm", "wlstm").
        taus: MIF temperatures; imm: mutation settings (True = p 0.01).
        baselines: single-sample baselines on the same windows.
        parts: "table3", "filter", "figures".
        concurrency: tracks replayed at once.
        stride: steps between windows of a track.
        goal_slots, filter_goal_slots: MIF goal slots (forecast, filter); None = defaults.
        threads: torch threads (1 is fastest on a shared, loaded machine).
        workers: processes of the filtering part (tracks interleaved; 1 = in-process).
        wlstm_weights: directory with wlstm_{0,25,50,75}.pt (None = the shipped weights).
        mif_options: further MIF config (``algorithm``, ``time_to_go``, ``goal_sampling``,
            ``anchor_steps``); empty = each predictor's defaults.
        chunks: > 1 = the filtering part in that many interleaved chunks, each saved under
            ``<out>/chunks/`` when done and reused by a rerun (:mod:`.chunks`).
        chunk_limit: use only the first N chunks (a partial result, labelled as such).
        planner_horizons: also score 1, 3 and 4 s and NLL at 1-5 s
            (:data:`~crowdnav_mif.evaluation.windows.PLANNER_HORIZONS`; off: the default
            spec, whose saved chunks stay valid).
    """

    split: str = "test"
    max_tracks: int | None = None
    seed: int = 0
    models: tuple[str, ...] = ("ilm", "wlstm")
    taus: tuple[float, ...] = (1.0, 10.0)
    imm: tuple[bool, ...] = (True, False)
    baselines: tuple[str, ...] = ("cv", "lm", "lstm")
    parts: tuple[str, ...] = ("table3", "filter", "figures")
    concurrency: int = 64
    stride: int = 10
    goal_slots: int | None = None
    filter_goal_slots: int | None = None
    threads: int = 1
    workers: int = 2
    wlstm_weights: str | None = None
    mif_options: dict[str, Any] = field(default_factory=dict)
    chunks: int = 1
    chunk_limit: int | None = None
    planner_horizons: bool = False
    notes: list[str] = field(default_factory=list)


def load_split_tracks(split: str, data: str | None, max_tracks: int | None):
    """Labelled tracks of a split of ``load_dataset`` (the project split, shared with the env)."""
    from crowdnav_mif.data import load_dataset
    from crowdnav_mif.data.splits import project_split

    sp = project_split(load_dataset(data).labelled())
    tracks = {"test": sp.test, "val": sp.val, "train": sp.train}[split]
    return tracks[:max_tracks] if max_tracks else tracks


class ModelUnavailableError(ValueError):
    """A model that was asked for (by name, by weights or by a table) cannot be evaluated."""


def _try(cfg: EvalConfig, what: str, fn: Callable[[], Any]) -> Any:
    """``fn()``; a failure is an error naming ``what``: a requested model is never dropped."""
    try:
        return fn()
    except (ImportError, KeyError, FileNotFoundError, RuntimeError, ValueError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise ModelUnavailableError(f"{what} cannot be evaluated: {type(exc).__name__}: "
                                    f"{msg}") from exc


def learned_forecasters(cfg: EvalConfig) -> dict[str, Any]:
    """Goal-given forecasters of the learned models that are available (Table III)."""
    out: dict[str, Any] = {}
    m = _try(cfg, "WLSTM", lambda: _motion("wlstm", cfg.wlstm_weights))
    if m is not None:
        out["WLSTM"] = motion_forecaster(m)
    for name in ("LSTM", "ILSTM"):
        fc = _try(cfg, name, lambda n=name: _lstm_forecaster(n))
        if fc is not None:
            out[name] = fc
    return out


def _lstm_forecaster(name: str):
    """The models developer's LSTM (goal ignored) / ILSTM as a goal-given forecaster."""
    from crowdnav_mif.predictors import lstm as mod

    if name == "ILSTM":
        return motion_forecaster(mod.ILSTMModel.pretrained())
    pred = make_predictor("lstm")
    window = int(pred.config["window"])

    def run(obs, goals, t_go, steps):
        import numpy as np
        import torch

        hists = [np.asarray(h, np.float64)[-window:] for h in obs]
        lens = np.array([len(h) for h in hists], np.int64)
        pad = np.zeros((len(hists), int(lens.max()), 2), np.float32)
        for i, h in enumerate(hists):
            pad[i, : len(h)] = h
        with torch.inference_mode():
            y = pred.net(torch.from_numpy(pad), torch.from_numpy(lens), steps, None)
        return y.double().numpy()

    return run


def build_predictors(cfg: EvalConfig) -> dict[str, Predictor]:
    """Baselines and the MIF variants (each MIF forecasts all particles: NTI by subset)."""
    preds: dict[str, Predictor] = {}
    for b in cfg.baselines:
        p = _try(cfg, b, lambda b=b: make_predictor(b))
        if p is not None:
            preds[b] = p
    for model in cfg.models:
        motion = _try(cfg, f"MIF-{model.upper()}", lambda m=model: _motion(m, cfg.wlstm_weights))
        if motion is None:
            continue
        slots = {k: v for k, v in (("goal_slots", cfg.goal_slots),
                                   ("filter_goal_slots", cfg.filter_goal_slots)) if v}
        for tau in cfg.taus:
            for imm in cfg.imm:
                preds[report.mif_name(model, tau, imm)] = make_predictor(
                    f"mif-{model}", motion=motion, tau=tau, p_mutation=0.01 if imm else 0.0,
                    nti=34, **slots, **cfg.mif_options,
                )
    return preds


def _motion(model: str, weights_dir: str | None = None):
    from crowdnav_mif.predictors.mif import make_motion_model

    return make_motion_model(model, weights_dir=weights_dir)


def _progress(total: int, desc: str):
    from tqdm import tqdm

    bar = tqdm(total=total, desc=desc, unit="track", leave=False)
    return bar, bar.update


def run_all(cfg: EvalConfig, out: Path, data: str | None = None) -> dict[str, Any]:
    """Run the selected parts; write tables (md, csv), JSON and figures into ``out``."""
    import torch

    torch.set_num_threads(cfg.threads)
    wlstm_key = None
    if "wlstm" in cfg.models or "table3" in cfg.parts:  # checked before the slow parts
        wlstm_key = _try(cfg, "WLSTM", lambda: _motion("wlstm", cfg.wlstm_weights)).cache_key()
    out.mkdir(parents=True, exist_ok=True)
    tracks = load_split_tracks(cfg.split, data, cfg.max_tracks)
    doc: dict[str, Any] = {"config": {k: v for k, v in cfg.__dict__.items() if k != "notes"},
                           "n_tracks": len(tracks), "seconds": {}}
    if wlstm_key is not None:
        doc["wlstm_weights"] = wlstm_key
    sections = []
    if "table3" in cfg.parts:
        t0 = time.perf_counter()
        fcs = {**default_forecasters(), **learned_forecasters(cfg)}
        bar, upd = _progress(len(tracks) * 4 * len(fcs), "Table III")
        rows = report.table_iii_with_paper(evaluate_goal_given(tracks, fcs, progress=upd))
        bar.close()
        doc["table3"] = rows
        doc["seconds"]["table3"] = time.perf_counter() - t0
        report.write_csv(out / "table3.csv", rows)
        sections.append(("Table III: goal and time-to-go given (rest of the track)", "", rows))
    if "filter" in cfg.parts or "figures" in cfg.parts:
        preds = build_predictors(cfg)
        # the resolved config of every predictor (algorithm choices, digests) with the results
        doc["predictors"] = {k: p.cache_key() for k, p in preds.items()}
    if "filter" in cfg.parts:
        run = _run_filter(cfg, tracks, preds, doc, out)
        sections += _filter_sections(cfg, run, preds, doc, out)
    if "figures" in cfg.parts:
        from crowdnav_mif.evaluation import plots

        doc["figures"] = plots.track_figure(tracks, preds, out, cfg.seed)
    doc["notes"] = cfg.notes
    md = report.write_markdown(out / "tables.md", sections)
    (out / "results.json").write_text(json.dumps(doc, indent=2, default=str), encoding="utf-8")
    doc["markdown"] = md
    return doc


def _run_filter(
    cfg: EvalConfig, tracks: Sequence, preds: dict, doc: dict, out: Path
) -> FilterRun:
    spec = WindowSpec(stride=cfg.stride)
    if cfg.planner_horizons:
        spec = WindowSpec(stride=cfg.stride, horizons=PLANNER_HORIZONS,
                          nll_horizons=tuple(f"h{h}" for h in sorted(PLANNER_HORIZONS)))
    t0 = time.perf_counter()
    if cfg.chunks > 1:
        run = _run_chunked(cfg, tracks, preds, spec, doc, out)
    else:
        bar, upd = _progress(len(tracks), "filtering")
        run = run_filtering_parallel(tracks, preds, spec, cfg.seed, cfg.concurrency,
                                     cfg.workers, upd)
        bar.close()
    doc["seconds"]["filter"] = time.perf_counter() - t0
    doc["seconds"]["per_predictor_cpu_sum"] = run.seconds
    doc["windows"] = {"tracks": run.n_tracks, "windows": run.n_windows,
                      "spec": spec.__dict__}
    doc["aggregate"] = [
        {"key": list(r.pop("key")), **r} for r in run.acc.as_rows()
    ]
    return run


def _run_chunked(
    cfg: EvalConfig, tracks: Sequence, preds: dict, spec: WindowSpec, doc: dict, out: Path
) -> FilterRun:
    """The resumable chunked filtering part; a partial run is noted in ``cfg.notes``."""
    from crowdnav_mif.evaluation.chunks import run_filtering_chunked

    n = cfg.chunks if cfg.chunk_limit is None else min(cfg.chunk_limit, cfg.chunks)
    bar, upd = _progress(sum(len(tracks[k::cfg.chunks]) for k in range(n)), "filtering")
    run, used = run_filtering_chunked(tracks, preds, spec, cfg.seed, cfg.concurrency,
                                      cfg.workers, cfg.chunks, out / "chunks",
                                      cfg.chunk_limit, upd)
    bar.close()
    doc["chunks"] = {"used": used, "of": cfg.chunks, "partial": used < cfg.chunks}
    if used < cfg.chunks:
        cfg.notes.append(f"PARTIAL: {used} of {cfg.chunks} interleaved chunks of the split "
                         f"({run.n_tracks} of {len(tracks)} tracks); rerun without "
                         "--chunk-limit to complete (finished chunks are reused)")
    return run


def _filter_sections(cfg, run, preds, doc, out):
    models = [m for m in cfg.models if any(k.startswith(f"MIF-{m.upper()}") for k in preds)]
    baselines = [b for b in cfg.baselines if b in preds]
    t1 = report.table_i(run, baselines, models)
    t2 = report.table_ii(run, models)
    names = baselines + [report.mif_name(m, 10.0, True) for m in models]
    lh = report.long_horizon(run, [n for n in names if n in preds])
    timing = [{"predictor": k, "seconds (sum over workers)": round(v, 1)}
              for k, v in run.seconds.items()]
    timing.append({"predictor": f"whole filtering part, wall, {cfg.workers} worker(s)",
                   "seconds (sum over workers)": round(doc["seconds"]["filter"], 1)})
    for fname, rows in (("table1", t1), ("table2", t2), ("long_horizon", lh),
                        ("timing", timing)):
        report.write_csv(out / f"{fname}.csv", rows)
        doc[fname] = rows
    note = (f"{run.n_windows} windows on {run.n_tracks} {cfg.split} tracks (cuts at 22, 32, ... "
            "observed points, 20 future steps; IEA at the last window of each track).")
    if doc.get("chunks", {}).get("partial"):
        c = doc["chunks"]
        note = f"PARTIAL ({c['used']} of {c['of']} interleaved chunks of the split): {note}"
    return [
        ("Table I: 20-step forecasts (mean over samples)", note, t1),
        ("Table II: MIF parametric study, 20 steps", note, t2),
        ("Long horizon: 2 s, 5 s, to the end of the track (mean over samples)", "", lh),
        ("Time per predictor (update + predict, whole run)", "", timing),
    ]
