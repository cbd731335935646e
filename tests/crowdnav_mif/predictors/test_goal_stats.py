"""The fitted goal statistics (learned time-to-go, end-point goals) and the tuned MIF."""

from __future__ import annotations

import json

import numpy as np
import pytest

from crowdnav_mif.data.types import Track
from crowdnav_mif.forum import REGION_CORNERS, REGION_SIZE, region_of
from crowdnav_mif.predictors import PredictorError, make_predictor
from crowdnav_mif.predictors.goal_stats import (
    EndPointSampler,
    GoalStats,
    TimeToGoModel,
    fit_goal_stats,
    training_cuts,
)
from crowdnav_mif.predictors.ilm import ILMModel
from crowdnav_mif.predictors.mif import ALGORITHMS


def _straight_tracks(n: int = 40, seed: int = 0) -> list[Track]:
    """Straight walks at a constant speed (0.06-0.16 m/step) ending inside a region."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        region = int(rng.integers(0, 34))
        end = REGION_CORNERS[region] + rng.uniform(0.2, 1.3, 2)
        speed, steps = rng.uniform(0.06, 0.16), int(rng.integers(40, 120))
        ang = rng.uniform(0, 2 * np.pi)
        d = np.array([np.cos(ang), np.sin(ang)])
        xy = end - d * speed * np.arange(steps - 1, -1, -1)[:, None]
        out.append(Track(f"syn:{k}", "synthetic", 0, xy, int(region_of(end))))
    return out


def test_learned_time_to_go_recovers_distance_over_speed():
    """On straight constant-speed walks the remaining steps are d / v: the fit is exact."""
    train, held_out = _straight_tracks(40, seed=0), _straight_tracks(10, seed=1)
    model = TimeToGoModel.fit(*training_cuts(train))
    assert model.residual_sd < 1e-6
    hists, goals, rem = training_cuts(held_out, first=5, stride=7)
    pred = np.array([model.predict(h, g[None])[0] for h, g in zip(hists, goals, strict=True)])
    assert np.abs(pred - rem).max() <= 1


def test_learned_time_to_go_scales_with_a_known_slowdown():
    """Walks that take twice d / v (half speed at the end, unseen in the history) fit 2 d / v."""
    rng = np.random.default_rng(3)
    hists, goals, rem = [], [], []
    for _ in range(300):
        v, d = rng.uniform(0.06, 0.16), rng.uniform(1.0, 12.0)
        h = np.stack([np.zeros(20), v * np.arange(-19, 1)], axis=1)
        hists.append(h)
        goals.append([0.0, d])
        rem.append(2 * d / v)
    model = TimeToGoModel.fit(hists, np.array(goals), np.array(rem))
    h = np.stack([np.zeros(20), 0.1 * np.arange(-19, 1)], axis=1)
    assert model.predict(h, np.array([[0.0, 5.0]]))[0] == pytest.approx(100, abs=1)


def test_end_point_sampler_follows_the_empirical_distribution():
    corner = REGION_CORNERS[5]
    cell_lo = corner + np.array([2, 3]) * (REGION_SIZE / 6)  # column 2, row 3 of 6 x 6
    pts = cell_lo + np.random.default_rng(0).uniform(0, REGION_SIZE / 6, (1000, 2))
    sampler = EndPointSampler.fit(pts, grid=6, alpha=0.5)
    assert sampler.counts[5] == 1000 and sampler.counts.sum() == 1000
    assert sampler.probs[5, 3 * 6 + 2] == pytest.approx(1000.5 / (1000 + 36 * 0.5))
    rng = np.random.default_rng(1)
    g = sampler.sample(np.full(4000, 5), rng)
    in_cell = np.all((g >= cell_lo) & (g <= cell_lo + REGION_SIZE / 6), axis=1)
    assert in_cell.mean() == pytest.approx(1000.5 / 1018, abs=0.02)
    # a region without end points: uniform in its box (smoothing only)
    g7 = sampler.sample(np.full(4000, 7), rng)
    assert (region_of(g7) == 7).all()
    assert g7.mean(axis=0) == pytest.approx(REGION_CORNERS[7] + REGION_SIZE / 2, abs=0.03)
    assert sampler.mean_points()[7] == pytest.approx(REGION_CORNERS[7] + REGION_SIZE / 2)
    assert (region_of(sampler.sample(np.arange(34), rng)) == np.arange(34)).all()


def test_save_load_round_trip_and_verification(tmp_path):
    stats = fit_goal_stats(_straight_tracks(30), {"split": "synthetic"})
    path = tmp_path / "gs.json"
    digest = stats.save(path)
    back = GoalStats.load(path)
    assert back.digest() == digest == stats.digest()
    assert np.array_equal(back.time_to_go.coef, stats.time_to_go.coef)
    assert np.array_equal(back.goals.probs, stats.goals.probs)
    doc = json.loads(path.read_text())
    doc["ttg_coef"][1] += 1e-3  # a changed coefficient no longer matches the digest
    path.write_text(json.dumps(doc))
    with pytest.raises(PredictorError, match="SHA-256 does not match"):
        GoalStats.load(path)
    path.write_text("{not json")
    with pytest.raises(PredictorError, match="cannot load"):
        GoalStats.load(path)


def test_shipped_goal_stats_load_with_a_train_split_card():
    stats = GoalStats.load()
    assert stats.card["split"]["fitted_on"] == "train"
    assert stats.card["split"]["mode"] == "by-time"
    assert stats.goals.probs.shape == (34, 36)


class _Recorder(ILMModel):
    """ILM that records every call's histories, goals and times-to-go."""

    def __init__(self) -> None:
        self.calls: list[tuple[list[np.ndarray], np.ndarray, np.ndarray]] = []

    def predict_future(self, observed, goals, t_go, max_steps=None):
        self.calls.append((list(observed), np.asarray(goals), np.asarray(t_go)))
        return super().predict_future(observed, goals, t_go, max_steps)


def _straight(n: int = 40) -> np.ndarray:
    return np.stack([np.linspace(3.0, 8.0, n), np.full(n, 6.0)], axis=1)


def test_algorithm_presets_and_validation():
    paper = make_predictor("mif-ilm")
    assert {k: paper.config[k] for k in ALGORITHMS["paper"]} == ALGORITHMS["paper"]
    assert paper.goal_stats is None and "goal_stats" not in paper.cache_key()
    tuned = make_predictor("mif-ilm", algorithm="tuned")
    assert {k: tuned.config[k] for k in ALGORITHMS["tuned"]} == ALGORITHMS["tuned"]
    assert tuned.cache_key()["goal_stats"] == tuned.goal_stats.digest()
    mixed = make_predictor("mif-ilm", algorithm="tuned", anchor_steps=0)
    assert mixed.config["anchor_steps"] == 0 and mixed.config["time_to_go"] == "learned"
    with pytest.raises(ValueError, match="algorithm must be one of"):
        make_predictor("mif-ilm", algorithm="best")
    with pytest.raises(ValueError, match="time_to_go must be one of"):
        make_predictor("mif-ilm", time_to_go="oracle")
    with pytest.raises(ValueError, match="anchor_steps must be an integer >= 0"):
        make_predictor("mif-ilm", anchor_steps=-1)


def test_learned_time_to_go_and_goals_reach_the_motion_model():
    """Filter and forecast rows get the statistic's T_g toward their own sampled goal."""
    rec = _Recorder()
    p = make_predictor("mif-ilm", motion=rec, time_to_go="learned", goal_sampling="empirical")
    p.reset(np.random.default_rng(0))
    for pt in _straight():
        p.update([0], pt[None])
    p.predict(20)
    assert len(rec.calls) >= 2  # filter iterations and the forecast
    model = p.goal_stats.time_to_go
    for observed, goals, t_go in rec.calls:
        expect = [model.predict(h, g[None])[0] for h, g in zip(observed, goals, strict=True)]
        assert np.array_equal(t_go, expect)
        assert (region_of(goals) >= 0).all()
    heur = _Recorder()
    q = make_predictor("mif-ilm", motion=heur)  # paper: T_g per region, not per goal
    q.reset(np.random.default_rng(0))
    for pt in _straight():
        q.update([0], pt[None])
    assert not np.array_equal(heur.calls[0][2], rec.calls[0][2])


def test_anchoring_blends_from_constant_velocity():
    xy = _straight()
    k = 10
    out = {}
    for steps in (0, k):
        p = make_predictor("mif-ilm", anchor_steps=steps)
        p.reset(np.random.default_rng(0))
        for pt in xy:
            p.update([0], pt[None])
        out[steps] = p.predict(20).positions[0]
    v = xy[-1] - xy[-2]
    cv = xy[-1] + np.arange(1, 21)[:, None] * v
    a = np.minimum(np.arange(1, 21) / k, 1.0)[None, :, None]
    assert np.allclose(out[k], cv + a * (out[0] - cv))
    assert np.array_equal(out[k][:, k:], out[0][:, k:])


@pytest.mark.parametrize("algorithm", ["paper", "tuned"])
def test_huge_coordinates_raise_predictor_error(algorithm):
    p = make_predictor("mif-ilm", algorithm=algorithm)
    p.reset(np.random.default_rng(0))
    with pytest.raises(PredictorError, match="not finite"):
        for t in range(30):
            p.update([0], np.array([[1e200 * (1 + 0.01 * t), 1e200]]))
        p.predict(5)


@pytest.mark.parametrize("name", ["mif-ilm", "cv"])
def test_horizon_must_be_positive(name):
    p = make_predictor(name)
    p.reset(np.random.default_rng(0))
    p.update([0], np.zeros((1, 2)))
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="horizon must be an integer >= 1"):
            p.predict(bad)


def test_empirical_intention_prior_initialises_and_mutates_by_the_prior():
    p = make_predictor("mif-ilm", intention_prior="empirical", prior_uniform_share=0.5)
    counts = p.goal_stats.goals.counts
    prior = 0.5 * counts / counts.sum() + 0.5 / 34
    assert p.prior == pytest.approx(prior)
    p.reset(np.random.default_rng(0))
    p.update([0], np.array([[5.0, 5.0]]))
    share = np.bincount(p.particle_intentions(0), minlength=34) / p.n_samples
    assert np.abs(share - prior).max() <= 1.0 / p.n_samples + 1e-12  # stratified
    assert p.belief(0) == pytest.approx(share)
    current = np.repeat(np.arange(34), 300)
    new = p._mutate_by_prior(current, np.random.default_rng(1))
    assert not np.any(new == current)
    # mutants of a rare region land by the prior over the others
    freq = np.bincount(new, minlength=34) / len(new)
    assert freq[int(np.argmax(prior))] > freq[int(np.argmin(prior))]


@pytest.mark.parametrize(("name", "expect"), [
    ("mif-ilm", (227333.6125669984, 2086572.3208260464, [10, 21], 0.9941176470588236)),
    ("mif-wlstm", (218524.68726739028, 1932128.334198464, [11, 21], 1.0)),
])
def test_paper_algorithm_reproduces_the_code_before_the_tuned_options(name, expect):
    """Fingerprint of a forecast computed by the MIF before ``algorithm`` existed."""
    from crowdnav_mif.predictors.wlstm import WLSTMModel

    motion = {"motion": WLSTMModel.untrained(seed=0)} if name == "mif-wlstm" else {}
    p = make_predictor(name, algorithm="paper", **motion)
    p.reset(np.random.default_rng(0))
    t = np.arange(60)
    xy = np.stack([3.0 + 0.11 * t, 6.0 + 0.5 * np.sin(t / 15.0)], axis=1)
    for pt in xy:
        p.update([0, 1], np.stack([pt, pt[::-1] + 1.0]))
    pr = p.predict(20)
    assert float(pr.positions.sum()) == pytest.approx(expect[0], rel=1e-7)
    assert float((pr.positions ** 2).sum()) == pytest.approx(expect[1], rel=1e-7)
    assert np.argmax(pr.belief, 1).tolist() == expect[2]
    assert float(pr.belief.max()) == pytest.approx(expect[3])


def test_anchor_confidence_scales_the_intention_share():
    xy = _straight()
    out, beliefs = {}, {}
    for g in (0.0, 1.0):
        p = make_predictor("mif-ilm", anchor_steps=10, anchor_confidence=g)
        p.reset(np.random.default_rng(0))
        for pt in xy:
            p.update([0], pt[None])
        pr = p.predict(20)
        out[g], beliefs[g] = pr.positions[0], pr.belief[0]
    p0 = make_predictor("mif-ilm")
    p0.reset(np.random.default_rng(0))
    for pt in xy:
        p0.update([0], pt[None])
    raw = p0.predict(20).positions[0]
    b = beliefs[1.0]
    top = int(np.argmax(b))
    conf = b[[top - 1, top, (top + 1) % 34]].sum()
    cv = xy[-1] + np.arange(1, 21)[:, None] * (xy[-1] - xy[-2])
    a = np.minimum(np.arange(1, 21) / 10, 1.0)[None, :, None]
    assert np.allclose(out[1.0], cv + a * conf * (raw - cv))
    assert np.allclose(out[0.0], cv + a * (raw - cv))


def test_lstm_anchor_starts_from_the_lstm_forecast():
    xy = _straight()
    p = make_predictor("mif-ilm", anchor="lstm", anchor_steps=1000)
    p.reset(np.random.default_rng(0))
    lstm = make_predictor("lstm")
    lstm.reset(np.random.default_rng(0))
    for pt in xy:
        p.update([0], pt[None])
        lstm.update([0], pt[None])
    got, ref = p.predict(5).positions[0], lstm.predict(5).positions[0, 0]
    # 1/1000 of the intention-driven forecast at step 1: within a few mm of the LSTM's
    assert np.abs(got[:, 0] - ref[0]).max() < 0.01
    assert "anchor_model" in p.cache_key()
