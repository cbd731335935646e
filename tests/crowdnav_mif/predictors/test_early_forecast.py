"""Forecasts before a pedestrian's first filter iteration: all particles or the kept ones."""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_mif.forum import REGION_CENTRES
from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.ilm import ILMModel

# tuned options that need no learned model: the empirical prior ranks the intentions
TUNED_ILM = {"algorithm": "tuned", "anchor_steps": 0}


class GoalBlind:
    """A motion model whose rows depend on the history and the time-to-go only.

    With the heuristic time-to-go (to the region centre) a row is a function of the
    intention, so forecasts do not depend on the goal draws: "all" and "kept" must agree
    exactly on the kept intentions, whatever the random stream.
    """

    name = "goal-blind"

    def predict_future(self, observed, goals, t_go, max_steps=None):
        steps = int(max_steps or np.max(t_go))
        k = np.arange(1, steps + 1)[None, :, None]
        last = np.stack([h[-1] for h in observed])[:, None]
        return last + 0.001 * np.asarray(t_go, float)[:, None, None] * k * np.array([1.0, 0.5])


def _line(n: int = 30) -> np.ndarray:
    return np.linspace(REGION_CENTRES[2], REGION_CENTRES[19], 80)[:n]


def _feed(p, xy: np.ndarray, seed: int = 0) -> None:
    p.reset(np.random.default_rng(seed))
    for pt in xy:
        p.update([0, 1], np.stack([pt, pt + 0.7]))


def test_algorithms_choose_the_early_forecast():
    assert make_predictor("mif-ilm").config["early_forecast"] == "all"  # paper
    assert make_predictor("mif-ilm", **TUNED_ILM).config["early_forecast"] == "kept"
    p = make_predictor("mif-ilm", **TUNED_ILM, early_forecast="all")
    assert p.cache_key()["config"]["early_forecast"] == "all"
    with pytest.raises(ValueError, match="early_forecast must be one of"):
        make_predictor("mif-ilm", early_forecast="some")


@pytest.mark.parametrize("nti", [1, 3])
def test_kept_forecasts_the_priors_top_intentions_with_a_full_prediction(nti):
    p = make_predictor("mif-ilm", **TUNED_ILM, nti=nti)
    _feed(p, _line(10))
    pr = p.predict(15)
    assert p.iterations(0) == 0
    assert pr.positions.shape == (2, 340, 15, 2) and pr.weights.shape == (2, 340)
    np.testing.assert_allclose(pr.weights.sum(1), 1.0)
    np.testing.assert_allclose(pr.belief.sum(1), 1.0)
    prior_top = np.argsort(-p.prior, kind="stable")[:nti]
    for i in range(2):
        used = np.unique(pr.intention[i][pr.weights[i] > 0])
        np.testing.assert_array_equal(np.sort(used), np.sort(prior_top))
        assert np.isin(pr.intention[i], prior_top).all()  # padding copies the kept ones
        np.testing.assert_array_equal(p.top_intentions(i, nti), prior_top)
    assert p.last_forecast_rows <= 2 * nti * p.config["goal_slots"]


def test_all_keeps_every_particle_before_the_first_iteration():
    p = make_predictor("mif-ilm", **TUNED_ILM, nti=1, early_forecast="all")
    _feed(p, _line(10))
    assert (p.predict(5).weights > 0).all()


def test_kept_equals_all_on_the_kept_intentions_when_draws_do_not_matter():
    out = {}
    for early in ("all", "kept"):
        p = make_predictor("mif-ilm", motion=GoalBlind(), algorithm="paper",
                           intention_prior="empirical", nti=3, early_forecast=early)
        rows = []
        for n in (10, 21, 30):  # before, just before, after the first iteration
            _feed(p, _line(n))
            pr = p.predict(12)
            rows.append((pr, p.top_intentions(0, 3)))
        out[early] = rows
    for (a, top), (b, top_b) in zip(out["all"], out["kept"], strict=True):
        np.testing.assert_array_equal(top, top_b)
        np.testing.assert_array_equal(a.belief, b.belief)
        for i in range(2):
            for g in top.tolist():
                pa = a.positions[i][(a.intention[i] == g) & (a.weights[i] > 0)]
                pb = b.positions[i][(b.intention[i] == g) & (b.weights[i] > 0)]
                assert len(pa) == len(pb) > 0
                np.testing.assert_array_equal(pa, pb)


def test_kept_forecasts_are_the_same_distribution():
    """With the ILM and random goal draws: the kept intention's mean path over seeds.

    Pedestrian 1's goals are drawn after pedestrian 0's rows (340 or 10 of them), so its
    draws differ between the two; its mean forecast must agree within the seed noise.
    """
    means = {}
    for early in ("all", "kept"):
        acc = []
        for seed in range(30):
            p = make_predictor("mif-ilm", motion=ILMModel(), **TUNED_ILM, nti=1,
                               early_forecast=early)
            _feed(p, _line(12), seed)
            pr = p.predict(20)
            g = int(p.top_intentions(1, 1)[0])
            sel = (pr.intention[1] == g) & (pr.weights[1] > 0)
            acc.append(pr.positions[1][sel].mean(axis=0))
        means[early] = np.stack(acc)
    assert not np.array_equal(means["all"], means["kept"])  # other draws
    diff = np.abs(means["all"].mean(0) - means["kept"].mean(0)).max()
    sd = means["all"].std(0).max() / np.sqrt(30)
    assert diff < 4 * sd
