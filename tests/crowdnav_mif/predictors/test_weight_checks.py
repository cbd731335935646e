"""Weights verified against their model card; a requested model that fails is an error."""

from __future__ import annotations

import json
import re
import shutil

import fuzz_weights
import pytest
import torch
from models_fakes import one_torch_thread  # noqa: F401

from crowdnav_mif.cli import main
from crowdnav_mif.predictors import weights as W
from crowdnav_mif.predictors.nets import WarpLSTM
from crowdnav_mif.predictors.weights import (
    CheckpointError,
    load_net,
    save_checkpoint,
    write_model_cards,
)
from crowdnav_mif.predictors.wlstm import WLSTMModel

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _small():
    return WarpLSTM(zero_init=False, hidden=8, embed=4)


@pytest.fixture
def shipped(tmp_path, monkeypatch):
    """A copy of the shipped weights directory standing in for it."""
    d = tmp_path / "weights"
    shutil.copytree(W.WEIGHTS_DIR, d)
    monkeypatch.setattr(W, "WEIGHTS_DIR", d)
    return d


def test_bit_flipped_shipped_weights_fail_loudly(shipped):
    WLSTMModel.from_dir(shipped)  # intact: loads
    p = shipped / "wlstm_25.pt"
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0x10  # inside a tensor: torch would load it silently
    p.write_bytes(bytes(b))
    with pytest.raises(CheckpointError, match=re.escape(f"{p}: SHA-256 ") + ".* does not match "
                       + re.escape(f"{shipped / 'model_card.json'}")):
        WLSTMModel.from_dir(shipped)


def test_shipped_weights_need_their_card_entry(shipped):
    cards = json.loads((shipped / "model_card.json").read_text())
    del cards["lstm"]
    (shipped / "model_card.json").write_text(json.dumps(cards))
    with pytest.raises(CheckpointError, match=re.escape(
            f"{shipped / 'model_card.json'} records no sha256 for the shipped weights lstm.pt")):
        load_net(shipped / "lstm.pt", "lstm")
    (shipped / "model_card.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="unreadable model card"):
        load_net(shipped / "lstm.pt", "lstm")
    (shipped / "model_card.json").unlink()
    with pytest.raises(CheckpointError, match="no model_card.json beside the shipped weights"):
        load_net(shipped / "lstm.pt", "lstm")


def test_reshipping_with_write_model_cards_keeps_the_check_passing(tmp_path):
    d = tmp_path / "w"
    fuzz_weights.make_dir(d, save_checkpoint, write_model_cards, _small)
    load_net(d / "wlstm_0.pt", "wlstm", 0)
    torch.manual_seed(7)  # retrained: the old card no longer matches ...
    save_checkpoint(d / "wlstm_0.pt", _small(), "wlstm", 0, {"sha256": "stale" * 12})
    with pytest.raises(CheckpointError, match="does not match"):
        load_net(d / "wlstm_0.pt", "wlstm", 0)
    write_model_cards(d)  # ... until the cards are regenerated (a stale digest cannot win)
    _, meta = load_net(d / "wlstm_0.pt", "wlstm", 0)
    assert json.loads((d / "model_card.json").read_text())["wlstm_0"]["sha256"] == meta["sha256"]


def test_corrupted_weight_files(tmp_path):
    counts, bad = fuzz_weights.run_fuzz(tmp_path, 0, 200, load_net, save_checkpoint,
                                        write_model_cards, CheckpointError, _small)
    assert counts["tried"] == 200 and bad == [], f"{counts}: {bad[:5]}"


def test_eval_predictors_with_unloadable_weights_exits_non_zero(tmp_path, capsys):
    junk = tmp_path / "junk"
    junk.mkdir()
    for s in (0, 25, 50, 75):
        (junk / f"wlstm_{s}.pt").write_bytes(b"not a checkpoint")
    code = main(["eval-predictors", "--wlstm-weights", str(junk), "--out", str(tmp_path / "o"),
                 "--max-tracks", "1", "--parts", "table3"])
    err = capsys.readouterr().err
    assert code == 1
    assert err.startswith("crowdnav-mif eval-predictors: error: WLSTM cannot be evaluated: "
                          f"CheckpointError: corrupt checkpoint {junk / 'wlstm_0.pt'}")
    assert not (tmp_path / "o").exists()  # failed before any work


def test_requested_unknown_baseline_is_an_error():
    from crowdnav_mif.evaluation.pipeline import EvalConfig, ModelUnavailableError, build_predictors

    with pytest.raises(ModelUnavailableError, match="nope cannot be evaluated: KeyError: "):
        build_predictors(EvalConfig(baselines=("cv", "nope"), models=()))


def test_bit_flip_inside_the_weights_fails_without_a_card(tmp_path):
    torch.manual_seed(0)
    net = _small()
    p = save_checkpoint(tmp_path / "w.pt", net, "wlstm", 0)  # no model card here
    data = bytearray(p.read_bytes())
    tensor = next(iter(net.state_dict().values())).numpy().tobytes()
    at = bytes(data).find(tensor)
    assert at > 0
    data[at + 1] ^= 0x01  # one weight changes; torch itself loads it without complaint
    p.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=re.escape(
            f"corrupt checkpoint {p}: the weights' digest does not match the one stored")):
        load_net(p, "wlstm", 0)
