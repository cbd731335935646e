"""Ship trained predictor weights: the better of a run's ``best.pt`` / ``last.pt``.

Behind ``crowdnav-mif ship-weights`` (docs/models.md). For each model name (``wlstm_0`` ...
``ilstm``) under a runs folder (as ``crowdnav-mif train-wlstm/-lstm/-ilstm --out RUNS``
writes them), both checkpoints are evaluated on the validation split with the current
metric code, the one with the lower val loss is written to ``DEST/<name>.pt`` with its
card's metrics replaced by the fresh ones (and ``shipped_from`` / ``shipped_epoch``
added), and ``model_card.json`` / ``.md`` are rebuilt. Never touches the test split.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.predictors import training as tr
from crowdnav_mif.predictors.weights import (
    load_net,
    read_checkpoint,
    save_checkpoint,
    write_model_cards,
)


def _epoch(obj: dict) -> int:
    st = obj.get("train_state")
    return int(st["epoch"]) if st else int(obj["card"].get("best_epoch", 0))


def ship(name: str, runs: Path, dest: Path, split: Any, cfg: tr.TrainConfig) -> dict[str, Any]:
    """Evaluate both checkpoints of ``name`` and write the better one to ``dest``.

    Raises:
        CheckpointError: a checkpoint is corrupt; FileNotFoundError: ``last.pt`` is missing.
    """
    kind, stage = (("wlstm", int(name.split("_")[1])) if name.startswith("wlstm")
                   else (name, None))
    task = tr.make_task(kind, stage, split, cfg)
    scored = []
    for fname in ("best.pt", "last.pt"):
        path = runs / name / fname
        if not path.is_file():
            continue
        net, _ = load_net(path, kind, stage)
        scored.append((tr._evaluate(task, net, cfg), path, net))
    metrics, path, net = min(scored, key=lambda s: s[0]["val_loss"])
    obj = read_checkpoint(path)
    best = read_checkpoint(runs / name / "best.pt")
    last = read_checkpoint(runs / name / "last.pt")
    state = last["train_state"]
    card = {**best["card"], "metrics": metrics, "shipped_from": path.name,
            "shipped_epoch": _epoch(obj), "epochs": int(state["epoch"]),
            "wall_s": float(state["wall_s"]), "history": state["history"]}
    save_checkpoint(dest / f"{name}.pt", net, kind, stage, card)
    return {"name": name, "from": path.name, "epoch": card["shipped_epoch"], **metrics}


def ship_all(runs: Path, dest: Path, names: Sequence[str], data: str | None = None,
             days: Sequence[str] | None = None, synthetic: bool = False,
             max_tracks: int | None = None, seed: int = 0) -> list[dict[str, Any]]:
    """Ship every model of ``names`` that has a ``best.pt`` under ``runs``; refresh the cards.

    The validation split is :func:`crowdnav_mif.predictors.training.load_split` of ``data``,
    ``days``, ``synthetic``, ``max_tracks`` and ``seed``: give the options the models were
    trained with.

    Returns:
        One row per shipped model: name, the checkpoint it came from, its epoch and the
        fresh validation metrics.

    Raises:
        FileNotFoundError: none of ``names`` has a ``best.pt`` under ``runs``.
    """
    import torch

    found = [n for n in names if (runs / n / "best.pt").is_file()]
    if not found:
        raise FileNotFoundError(f"no trained predictor under {runs}: no {runs}/NAME/best.pt "
                                f"for NAME in {', '.join(names)}")
    torch.set_num_threads(1)
    split, _ = tr.load_split(data, days, synthetic, max_tracks, seed)
    cfg = tr.TrainConfig(progress=False, tensorboard=False)
    rows = [ship(n, runs, dest, split, cfg) for n in found]
    write_model_cards(dest)
    return rows
