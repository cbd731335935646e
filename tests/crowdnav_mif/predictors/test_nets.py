"""Warp LSTM / displacement LSTM modules and the WLSTM motion model."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from models_fakes import one_torch_thread  # noqa: F401

from crowdnav_mif.predictors.ilm import ILMModel, ilm_future
from crowdnav_mif.predictors.nets import DisplacementLSTM, WarpLSTM, build_net
from crowdnav_mif.predictors.wlstm import (
    STAGE_THRESHOLDS,
    WLSTMModel,
    nominal_trajectory,
    select_stage,
)

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _walk(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.array([3.0, 4.0]) + np.cumsum(rng.normal(0.1, 0.03, (n, 2)), axis=0)


def test_warp_lstm_shapes_and_identity_at_init():
    torch.manual_seed(0)
    net = WarpLSTM()  # zero-initialised output layer: the identity
    x = torch.randn(3, 7, 2) * 3 + 5
    lens = torch.tensor([7, 4, 1])
    y = net(x, lens)
    assert y.shape == (3, 7, 2)
    torch.testing.assert_close(y, x)
    net2 = WarpLSTM(zero_init=False)
    assert not torch.allclose(net2(x, lens)[0], x[0])


def test_warp_lstm_padding_does_not_leak():
    torch.manual_seed(0)
    net = WarpLSTM(zero_init=False)
    x = torch.randn(1, 5, 2)
    padded = torch.cat([x, torch.full((1, 3, 2), 99.0)], dim=1)
    a = net(x, torch.tensor([5]))
    b = net(padded, torch.tensor([5]))
    torch.testing.assert_close(a, b[:, :5])
    torch.testing.assert_close(b[:, 5:], padded[:, 5:])


@pytest.mark.parametrize("goal_input", [False, True])
def test_displacement_lstm_rollout_shapes(goal_input):
    torch.manual_seed(0)
    net = DisplacementLSTM(goal_input=goal_input)
    hist = torch.randn(4, 6, 2)
    lens = torch.tensor([6, 3, 2, 1])
    goals = torch.randn(4, 2) if goal_input else None
    y = net(hist, lens, steps=9, goals=goals)
    assert y.shape == (4, 9, 2) and torch.isfinite(y).all()
    # padding past a row's length changes nothing
    hist2 = hist.clone()
    hist2[1, 3:] = 50.0
    torch.testing.assert_close(net(hist2, lens, 9, goals)[1], y[1])


def test_build_net_round_trip_config():
    for kind in ("wlstm", "lstm", "ilstm"):
        net = build_net(kind)
        again = build_net(kind, net.config())
        assert again.config() == net.config()
    with pytest.raises(ValueError, match="unknown network kind 'x'"):
        build_net("x")


def test_stage_thresholds():
    obs = np.array([1, 1, 10, 10, 10, 10, 10, 30])
    # ratio:          1/8=.125 (->25), 10/90=.111 (->0), .2, .375 (->50), .5, .625 (->75), .75
    tgo = np.array([7, 8, 80, 40, 10, 6, 4, 10])
    ratio = obs / (obs + tgo)
    expected = np.searchsorted(STAGE_THRESHOLDS, ratio, side="right")
    got = select_stage(obs, tgo)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(select_stage([1, 10, 3, 10, 5, 10], [7, 80, 5, 10, 3, 4]),
                                  [1, 0, 2, 2, 3, 3])


def test_nominal_trajectory_ends_at_goal():
    h = np.array([[0.0, 0.0], [1.0, 0.0]])
    nom = nominal_trajectory(h, np.array([5.0, 0.0]), 4)
    np.testing.assert_allclose(nom[:, 0], [0, 1, 2, 3, 4, 5])


def _rows(rng):
    hists = [_walk(rng, n) for n in (1, 2, 7, 40, 90)]
    obs, goals, tgo = [], [], []
    for h in hists:
        for _ in range(6):
            obs.append(h)
            goals.append(rng.uniform(0, 15, 2))
            tgo.append(int(rng.integers(1, 120)))
    return obs, np.array(goals), np.array(tgo)


@pytest.mark.parametrize("max_steps", [None, 1, 20, 150])
def test_fast_path_equals_plain_bidirectional_forward(max_steps):
    rng = np.random.default_rng(0)
    model = WLSTMModel.untrained(seed=3, identity=False)
    obs, goals, tgo = _rows(rng)
    fast = model.predict_future(obs, goals, tgo, max_steps)
    ref = model.predict_future_reference(obs, goals, tgo, max_steps)
    assert fast.shape == (len(obs), max_steps or tgo.max(), 2)
    assert np.abs(fast - ref).max() < 1e-4
    # the stages really differ (each loads its own weights)
    assert not np.allclose(model.warp(0, [obs[-1]])[0], model.warp(3, [obs[-1]])[0])


def test_duplicates_and_copies_give_identical_rows():
    rng = np.random.default_rng(1)
    model = WLSTMModel.untrained(seed=0)
    h = _walk(rng, 30)
    g = np.array([[10.0, 10.0], [2.0, 9.0]])
    obs = [h, h.copy(), h, list(map(tuple, h))]
    out = model.predict_future(obs, g[[0, 0, 1, 1]], np.array([50, 50, 60, 60]), 20)
    np.testing.assert_array_equal(out[0], out[1])
    np.testing.assert_allclose(out[2], out[3], atol=1e-12)
    single = model.predict_future([h], g[:1], np.array([50]), 20)
    np.testing.assert_allclose(single[0], out[0], atol=1e-5)


def test_identity_model_equals_ilm():
    rng = np.random.default_rng(2)
    obs, goals, tgo = _rows(rng)
    out = WLSTMModel.untrained(identity=True).predict_future(obs, goals, tgo, 30)
    np.testing.assert_allclose(out, ILMModel().predict_future(obs, goals, tgo, 30), atol=1e-5)
    last = np.stack([o[-1] for o in obs])
    np.testing.assert_allclose(out, ilm_future(last, goals, tgo, 30), atol=1e-5)


def test_cache_key_names_each_stage():
    key = WLSTMModel.untrained(seed=5).cache_key()
    assert key["name"] == "wlstm" and set(key["stages"]) == {"0", "25", "50", "75"}
    assert len(set(key["stages"].values())) == 4


def test_prefix_cache_for_growing_histories_is_exact():
    rng = np.random.default_rng(4)
    model = WLSTMModel.untrained(seed=2, identity=False)
    full = _walk(rng, 70)
    goals = rng.uniform(0, 15, (5, 2))
    tgo = np.array([10, 40, 80, 120, 300])
    for n in (30, 32, 33, 32, 60, 61, 1, 2):  # extend, repeat, jump (no cache), tiny
        obs = [full[:n]] * 5
        fast = model.predict_future(obs, goals, tgo, 20)
        ref = model.predict_future_reference(obs, goals, tgo, 20)
        assert np.abs(fast - ref).max() < 1e-4, n


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_length_buckets_cover_every_row_once_and_fit_it(seed):
    from crowdnav_mif.predictors.wlstm import length_buckets

    lengths = np.random.default_rng(seed).integers(1, 300, 200)
    lengths[:20] = 7  # repeated lengths
    buckets = length_buckets(lengths)
    rows = np.concatenate([r for r, _ in buckets])
    assert np.array_equal(np.sort(rows), np.arange(len(lengths)))
    for r, n in buckets:
        assert lengths[r].max() == n  # the bucket runs exactly as long as its longest row
    padded = sum(len(r) * n for r, n in buckets)
    assert padded < 1.5 * lengths.sum()  # little padding...
    assert len(buckets) < 20  # ...with few calls
    (one_rows, one_len), = length_buckets(np.array([5]))
    assert one_rows.tolist() == [0] and one_len == 5


def test_backward_window_is_the_plain_forward_over_the_truncated_nominal():
    """A window W: the plain bidirectional net over ``x_{1:t}`` and the first
    ``min(T_g, L + W)`` nominal steps (the nominal's speed still set by ``T_g``)."""
    rng = np.random.default_rng(5)
    model = WLSTMModel.untrained(seed=4, identity=False)
    obs, goals, tgo = _rows(rng)
    length, window = 20, 15
    out = model.predict_future(obs, goals, tgo, length, backward_window=window)
    stage = select_stage(np.array([len(h) for h in obs]), tgo)
    for r in range(len(obs)):
        n = min(int(tgo[r]), length)
        s0 = min(int(tgo[r]), n + window)
        nominal = nominal_trajectory(obs[r], goals[r], int(tgo[r]))[: len(obs[r]) + s0]
        warped = model.warp(int(stage[r]), [nominal])[0]
        np.testing.assert_allclose(out[r, :n], warped[len(obs[r]) : len(obs[r]) + n], atol=1e-4)
    # a window reaching every goal is the exact model, to the bit
    full = model.predict_future(obs, goals, tgo, length)
    np.testing.assert_array_equal(
        model.predict_future(obs, goals, tgo, length, backward_window=int(tgo.max())), full)
    assert np.abs(out - full).max() > 1e-3  # a real truncation for the far goals


def test_bounded_backward_window_against_the_full_future_on_a_fixed_track():
    """Shipped weights, one walk 8-9 m from three goals, 2 s forecasts: the truncation
    error shrinks as the window grows and vanishes once it reaches the goal. At the MIF's
    20 steps it is 0.03-0.31 m on this track (the whole tuned MIF's validation accuracy
    is unchanged: docs/mif.md, "Bounded backward window")."""
    model = WLSTMModel.pretrained()
    walk = np.array([2.0, 3.0]) + np.arange(40)[:, None] * np.array([0.1, 0.05])
    goals = walk[-1] + np.array([[7.0, 4.0], [8.0, 0.0], [6.0, -5.0]])
    tgo = np.array([70, 80, 90])
    full = model.predict_future([walk] * 3, goals, tgo, 20)
    gap = {w: np.linalg.norm(model.predict_future([walk] * 3, goals, tgo, 20,
                                                  backward_window=w) - full, axis=-1).mean()
           for w in (20, 40, 70)}
    assert 0.05 < gap[20] < 0.5 and gap[40] < gap[20]
    assert gap[70] == 0.0  # 20 + 70 >= every T_g: the exact model
