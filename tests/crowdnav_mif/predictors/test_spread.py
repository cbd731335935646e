from __future__ import annotations

import importlib.util
import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from crowdnav_mif import metrics
from crowdnav_mif.data.types import Track
from crowdnav_mif.evaluation.windows import PLANNER_HORIZONS, WindowSpec, run_filtering
from crowdnav_mif.forum import REGION_CENTRES, region_of
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.base import PredictorError
from crowdnav_mif.predictors.spread import SHIPPED, SpreadParams, apply_spread

H = 30


def _samples(seed: int = 0):
    """Two pedestrians, 12 samples in three intention groups, the last two zero-weight copies."""
    rng = np.random.default_rng(seed)
    pos = rng.normal(size=(2, 12, H, 2)).cumsum(axis=2)
    intention = np.tile(np.array([3] * 4 + [7] * 4 + [9] * 2 + [3, 7]), (2, 1))
    pos[:, 10], pos[:, 11] = pos[:, 0], pos[:, 4]  # padding copies
    w = np.r_[rng.random(10), 0.0, 0.0]
    weights = np.tile(w / w.sum(), (2, 1))
    return pos, weights, intention


def _params(h: int = 20) -> SpreadParams:
    return SpreadParams(values={"scale": np.linspace(3.0, 1.5, h),
                                "residual": np.linspace(0.05, 0.5, h)})


def _group_means(pos, weights, intention):
    out = {}
    for i in range(pos.shape[0]):
        for g in np.unique(intention[i]).tolist():
            m = intention[i] == g
            w = weights[i, m]
            if w.sum() > 0:
                out[(i, g)] = np.einsum("s,shd->hd", w / w.sum(), pos[i, m])
    return out


@pytest.mark.parametrize("method", ["scale", "residual"])
def test_spread_keeps_weights_group_means_and_duplicates(method):
    pos, weights, intention = _samples()
    before = _group_means(pos, weights, intention)
    w0 = weights.copy()
    out = apply_spread(pos.copy(), weights, intention, method, _params())
    after = _group_means(out, weights, intention)
    assert np.array_equal(weights, w0) and np.allclose(weights.sum(axis=1), 1.0)
    for k, m in before.items():
        np.testing.assert_allclose(after[k], m, atol=1e-12)
    np.testing.assert_array_equal(out[:, 10], out[:, 0])  # padding moves with its group
    assert np.abs(out - pos).max() > 0.1


def test_residual_adds_the_fitted_variance_and_scale_multiplies_deviations():
    pos, weights, intention = _samples()
    p = _params(H)
    res = apply_spread(pos.copy(), weights, intention, "residual", p)
    sca = apply_spread(pos.copy(), weights, intention, "scale", p)
    m = intention[0] == 3
    w = weights[0, m] / weights[0, m].sum()
    mean = np.einsum("s,shd->hd", w, pos[0, m])

    def var(x):
        return np.einsum("s,shd->h", w, (x - mean) ** 2) / 2

    np.testing.assert_allclose(var(res[0, m]), var(pos[0, m]) + p.values["residual"] ** 2)
    np.testing.assert_allclose(sca[0, m] - mean, p.values["scale"][None, :, None]
                               * (pos[0, m] - mean))


def test_none_is_identity_and_later_steps_use_the_last_value():
    pos, weights, intention = _samples()
    assert np.array_equal(apply_spread(pos.copy(), weights, intention, "none", None), pos)
    p = _params(5)
    np.testing.assert_array_equal(p.per_step("scale", 8)[4:], np.full(4, 1.5))
    with pytest.raises(PredictorError, match="needs fitted parameters"):
        apply_spread(pos.copy(), weights, intention, "scale", None)


def test_params_round_trip_and_refuse_corrupt_files(tmp_path):
    p = _params()
    path = tmp_path / "spread.json"
    p.save(path)
    q = SpreadParams.load(path)
    assert q.digest() == p.digest()
    np.testing.assert_array_equal(q.values["residual"], p.values["residual"])
    doc = json.loads(path.read_text())
    bad = tmp_path / "nan.json"
    doc["values"]["scale"][3] = float("nan")
    bad.write_text(json.dumps(doc))  # NaN written as the JSON token NaN
    with pytest.raises(PredictorError, match=r"spread parameters .*nan\.json"):
        SpreadParams.load(bad)
    doc = json.loads(path.read_text())
    doc["values"]["scale"][0] = 2.0
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    with pytest.raises(PredictorError, match=r"edited\.json: SHA-256 does not match"):
        SpreadParams.load(edited)
    pick = tmp_path / "pickled.json"
    pick.write_bytes(pickle.dumps({"values": {"scale": [1.0]}}))
    with pytest.raises(PredictorError, match=r"pickled\.json: cannot load"):
        SpreadParams.load(pick)
    small = SpreadParams(values={"scale": np.array([0.5, 1.0])})
    small.save(tmp_path / "small.json")
    with pytest.raises(PredictorError, match=r"small\.json: bad values for 'scale'"):
        SpreadParams.load(tmp_path / "small.json")


def test_shipped_file_loads_and_algorithms_resolve():
    shipped = SpreadParams.load(SHIPPED)
    assert {"scale", "residual", "distance"} <= set(shipped.values)
    assert shipped.card["split"].startswith("train")
    paper = make_predictor("mif-ilm", algorithm="paper")
    assert paper.config["spread"] == "none"
    key = paper.cache_key()  # configs without a spread keep the keys they had
    assert "spread_params" not in key and "spread" not in key["config"]
    tuned = make_predictor("mif-ilm", algorithm="tuned")
    assert tuned.config["spread"] == "residual"
    assert tuned.cache_key()["spread_params"] == shipped.digest()
    with pytest.raises(ValueError, match="spread must be one of .* got 'wide'"):
        make_predictor("mif-ilm", spread="wide")


def _walk_xy() -> np.ndarray:
    a, b = REGION_CENTRES[2], REGION_CENTRES[19]
    return a + (b - a) * np.linspace(0, 1, int(np.linalg.norm(b - a) / 0.12) + 1)[:, None]


def test_mif_spread_equals_post_hoc_calibration_and_keys_the_cache(tmp_path):
    path = tmp_path / "p.json"
    _params().save(path)
    xy = _walk_xy()[:40]
    on = make_predictor("mif-ilm", nti=3, spread="residual", spread_params=str(path))
    off = make_predictor("mif-ilm", nti=3, spread="none")
    p_on = on.predict_offline([xy], 25, np.random.default_rng(1))
    p_off = off.predict_offline([xy], 25, np.random.default_rng(1))
    assert np.array_equal(p_on.belief, p_off.belief)
    assert np.array_equal(p_on.weights, p_off.weights)
    assert np.allclose(p_on.weights.sum(axis=1), 1.0)
    want = apply_spread(p_off.positions.copy(), p_off.weights, p_off.intention, "residual",
                        SpreadParams.load(path))
    np.testing.assert_allclose(p_on.positions, want)
    assert on.cache_key()["spread_params"] == SpreadParams.load(path).digest()
    with pytest.raises(PredictorError, match=r"missing\.json: cannot load"):
        make_predictor("mif-ilm", spread="scale", spread_params=str(tmp_path / "missing.json"))


def test_planner_horizons_are_scored():
    a, b = REGION_CENTRES[2], REGION_CENTRES[19]
    xy = a + (b - a) * np.linspace(0, 1, 80)[:, None]
    tracks = [Track("t0", "synthetic", 0, xy, int(region_of(xy[-1])))]
    run = run_filtering(tracks, {"cv": make_predictor("cv")},
                        WindowSpec(horizons=PLANNER_HORIZONS))
    cuts = WindowSpec().cuts(80)  # the same windows as the default spec
    assert run.n_windows == len(cuts)
    for h in (10, 20, 30, 40, 50):
        assert run.acc.count(("cv", "-", f"h{h}"), "mean_aoe") == sum(80 - c >= h for c in cuts)
    default = run_filtering(tracks, {"cv": make_predictor("cv")}, WindowSpec())
    assert default.acc.count(("cv", "-", "h10"), "mean_aoe") == 0


def test_fit_script_step_nll_matches_the_metric():
    path = Path(__file__).parents[3] / "scripts" / "experiments" / "fit_spread.py"
    spec = importlib.util.spec_from_file_location("fit_spread", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rng = np.random.default_rng(3)
    s = rng.normal(size=(7, 12, 2)).cumsum(axis=1)
    s[1] = s[0]  # a duplicate
    s[:, 0] = 0.0  # a degenerate step
    t = rng.normal(size=(12, 2)).cumsum(axis=0)
    w = rng.random(7)
    w /= w.sum()
    per = mod.nll_steps(s, t, w, float(np.sum(w**2)))
    assert per.shape == (12,) and per.max() <= -np.log(metrics.NLL_EPS) + 1e-9
    assert per.mean() == pytest.approx(metrics.nll_fast(s, t, w), abs=1e-9)


@pytest.mark.realdata
def test_tuned_wlstm_spread_on_real_windows(data_dir):
    """Shipped weights and spread on validation tracks: same belief and group means, wider."""
    import torch

    from crowdnav_mif.evaluation.pipeline import load_split_tracks
    from crowdnav_mif.predictors.mif import make_motion_model

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one small batch: extra threads only contend
    try:
        _real_windows(data_dir, load_split_tracks, make_motion_model)
    finally:
        torch.set_num_threads(threads)


def _real_windows(data_dir, load_split_tracks, make_motion_model) -> None:
    tracks = [t for t in load_split_tracks("val", str(data_dir), 12) if t.n >= 62][:3]
    motion = make_motion_model("wlstm")
    on, off = (make_predictor("mif-wlstm", motion=motion, spread=s) for s in ("residual", "none"))
    assert on.config["spread"] == "residual"  # the tuned default
    nll = {"on": [], "off": []}
    for tr in tracks:
        xy, future = tr.xy[:42], tr.xy[42:62]
        p_on = on.predict_offline([xy], 20, np.random.default_rng(0))
        p_off = off.predict_offline([xy], 20, np.random.default_rng(0))
        assert np.array_equal(p_on.belief, p_off.belief)
        assert np.array_equal(p_on.weights, p_off.weights)
        means = _group_means(p_on.positions, p_on.weights, p_on.intention)
        for k, m in _group_means(p_off.positions, p_off.weights, p_off.intention).items():
            np.testing.assert_allclose(means[k], m, atol=1e-9)
        for key, p in (("on", p_on), ("off", p_off)):
            nll[key].append(metrics.nll_fast(p.positions[0, :, :10], future[:10], p.weights[0]))
    assert np.mean(nll["on"]) < np.mean(nll["off"])


def test_long_horizon_table_gets_planner_columns_only_when_scored():
    from crowdnav_mif.evaluation import report

    a, b = REGION_CENTRES[2], REGION_CENTRES[19]
    xy = a + (b - a) * np.linspace(0, 1, 80)[:, None]
    tracks = [Track("t0", "synthetic", 0, xy, int(region_of(xy[-1])))]
    preds = {"mif": make_predictor("mif-ilm", nti=34)}
    spec = WindowSpec(horizons=PLANNER_HORIZONS, nll_horizons=("h10", "h20", "h30"))
    row = report.long_horizon(run_filtering(tracks, preds, spec), ["mif"])[0]
    assert list(row)[2:8] == ["AOE 1 s", "FOE 1 s", "AOE 2 s", "FOE 2 s", "AOE 3 s", "FOE 3 s"]
    assert all(isinstance(row[f"NLL {k} s"], float) for k in (1, 2, 3))
    assert row["NLL 4 s"] == "n/a"
    plain = report.long_horizon(run_filtering(tracks, preds, WindowSpec()), ["mif"])[0]
    assert list(plain) == ["method", "NTI", "AOE 2 s", "FOE 2 s", "AOE 5 s", "FOE 5 s",
                           "AOE to end", "FOE to end", "windows 5 s"]
