"""CI-sized training runs: the loss goes down, checkpoints, resume, interrupt, the CLI."""

from __future__ import annotations

import json

import pytest
import torch
from models_fakes import (
    fake_tracks,
    one_torch_thread,  # noqa: F401
)

from crowdnav_mif.predictors import training as tr
from crowdnav_mif.predictors.weights import CheckpointError, load_net, read_checkpoint

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TRAIN, VAL = fake_tracks(120, seed=0, pairs=2), fake_tracks(24, seed=1, pairs=2)


def _cfg(**kw) -> tr.TrainConfig:
    base = dict(epochs=2, batch_size=8, lr=3e-3, patience=5, progress=False,
                tensorboard=False, horizon=20)
    return tr.TrainConfig(**{**base, **kw})


def test_observed_count_stages():
    assert tr.observed_count(100, 0) == 2  # first position + first displacement
    assert tr.observed_count(100, 25) == 25
    assert tr.observed_count(100, 75) == 75
    assert tr.observed_count(3, 75) == 2


@pytest.mark.parametrize("kind,stage", [("wlstm", 25), ("lstm", None), ("ilstm", None)])
def test_training_lowers_the_validation_loss(tmp_path, kind, stage):
    torch.set_num_threads(1)
    cfg = _cfg(epochs=3)
    split = type("S", (), {"train": TRAIN, "val": VAL})()
    task = tr.make_task(kind, stage, split, cfg)
    torch.manual_seed(cfg.seed)
    before = tr._evaluate(task, task.make_net(), cfg)["val_loss"]
    res = tr.train(task, cfg, tmp_path, card={"days": ["fake"]})
    assert res.best_val < 0.7 * before, (before, res.best_val)
    net, meta = load_net(res.best_path, kind, stage)
    assert meta["card"]["days"] == ["fake"] and meta["card"]["best_epoch"] == res.best_epoch
    assert meta["card"]["metrics"]["val_loss"] == pytest.approx(res.best_val)


def test_wlstm_starts_at_the_ilm_nominal(tmp_path):
    task = tr.WLSTMTask(50, TRAIN[:20], VAL)
    m = tr._evaluate(task, task.make_net(), _cfg())
    assert m["val_aoe"] == pytest.approx(m["val_nominal_aoe"], rel=1e-4)


def test_resume_continues_exactly(tmp_path):
    torch.set_num_threads(1)
    split = type("S", (), {"train": TRAIN[:64], "val": VAL})()
    task = tr.make_task("wlstm", 50, split, _cfg())
    straight = tr.train(task, _cfg(epochs=2), tmp_path / "a")
    tr.train(task, _cfg(epochs=1), tmp_path / "b")
    resumed = tr.train(task, _cfg(epochs=2), tmp_path / "b", resume=True)
    assert resumed.epochs_run == 2
    a, _ = load_net(straight.last_path, "wlstm", 50)
    b, _ = load_net(resumed.last_path, "wlstm", 50)
    for k, v in a.state_dict().items():
        torch.testing.assert_close(b.state_dict()[k], v, rtol=0, atol=1e-7)
    assert [h["epoch"] for h in resumed.history] == [1, 2]


def test_resume_without_checkpoint_names_file(tmp_path):
    task = tr.WLSTMTask(0, TRAIN[:8], VAL[:4])
    with pytest.raises(CheckpointError, match=r"not found: .*last\.pt"):
        tr.train(task, _cfg(), tmp_path, resume=True)


def test_interrupt_saves_last_checkpoint(tmp_path, monkeypatch):
    task = tr.WLSTMTask(25, TRAIN[:32], VAL[:8])
    real = tr._train_epoch

    def flaky(task_, net, opt, cfg, epoch):
        if epoch == 2:
            raise KeyboardInterrupt
        return real(task_, net, opt, cfg, epoch)

    monkeypatch.setattr(tr, "_train_epoch", flaky)
    with pytest.raises(KeyboardInterrupt):
        tr.train(task, _cfg(epochs=3), tmp_path)
    obj = read_checkpoint(tmp_path / "last.pt")
    assert obj["interrupted"] is True and obj["train_state"]["epoch"] == 1
    monkeypatch.setattr(tr, "_train_epoch", real)
    res = tr.train(task, _cfg(epochs=3), tmp_path, resume=True)
    assert [h["epoch"] for h in res.history] == [1, 2, 3]


def test_early_stopping(tmp_path):
    task = tr.WLSTMTask(25, TRAIN[:16], VAL[:4])
    res = tr.train(task, _cfg(epochs=10, lr=0.0, patience=2), tmp_path)
    assert res.stopped_early and res.epochs_run == 3 and res.best_epoch == 1


def test_cli_train_lstm_synthetic(tmp_path, capsys):
    from crowdnav_mif.cli import main

    rc = main(["train-lstm", "--synthetic", "--epochs", "1", "--max-tracks", "40",
               "--threads", "1", "--out", str(tmp_path / "runs"), "--export",
               str(tmp_path / "w"), "--no-progress", "--json"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["models"][0]["name"] == "lstm" and doc["models"][0]["epochs"] == 1
    assert (tmp_path / "w" / "lstm.pt").is_file()
    assert (tmp_path / "runs" / "lstm" / "tb").is_dir()
    cards = json.loads((tmp_path / "w" / "model_card.json").read_text())
    assert cards["lstm"]["split"]["mode"] == "by-time"


def test_cli_rejects_missing_cuda(capsys):
    from crowdnav_mif.cli import main

    if torch.cuda.is_available():
        pytest.skip("CUDA present")
    rc = main(["train-ilstm", "--synthetic", "--device", "cuda", "--epochs", "1"])
    assert rc == 1
    assert "CUDA is not available" in capsys.readouterr().err
