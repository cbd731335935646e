"""A seeded corrupter of saved policy zips and the rule every outcome must meet.

Variants of a small stamped PPO zip: bit flips, truncation, zeroed blocks, appended bytes,
random bytes, an empty file, an entry dropped, junk or malformed metadata. ``load_model``
must raise an error naming the file, or load a model whose parameters and metadata equal
the original's; anything else (another exception, changed weights loaded) is bad.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
from byte_corruption import KINDS, corrupt_bytes


def standin_config(**ppo: object) -> dict:
    """A recorded agent config for a small PPO on the stand-in env (SB3's defaults)."""
    from standin_env import STANDIN

    from agents.config import default_config

    cfg = default_config()
    cfg.update(env_id=STANDIN, env={})
    cfg["ppo"].update(learning_rate=3e-4, clip_range=0.2, policy_kwargs={"net_arch": [8]}, **ppo)
    return cfg


def _rezip(data: bytes, drop: str | None = None, replace: dict[str, bytes] | None = None):
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(out, "w") as dst:
        for n in src.namelist():
            if n != drop:
                dst.writestr(n, (replace or {}).get(n, src.read(n)))
    return out.getvalue()


def _corrupt(rng: np.random.Generator, k: int, data: bytes, meta_entry: str):
    kind = k % 10
    if kind <= 6:
        name = KINDS[max(kind - 1, 0)]
        return name, corrupt_bytes(rng, name, data, block=256, n_append=100, n_random=3000)
    if kind == 7:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            names = sorted(n for n in zf.namelist() if n != meta_entry)
        return "entry dropped", _rezip(data, drop=names[int(rng.integers(len(names)))])
    if kind == 8:
        return "junk metadata", _rezip(data, replace={meta_entry: b"{not json"})
    return "metadata without config", _rezip(data, replace={meta_entry: json.dumps([1]).encode()})


def _same(model, ref) -> bool:
    a, b = model.policy.state_dict(), ref.policy.state_dict()
    return a.keys() == b.keys() and all(bool((a[k] == b[k]).all()) for k in a)


def run_fuzz(tmp: Path, original: Path, seed: int, n: int, load_model, meta_entry: str,
             error_types: tuple[type, ...]):
    """Counts ``{"tried", "good", "bad"}`` and the bad cases ``[(name, what)]``."""
    ref, ref_meta = load_model(original)
    data = original.read_bytes()
    rng = np.random.default_rng(seed)
    counts: Counter = Counter()
    bad = []
    target = tmp / "policy.zip"  # no sidecar: the zip must speak for itself
    for k in range(n):
        name, blob = _corrupt(rng, k, data, meta_entry)
        target.write_bytes(blob)
        try:
            model, meta = load_model(target)
            good = _same(model, ref) and meta == ref_meta
            what = "loaded unchanged" if good else "changed policy loaded silently"
        except error_types as exc:
            good, what = str(target) in str(exc), f"error: {exc}"
        except Exception as exc:  # a traceback
            good, what = False, f"traceback: {type(exc).__name__}: {exc}"
        counts["tried"] += 1
        counts["good" if good else "bad"] += 1
        if not good:
            bad.append((name, what))
    return counts, bad
