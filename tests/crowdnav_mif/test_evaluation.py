from __future__ import annotations

import json

import numpy as np
import pytest

from crowdnav_mif.data.types import Track
from crowdnav_mif.evaluation.goal_given import default_forecasters, evaluate_goal_given
from crowdnav_mif.evaluation.windows import WindowSpec, run_filtering, run_filtering_parallel
from crowdnav_mif.forum import REGION_CENTRES, region_of
from crowdnav_mif.predictors import make_predictor


def _line_track(i: int, j: int, k: int) -> Track:
    a, b = REGION_CENTRES[i], REGION_CENTRES[j]
    n = int(np.linalg.norm(b - a) / 0.12) + 1
    xy = a + (b - a) * np.linspace(0, 1, n)[:, None]
    return Track(f"t{k}", "synthetic", 0, xy, int(region_of(xy[-1])))


def test_score_window_dedup_equals_per_sample_metrics():
    from crowdnav_mif import metrics
    from crowdnav_mif.evaluation.windows import score_window

    xy = _line_track(2, 19, 0).xy
    pred = make_predictor("mif-ilm", nti=34, tau=1.0)
    p = pred.predict_offline([xy[:40]], 50, np.random.default_rng(0))
    future = xy[40:90] + 0.05
    spec = WindowSpec(nll_horizons=("h20",))
    rows = {(r["nti"], r["horizon"]): r for r in score_window(pred, p, 0, future, spec)}
    for nti in (1, 3, 34):
        w = p.weights[0] * metrics.top_k_mask(p.belief[0], p.intention[0], nti)
        for h in (20, 50):
            r = rows[(str(nti), f"h{h}")]
            e = metrics.sample_errors(p.positions[0, :, :h], future[:h], w)
            assert r["mean_aoe"] == pytest.approx(e.mean_aoe)
            assert r["min_foe"] == pytest.approx(e.min_foe)
            assert r["mean_moe"] == pytest.approx(e.mean_moe)
            if h == 20:
                want = metrics.nll(p.positions[0, :, :h], future[:h], w)
                assert r["nll"] == pytest.approx(want)


def test_track_figure(tmp_path):
    from crowdnav_mif.evaluation.plots import track_figure

    tracks = [_line_track(2, 19, 0), _line_track(12, 28, 1)]
    preds = {"MIF-ILM tau=10 IMM": make_predictor("mif-ilm")}
    info = track_figure(tracks, preds, tmp_path)
    assert (tmp_path / "track_example.png").is_file() and len(info["top3"]) == 3


def test_window_cuts():
    spec = WindowSpec()
    assert spec.cuts(41) == []
    assert spec.cuts(42) == [22]
    assert spec.cuts(75) == [22, 32, 42, 52]


def test_run_filtering_scores_every_window():
    tracks = [_line_track(2, 19, 0), _line_track(12, 28, 1), _line_track(5, 22, 2)]
    preds = {"cv": make_predictor("cv"), "mif": make_predictor("mif-ilm", nti=34)}
    run = run_filtering(tracks, preds, seed=0, concurrency=2)
    n_win = sum(len(WindowSpec().cuts(t.n)) for t in tracks)
    assert run.n_windows == n_win and run.n_tracks == 3
    # a straight constant-speed walk: CV is exact
    assert run.acc.mean(("cv", "-", "h20"), "mean_aoe") == pytest.approx(0.0, abs=1e-9)
    assert run.acc.count(("cv", "-", "h20"), "mean_aoe") == n_win
    assert run.acc.count(("mif", "iea", "final"), "iea1") == 3
    assert run.acc.mean(("mif", "iea", "final"), "iea1") == 1.0
    for nti in ("1", "3", "34"):
        assert np.isfinite(run.acc.mean(("mif", nti, "h20"), "nll"))
        assert run.acc.mean(("mif", nti, "h20"), "min_aoe") <= run.acc.mean(
            ("mif", nti, "h20"), "mean_aoe")


def test_parallel_workers_merge():
    tracks = [_line_track(2, 19, 0), _line_track(12, 28, 1), _line_track(5, 22, 2)]
    preds = {"cv": make_predictor("cv"), "mif": make_predictor("mif-ilm", nti=34)}
    one = run_filtering(tracks, preds, seed=0)
    two = run_filtering_parallel(tracks, preds, seed=0, workers=2)
    assert two.n_windows == one.n_windows and two.n_tracks == 3
    key = ("cv", "-", "end")
    assert two.acc.count(key, "mean_aoe") == one.acc.count(key, "mean_aoe")
    assert two.acc.mean(key, "mean_foe") == pytest.approx(one.acc.mean(key, "mean_foe"))


def test_goal_given_ilm_exact_on_straight_walk():
    tracks = [_line_track(2, 19, 0), _line_track(12, 28, 1)]
    rows = evaluate_goal_given(tracks, default_forecasters())
    ilm = [r for r in rows if r["model"] == "ILM"]
    assert [r["observed"] for r in ilm] == ["0%", "25%", "50%", "75%", "all"]
    for r in ilm:
        assert r["AOE"] == pytest.approx(0.0, abs=1e-9) and r["FOE"] == pytest.approx(0.0)
    lm = [r for r in rows if r["model"] == "LM" and r["observed"] == "50%"][0]
    assert lm["AOE"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.realdata
def test_cli_quick_run(data_dir, tmp_path, capsys):
    from crowdnav_mif.cli import main

    out = tmp_path / "ev"
    rc = main([
        "eval-predictors", "--data", str(data_dir), "--split", "val", "--max-tracks", "4",
        "--models", "ilm", "--baselines", "cv", "--taus", "10", "--imm", "on",
        "--parts", "table3,filter", "--workers", "1", "--out", str(out), "--json",
    ])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_tracks"] == 4 and doc["table1"] and doc["table2"] and doc["table3"]
    # the paper's Table II studies MIF-WLSTM only: no paper figures beside MIF-ILM rows
    assert all(r["paper mean AOE"] == "n/a" for r in doc["table2"] if r["method"] == "MIF-ILM")
    for f in ("tables.md", "table1.csv", "table2.csv", "table3.csv", "long_horizon.csv",
              "results.json"):
        assert (out / f).is_file(), f


@pytest.mark.realdata
def test_cli_chunked_run_is_labelled_partial_and_resumes(data_dir, tmp_path, capsys):
    from crowdnav_mif.cli import main

    out = tmp_path / "ev"
    args = ["eval-predictors", "--data", str(data_dir), "--split", "val", "--max-tracks", "4",
            "--models", "ilm", "--baselines", "cv", "--taus", "10", "--imm", "on",
            "--parts", "filter", "--workers", "1", "--out", str(out), "--json",
            "--chunks", "2"]
    assert main([*args, "--chunk-limit", "1"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["chunks"] == {"used": 1, "of": 2, "partial": True}
    assert doc["windows"]["tracks"] == 2 and any("PARTIAL" in n for n in doc["notes"])
    assert "PARTIAL (1 of 2" in (out / "tables.md").read_text()
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["chunks"]["partial"] is False and doc["windows"]["tracks"] == 4
    assert sorted(p.name for p in (out / "chunks").iterdir()) == ["chunk_0of2.json",
                                                                  "chunk_1of2.json"]
