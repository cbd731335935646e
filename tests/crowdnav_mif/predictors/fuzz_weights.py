"""A seeded corrupter of predictor weight files and the rule every outcome must meet.

Variants of a small checkpoint written with its model card (as the shipped directory is):
bit flips, truncation, zeroed blocks, appended bytes, random bytes, an empty file, another
stage's file, a retrained file put in place without regenerating the card. ``load_net``
must raise ``CheckpointError`` naming the file; loading is good only for unchanged bytes.
Anything else (another exception, corrupt weights loaded) is bad.
"""

from __future__ import annotations

import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from byte_corruption import KINDS, corrupt_bytes


def make_dir(d: Path, save_checkpoint, write_model_cards, net_factory) -> None:
    """Two small WLSTM stage files and their model card in ``d``."""
    d.mkdir(parents=True, exist_ok=True)
    for i, s in enumerate((0, 25)):
        torch.manual_seed(i)
        save_checkpoint(d / f"wlstm_{s}.pt", net_factory(), "wlstm", s, {"name": f"wlstm_{s}"})
    if write_model_cards is not None:
        write_model_cards(d)


def _corrupt(rng: np.random.Generator, k: int, data: bytes, d: Path, save, net_factory):
    kind = k % 8
    if kind <= 5:
        name = KINDS[kind]
        return name, corrupt_bytes(rng, name, data, block=64, n_append=50, n_random=len(data))
    if kind == 6:
        return "another stage's file", (d / "wlstm_25.pt").read_bytes()
    torch.manual_seed(int(rng.integers(1000)))  # retrained, card not regenerated
    tmp = d / "retrained.pt"
    save(tmp, net_factory(), "wlstm", 0, {"name": "wlstm_0"})
    out = tmp.read_bytes()
    tmp.unlink()
    return "retrained without card", out


def run_fuzz(tmp: Path, seed: int, n: int, load_net, save_checkpoint, write_model_cards,
             error_type, net_factory):
    """Counts ``{"tried", "good", "bad"}`` and the bad cases ``[(name, what)]``."""
    d = tmp / "weights"
    make_dir(d, save_checkpoint, write_model_cards, net_factory)
    target = d / "wlstm_0.pt"
    original = target.read_bytes()
    shutil.copy(target, tmp / "original.pt")
    rng = np.random.default_rng(seed)
    counts: Counter = Counter()
    bad = []
    for k in range(n):
        name, data = _corrupt(rng, k, original, d, save_checkpoint, net_factory)
        target.write_bytes(data)
        try:
            load_net(target, "wlstm", 0)
            good = data == original
            what = "loaded" if good else "corrupt weights loaded silently"
        except error_type as exc:
            good, what = str(target) in str(exc), f"error: {exc}"
        except Exception as exc:  # a traceback
            good, what = False, f"traceback: {type(exc).__name__}: {exc}"
        counts["tried"] += 1
        counts["good" if good else "bad"] += 1
        if not good:
            bad.append((name, what))
    target.write_bytes(original)
    return counts, bad
