"""The registered learned predictors (lstm, ilstm, wlstm) produce valid Predictions."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from models_fakes import one_torch_thread  # noqa: F401

from crowdnav_mif.predictors import make_predictor
from crowdnav_mif.predictors.lstm import ILSTMModel
from crowdnav_mif.predictors.nets import DisplacementLSTM, WarpLSTM
from crowdnav_mif.predictors.weights import CheckpointError, save_checkpoint

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    d = tmp_path_factory.mktemp("weights")
    for i, s in enumerate((0, 25, 50, 75)):
        torch.manual_seed(i)
        save_checkpoint(d / f"wlstm_{s}.pt", WarpLSTM(zero_init=False), "wlstm", s)
    for kind in ("lstm", "ilstm"):
        torch.manual_seed(7)
        save_checkpoint(d / f"{kind}.pt", DisplacementLSTM(goal_input=kind == "ilstm"), kind)
    return d


def _histories(rng):
    return [np.array([5.0, 5.0]) + np.cumsum(rng.normal(0.1, 0.02, (n, 2)), 0)
            for n in (1, 2, 25, 60)]


@pytest.mark.parametrize("name", ["lstm", "ilstm", "wlstm"])
def test_offline_prediction_is_valid(weights, name):
    w = str(weights) if name == "wlstm" else str(weights / f"{name}.pt")
    pred = make_predictor(name, weights=w)
    rng = np.random.default_rng(0)
    out = pred.predict_offline(_histories(rng), 12, np.random.default_rng(1))
    s = 1 if name == "lstm" else 34
    assert out.positions.shape == (4, s, 12, 2)
    out.validate()
    if name != "lstm":
        np.testing.assert_array_equal(out.intention[0], np.arange(34))
    again = make_predictor(name, weights=w).predict_offline(
        _histories(np.random.default_rng(0)), 12, np.random.default_rng(1)
    )
    np.testing.assert_array_equal(out.positions, again.positions)
    key = pred.cache_key()
    assert key["name"] == name and ("model" in key or "weights_sha256" in key)


def test_online_updates_and_forgetting(weights):
    pred = make_predictor("wlstm", weights=str(weights))
    pred.reset(np.random.default_rng(0))
    for t in range(5):
        ids = [1, 2] if t < 3 else [2, 3]
        pred.update(ids, np.array([[1.0 + 0.1 * t, 2.0], [8.0, 3.0 + 0.1 * t]])[: len(ids)])
    out = pred.predict(8)
    np.testing.assert_array_equal(out.ids, [2, 3])
    assert out.positions.shape == (2, 34, 8, 2)


def test_lstm_missing_weights_named(tmp_path):
    with pytest.raises(CheckpointError, match=r"not found: .*nope\.pt"):
        make_predictor("lstm", weights=str(tmp_path / "nope.pt"))
    with pytest.raises(CheckpointError, match=r"wlstm_0\.pt"):
        make_predictor("wlstm", weights=str(tmp_path))


def test_ilstm_motion_model_holds_after_t_go():
    model = ILSTMModel.untrained(seed=0)
    h = np.array([[1.0, 1.0], [1.1, 1.0], [1.2, 1.0]])
    out = model.predict_future([h, h], np.array([[5.0, 1.0], [1.0, 5.0]]), np.array([3, 10]), 8)
    assert out.shape == (2, 8, 2)
    np.testing.assert_array_equal(out[0, 3:], np.repeat(out[0, 2:3], 5, axis=0))
    assert not np.allclose(out[1, 3], out[1, 2])


def test_shipped_weights_load_by_name_with_cards():
    import json

    from crowdnav_mif.predictors.weights import SHIPPED, WEIGHTS_DIR
    from crowdnav_mif.predictors.wlstm import WLSTMModel

    cards = json.loads((WEIGHTS_DIR / "model_card.json").read_text())
    assert set(SHIPPED) <= set(cards)
    for name in SHIPPED:
        c = cards[name]
        # the project split shared with the env: no shipped model saw its test blocks
        assert c["split"]["mode"] == "by-time" and len(c["days"]) == 13
        assert c["split"]["test_every"] == 5 and c["split"]["block_s"] == 120.0
        assert c["metrics"]["val_loss"] > 0 and c["epochs"] >= 1 and c["seed"] == 0
    model = WLSTMModel.pretrained()
    assert len(set(model.cache_key()["stages"].values())) == 4
    rng = np.random.default_rng(0)
    for name in ("lstm", "ilstm", "wlstm"):
        make_predictor(name).predict_offline(_histories(rng), 10, rng).validate()


def test_fused_lstm_rollout_equals_the_module(weights):
    from crowdnav_mif.predictors.lstm import FastRollout
    from crowdnav_mif.predictors.nets import DisplacementLSTM

    torch.manual_seed(0)
    net = DisplacementLSTM().eval()
    rng = np.random.default_rng(0)
    hists = [np.cumsum(rng.normal(0.1, 0.05, (n, 2)), 0) + 5 for n in (1, 2, 5, 20, 20)]
    pad = np.zeros((5, 20, 2), np.float32)
    for i, h in enumerate(hists):
        pad[i, : len(h)] = h
    x, lens = torch.from_numpy(pad), torch.tensor([len(h) for h in hists])
    with torch.inference_mode():
        for steps in (1, 2, 30):
            ref, out = net(x, lens, steps), FastRollout(net)(x, lens, steps)
            assert out.shape == ref.shape == (5, steps, 2)
            assert (out - ref).abs().max() < 1e-5
    with pytest.raises(ValueError, match="goal-free"):
        FastRollout(DisplacementLSTM(goal_input=True))
