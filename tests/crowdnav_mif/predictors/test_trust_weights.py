"""Corrupt predictor weights are refused card or no card (issue 25, items 1-2).

Fifteen corrupted copies of the shipped ``wlstm_0.pt``: tensor-level bit flips (1 to 5000
weights changed, the rest of the file as it was), NaN and infinite weights, weights x 100,
a zeroed or another stage's tensor, a truncated, random or empty file, the digest stripped
(a file from before digests) and NaN weights with a recomputed digest. Each is put in a
folder without ``model_card.json`` and in one with the clean files' card: all 30 loads
must raise ``CheckpointError`` naming the file. A checkpoint holding a pickle payload is
refused by ``weights_only`` without running it.
"""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from crowdnav_mif.predictors import weights as W
from crowdnav_mif.predictors.weights import CheckpointError, load_net, state_digest
from crowdnav_mif.predictors.wlstm import WLSTMModel


def _save(obj: dict, path: Path) -> None:
    buf = io.BytesIO()
    torch.save(obj, buf)
    path.write_bytes(buf.getvalue())


def _flip(state: dict, rng: np.random.Generator, n: int) -> dict:
    """``n`` weights of the largest tensor with one bit flipped (a stored-bytes fault)."""
    name = max(state, key=lambda k: state[k].numel())
    t = state[name].clone().contiguous()
    raw = t.view(-1).view(torch.int32)
    idx = torch.from_numpy(rng.choice(raw.numel(), size=n, replace=False))
    raw[idx] ^= torch.tensor(1 << 12, dtype=torch.int32)  # a mantissa bit: finite, changed
    return {**state, name: t}


def _variants(clean: Path, other: Path) -> list[tuple[str, bytes | dict]]:
    obj = torch.load(clean, weights_only=True)
    state = obj["state_dict"]
    rng = np.random.default_rng(0)
    first = next(iter(state))
    big = max(state, key=lambda k: state[k].numel())
    out: list[tuple[str, bytes | dict]] = [
        (f"bit flips in {n} weights", {**obj, "state_dict": _flip(state, rng, n)})
        for n in (1, 10, 100, 500, 5000)
    ]
    nan = {**state, first: state[first].clone().fill_(float("nan"))}
    out += [
        ("NaN weights", {**obj, "state_dict": nan}),
        ("inf weight", {**obj, "state_dict": {**state, first: state[first].clone().index_fill_(
            0, torch.tensor([0]), float("inf"))}}),
        ("weights x 100", {**obj, "state_dict": {k: v * 100 for k, v in state.items()}}),
        ("a zeroed tensor", {**obj, "state_dict": {**state, first: torch.zeros_like(
            state[first])}}),
        ("another stage's tensor", {**obj, "state_dict": {
            **state, big: torch.load(other, weights_only=True)["state_dict"][big]}}),
    ]
    data = clean.read_bytes()
    out += [("truncated", data[: len(data) // 2]),
            ("random bytes", rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()),
            ("empty file", b"")]
    out.append(("no digest (before digests)",
                {k: v for k, v in obj.items() if k != "state_sha256"}))
    out.append(("NaN weights, digest recomputed",
                {**obj, "state_dict": nan, "state_sha256": state_digest(nan)}))
    return out


@pytest.mark.parametrize("with_card", [False, True], ids=["card-less", "with card"])
def test_fifteen_corrupt_weight_files_are_all_refused(tmp_path, with_card):
    d = tmp_path / "weights"
    d.mkdir()
    for s in (0, 25):
        shutil.copy(W.WEIGHTS_DIR / f"wlstm_{s}.pt", d)
    if with_card:
        W.write_model_cards(d)
    target = d / "wlstm_0.pt"
    variants = _variants(W.WEIGHTS_DIR / "wlstm_0.pt", W.WEIGHTS_DIR / "wlstm_25.pt")
    assert len(variants) == 15
    refused = []
    for name, v in variants:
        if isinstance(v, dict):
            _save(v, target)
        else:
            target.write_bytes(v)
        with pytest.raises(CheckpointError) as info:
            load_net(target, "wlstm", 0)
        msg = str(info.value)
        assert str(target) in msg and "\n" not in msg, (name, msg)
        refused.append(name)
    assert len(refused) == 15
    shutil.copy(W.WEIGHTS_DIR / "wlstm_0.pt", target)
    load_net(target, "wlstm", 0)  # the clean file still loads


def test_non_finite_weights_fail_at_model_load_naming_the_file(tmp_path):
    d = tmp_path / "w"
    shutil.copytree(W.WEIGHTS_DIR, d)
    (d / "model_card.json").unlink()
    p = d / "wlstm_50.pt"
    obj = torch.load(p, weights_only=True)
    st = {k: v.clone() for k, v in obj["state_dict"].items()}
    k = next(iter(st))
    st[k][0] = float("nan")
    _save({**obj, "state_dict": st, "state_sha256": state_digest(st)}, p)
    with pytest.raises(CheckpointError, match=f"corrupt checkpoint {p}: non-finite weights"):
        WLSTMModel.from_dir(d)


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_a_pickle_payload_in_a_weight_file_never_runs(tmp_path):
    marker = tmp_path / "ran"
    p = tmp_path / "wlstm_0.pt"
    obj = torch.load(W.WEIGHTS_DIR / "wlstm_0.pt", weights_only=True)
    _save({**obj, "card": _Payload(marker)}, p)
    with pytest.raises(CheckpointError, match=f"corrupt checkpoint {p}: UnpicklingError"):
        load_net(p, "wlstm", 0)
    assert not marker.exists()


def test_shipped_weights_carry_their_tensor_digest():
    for name in W.SHIPPED:
        obj = torch.load(W.weights_path(name), weights_only=True)
        assert obj["state_sha256"] == state_digest(obj["state_dict"]), name
