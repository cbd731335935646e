"""crowdnav-mif ship-weights: the better checkpoint of a trained predictor, with fresh metrics."""

from __future__ import annotations

import json

from crowdnav_mif.cli import main
from crowdnav_mif.predictors.weights import read_checkpoint


def test_ship_weights_ships_a_trained_run_with_its_card(tmp_path, capsys):
    runs, dest = tmp_path / "runs", tmp_path / "weights"
    split = ["--synthetic", "--max-tracks", "20"]
    assert main(["train-lstm", *split, "--epochs", "2", "--max-batches", "2", "--out",
                 str(runs), "--no-progress", "--no-tensorboard", "--json"]) == 0
    capsys.readouterr()
    assert main(["ship-weights", "--runs", str(runs), "--dest", str(dest), *split,
                 "--json"]) == 0
    [row] = json.loads(capsys.readouterr().out)
    assert row["name"] == "lstm" and row["from"] in ("best.pt", "last.pt")
    card = read_checkpoint(dest / "lstm.pt")["card"]
    assert card["shipped_from"] == row["from"] and card["shipped_epoch"] == row["epoch"]
    assert card["metrics"]["val_loss"] == row["val_loss"]
    assert list(json.loads((dest / "model_card.json").read_text())) == ["lstm"]
    assert "lstm" in (dest / "model_card.md").read_text()


def test_ship_weights_names_what_is_missing(tmp_path, capsys):
    assert main(["ship-weights", "--runs", str(tmp_path), "--dest", str(tmp_path / "w"),
                 "--synthetic"]) == 1
    assert f"no trained predictor under {tmp_path}" in capsys.readouterr().err
    assert main(["ship-weights", "--runs", str(tmp_path), "--dest", str(tmp_path / "w"),
                 "--names", "gru"]) == 1
    assert "--names: unknown name 'gru'" in capsys.readouterr().err
