from __future__ import annotations

import numpy as np
import pytest

from crowdnav_mif import metrics
from crowdnav_mif.forum import REGION_CENTRES, adjacent
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.mif import MIFPredictor, log_normalise, systematic_resample


def _walk(points: list[np.ndarray], speed: float = 0.12, noise: float = 0.01, seed: int = 0):
    """Piecewise straight walk through ``points`` at ``speed`` m/step with position noise."""
    rng = np.random.default_rng(seed)
    out = [points[0][None]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(int(np.linalg.norm(b - a) / speed), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    xy = np.concatenate(out)
    return xy + rng.normal(scale=noise, size=xy.shape)


def _run(pred: MIFPredictor, xy: np.ndarray, seed: int = 0, pid: int = 0) -> list[np.ndarray]:
    pred.reset(np.random.default_rng(seed))
    beliefs = []
    for p in xy:
        pred.update([pid], p[None])
        beliefs.append(pred.belief(pid))
    return beliefs


def test_registry_presets_and_config():
    p = make_predictor("mif-ilm")
    assert isinstance(p, MIFPredictor) and p.name == "mif-ilm"
    assert p.config["n_particles"] == 340 and p.config["t_f"] == 20
    assert p.cache_key()["motion"] == {"name": "ilm"}
    with pytest.raises(ValueError, match="unknown key 'tauu'"):
        make_predictor("mif-ilm", tauu=1.0)
    with pytest.raises(ValueError, match="p_mutation"):
        make_predictor("mif-ilm", p_mutation=2.0)


def test_backward_window_config_and_cache_key():
    from crowdnav_mif.predictors.mif import VERSION
    from crowdnav_mif.predictors.wlstm import WLSTMModel

    wl = WLSTMModel.untrained(seed=0, identity=True)
    tuned, paper = (make_predictor("mif-wlstm", motion=wl, algorithm=a) for a in ("tuned", "paper"))
    assert tuned.config["backward_window"] == 5 and paper.config["backward_window"] == 0
    assert tuned.config["goal_slots"] == 3 and paper.config["goal_slots"] == 10
    assert tuned.config["goal_slots_rest"] == 1 and paper.config["goal_slots_rest"] is None
    assert tuned.config["filter_goal_slots"] == 1 and paper.config["filter_goal_slots"] == 3
    # a key the paper algorithm does not use stays out of its cache key (old caches stay valid)
    assert "goal_slots_rest" not in paper.cache_key()["config"]
    assert tuned.cache_key()["config"]["goal_slots_rest"] == 1
    # both algorithms default to float32 recurrences (bf16 is an option)
    assert tuned.config["precision"] == "fp32" and paper.config["precision"] == "fp32"
    assert tuned.cache_key()["version"] == VERSION
    assert tuned.cache_key() != make_predictor("mif-wlstm", motion=wl,
                                               backward_window=0).cache_key()
    with pytest.raises(ValueError, match="backward_window must be an integer >= 0"):
        make_predictor("mif-wlstm", motion=wl, backward_window=-1)
    with pytest.raises(ValueError, match="unknown key 'backward_windw'"):
        make_predictor("mif-wlstm", motion=wl, backward_windw=10)


def test_pedestrian_streams_make_a_pedestrian_independent_of_the_others():
    from crowdnav_mif.predictors.mif import pedestrian_rng

    rng = np.random.default_rng(0)
    walk = np.array([1.0, 1.0]) + np.cumsum(np.full((60, 2), 0.1), axis=0)
    other = walk[::-1] + rng.normal(0, 0.01, walk.shape)
    out = []
    for peds in (1, 2):
        p = make_predictor("mif-ilm")
        p.reset(np.random.default_rng(peds))  # a different shared stream each time
        p.set_pedestrian_rng(0, pedestrian_rng(7, "day", 0))
        for t in range(60):
            p.update(np.arange(peds), np.stack([walk[t], other[t]])[:peds])
        out.append((p.particle_intentions(0), p.predict(20).positions[0]))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    p.update([1], other[:1])  # pedestrian 0 leaves: its stream goes with it
    assert 0 not in p._ped_rng


def test_filter_goal_slots_default_follows_the_motion_model():
    from crowdnav_mif.predictors.wlstm import WLSTMModel

    assert make_predictor("mif-ilm").config["filter_goal_slots"] == 10
    wl = WLSTMModel.untrained(seed=0, identity=True)
    assert make_predictor("mif-wlstm", motion=wl, algorithm="paper").config[
        "filter_goal_slots"] == 3
    # the tuned algorithm sets its own (1: docs/mif.md "Fewer LSTM rows per point")
    assert make_predictor("mif-wlstm", motion=wl).config["filter_goal_slots"] == 1
    p = make_predictor("mif-wlstm", motion=wl, filter_goal_slots=10)
    assert p.cache_key()["config"]["filter_goal_slots"] == 10
    with pytest.raises(ValueError, match="filter_goal_slots"):
        make_predictor("mif-ilm", filter_goal_slots=0)


def test_goal_slots_rest_bounds_the_forecast_rows_below_the_top_intention():
    """nti 3: the top intention gets ``goal_slots`` goal samples, the next two
    ``goal_slots_rest`` each, so a pedestrian's forecast has at most 2 + 1 + 1 rows (before
    the first filter iteration, when the three kept intentions have 10 particles each)."""
    walk = np.array([3.0, 4.0]) + np.cumsum(np.full((10, 2), 0.08), axis=0)
    rows, tops = {}, {}
    for rest in (1, 2):
        p = make_predictor("mif-ilm", algorithm="tuned", nti=3, goal_slots=2,
                           goal_slots_rest=rest)
        p.reset(np.random.default_rng(0))
        for t in range(10):
            p.update([0], walk[t : t + 1])
        pred = p.predict(20)
        rows[rest] = p.last_forecast_rows
        top = p.top_intentions(0, 3)
        tops[rest] = top
        assert len(np.unique(pred.intention[0][pred.weights[0] > 0])) <= 3
    assert rows == {1: 4, 2: 6}
    np.testing.assert_array_equal(tops[1], tops[2])  # the same kept intentions
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="goal_slots_rest"):
            make_predictor("mif-ilm", goal_slots_rest=bad)


def test_log_normalise_never_nan_and_resample_in_range():
    for scale in (0.0, 1.0, 1e3, 1e9):
        w = log_normalise(-scale * np.array([0.1, 5.0, 50.0, 0.1]))
        assert np.isfinite(w).all() and w.sum() == pytest.approx(1.0) and w.max() > 0
    idx = systematic_resample(np.array([0.0, 1.0, 0.0]), np.random.default_rng(0))
    assert (idx == 1).all()
    idx = systematic_resample(np.full(8, 1 / 8), np.random.default_rng(0))
    np.testing.assert_array_equal(np.sort(idx), np.arange(8))


@pytest.mark.parametrize("tau", [0.0, 1.0, 1e6])
def test_invariants_shapes_and_normalisation(tau):
    xy = _walk([REGION_CENTRES[2], REGION_CENTRES[19]])
    p = make_predictor("mif-ilm", tau=tau, nti=3)
    p.reset(np.random.default_rng(0))
    for t in range(60):
        ids = [0, 1] if t < 40 else [1]  # pedestrian 0 leaves at t = 40
        p.update(ids, np.stack([xy[t], xy[t] + 0.5])[: len(ids)] if t < 40 else xy[t][None])
        if t in (5, 30, 59):
            pr = p.predict(12)
            n = len(ids)
            assert pr.positions.shape == (n, 340, 12, 2) and pr.weights.shape == (n, 340)
            assert pr.belief.shape == (n, 34) and pr.intention.shape == (n, 340)
            np.testing.assert_allclose(pr.weights.sum(1), 1.0)
            np.testing.assert_allclose(pr.belief.sum(1), 1.0)
            assert np.isfinite(pr.positions).all()
            # padding carries zero weight; used samples carry the top-3 intentions only
            top = pr.top_intentions(3)
            if p.iterations(int(pr.ids[0])) > 0:
                assert np.isin(pr.intention[0][pr.weights[0] > 0], top[0]).all()
    assert 0 not in p._state  # forgotten


def test_prior_before_first_iteration():
    p = make_predictor("mif-ilm", nti=1)
    p.reset(np.random.default_rng(0))
    xy = _walk([REGION_CENTRES[2], REGION_CENTRES[19]])
    for t in range(21):  # < t_f + warmup points
        p.update([3], xy[t][None])
    np.testing.assert_allclose(p.belief(3), np.full(34, 1 / 34))
    pr = p.predict(5)
    assert (pr.weights[0] > 0).all()  # all particles before the first iteration
    p.update([3], xy[21][None])
    assert p.iterations(3) == 1


def test_seeded_determinism():
    xy = _walk([REGION_CENTRES[5], REGION_CENTRES[20]])
    a = make_predictor("mif-ilm", tau=1.0)
    b = make_predictor("mif-ilm", tau=1.0)
    ba, bb = _run(a, xy, seed=7), _run(b, xy, seed=7)
    np.testing.assert_array_equal(np.stack(ba), np.stack(bb))
    pa, pb = a.predict(10), b.predict(10)
    np.testing.assert_array_equal(pa.positions, pb.positions)
    bc = _run(a, xy, seed=8)
    assert not np.array_equal(np.stack(ba), np.stack(bc))
    # offline replay == online
    off = b.predict_offline([xy], 10, np.random.default_rng(7))
    np.testing.assert_array_equal(off.positions, pa.positions)


def test_belief_converges_to_true_goal():
    xy = _walk([REGION_CENTRES[3], REGION_CENTRES[20]])
    beliefs = _run(make_predictor("mif-ilm", tau=10.0), xy)
    top = int(np.argmax(beliefs[-1]))
    assert adjacent(top, 20)
    assert beliefs[-1][[19, 20, 21]].sum() > 0.9


def _switch_time(beliefs: list[np.ndarray], new: int, after: int) -> int | None:
    for t in range(after, len(beliefs)):
        if adjacent(int(np.argmax(beliefs[t])), new):
            return t
    return None


def test_mutation_recovers_after_intention_switch():
    # walk from region 2 toward region 19 (top), then turn to region 11 (right side)
    start, first, new = REGION_CENTRES[2], REGION_CENTRES[19], REGION_CENTRES[11]
    mid = start + 0.55 * (first - start)
    xy = _walk([start, mid, new], seed=1)
    change = int(np.linalg.norm(mid - start) / 0.12)
    with_imm = _run(make_predictor("mif-ilm", tau=10.0, p_mutation=0.01), xy)
    without = _run(make_predictor("mif-ilm", tau=10.0, p_mutation=0.0), xy)
    assert adjacent(int(np.argmax(with_imm[change - 1])), 19)
    t_imm = _switch_time(with_imm, 11, change)
    t_no = _switch_time(without, 11, change)
    assert t_imm is not None
    assert t_no is None or t_no > t_imm


def test_dedup_matches_plain_within_noise():
    """goal_slots=10 (deduplicated rows) vs goal_slots=340 (plain): same accuracy."""
    res = {}
    for slots in (10, 340):
        hits, aoes = [], []
        for k, (i, j) in enumerate([(2, 19), (5, 24), (12, 28), (17, 1), (22, 9), (30, 14)]):
            xy = _walk([REGION_CENTRES[i], REGION_CENTRES[j]], seed=k, noise=0.03)
            obs, fut = xy[:-20], xy[-20:]
            p = make_predictor("mif-ilm", tau=1.0, nti=34, goal_slots=slots,
                               filter_goal_slots=slots)
            pr = p.predict_offline([obs], 20, np.random.default_rng(k))
            hits.append(metrics.top_k_correct(pr.belief[0], j, 1))
            aoes.append(metrics.sample_errors(pr.positions[0], fut, pr.weights[0]).mean_aoe)
        res[slots] = (np.mean(hits), np.mean(aoes))
    assert res[10][0] == res[340][0] == 1.0
    assert res[10][1] == pytest.approx(res[340][1], rel=0.1, abs=0.03)


def test_rows_are_deduplicated():
    xy = _walk([REGION_CENTRES[3], REGION_CENTRES[20]])
    p = make_predictor("mif-ilm", tau=10.0)
    p.reset(np.random.default_rng(0))
    rows = []
    for t in range(len(xy)):
        p.update([0], xy[t][None])
        rows.append(p.last_filter_rows)
    assert rows[21] == 340  # first iteration: every (intention, slot) once
    assert max(rows[40:]) < 60  # converged: about one intention x 10 slots plus mutants
    plain = make_predictor("mif-ilm", tau=10.0, goal_slots=340, filter_goal_slots=340)
    plain.reset(np.random.default_rng(0))
    for t in range(30):
        plain.update([0], xy[t][None])
    assert plain.last_filter_rows == 340


def test_motion_model_failure_is_raised():
    class Broken:
        name = "broken"

        def predict_future(self, observed, goals, t_go, max_steps=None):
            return np.full((len(goals), max_steps, 2), np.nan)

    p = MIFPredictor(motion=Broken())
    p.reset(np.random.default_rng(0))
    xy = _walk([REGION_CENTRES[3], REGION_CENTRES[20]])
    with pytest.raises(Exception, match="non-finite"):
        for t in range(30):
            p.update([0], xy[t][None])


def test_chunked_model_calls_equal_one_call():
    xy = [_walk([REGION_CENTRES[i], REGION_CENTRES[j]], seed=i)
          for i, j in ((2, 19), (5, 24), (12, 28))]
    n = min(len(a) for a in xy)
    res = []
    for budget in (10**9, 500):
        p = make_predictor("mif-ilm", max_row_steps=budget, nti=34)
        p.reset(np.random.default_rng(0))
        for t in range(n):
            p.update([0, 1, 2], np.stack([a[t] for a in xy]))
        res.append((np.stack([p.belief(k) for k in range(3)]), p.predict(15).positions))
    np.testing.assert_array_equal(res[0][0], res[1][0])
    np.testing.assert_array_equal(res[0][1], res[1][1])


def test_update_rejects_bad_input_naming_the_ids():
    p = make_predictor("cv")
    p.reset(np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"NaN or inf \(ids \[7\]\)"):
        p.update([3, 7], np.array([[0.0, 1.0], [np.nan, 2.0]]))
    with pytest.raises(ValueError, match=r"duplicate ids \[4\]"):
        p.update([4, 4], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="2 ids but 1 positions"):
        p.update([1, 2], np.zeros((1, 2)))
    p.update([1], np.zeros((1, 2)))  # the failed calls changed nothing
    assert p.history(1).shape == (1, 2)
