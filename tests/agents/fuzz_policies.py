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
    from crowdnav_mif.agents.config import default_config
    from standin_env import STANDIN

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


# --- hostile zips: a pickle payload in each serialised entry (issue 25) -------------------

class Payload:
    """Unpickling this runs ``touch <marker>``: the proof that a pickle executed."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


def pickle_payload(marker: Path) -> str:
    """The base64 cloudpickle of a :class:`Payload`, as SB3 writes ``:serialized:``."""
    import base64

    import cloudpickle

    return base64.b64encode(cloudpickle.dumps(Payload(marker))).decode()


def torch_payload(marker: Path) -> bytes:
    """A ``torch.save`` file whose unpickling runs the payload (for the ``.pth`` entries)."""
    import torch

    buf = io.BytesIO()
    torch.save({"weight": Payload(marker)}, buf)
    return buf.getvalue()


def serialised_entries(zip_bytes: bytes) -> list[str]:
    """The entries of a zip's ``data`` that SB3 stores with cloudpickle."""
    with zipfile.ZipFile(io.BytesIO(zip_bytes)) as zf:
        data = json.loads(zf.read("data"))
    return sorted(k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v)


def with_data_entry(zip_bytes: bytes, key: str, payload: str, new: bool = False) -> bytes:
    """The zip with ``data[key]``'s pickle replaced by ``payload`` (or a new entry ``key``)."""
    with zipfile.ZipFile(io.BytesIO(zip_bytes)) as zf:
        data = json.loads(zf.read("data"))
    if new or key not in data or not isinstance(data[key], dict):
        data[key] = {":type:": "<class 'object'>", ":serialized:": payload}
    else:
        data[key] = {**data[key], ":serialized:": payload}
    return _rezip(zip_bytes, replace={"data": json.dumps(data).encode()})


def hostile_zips(zip_bytes: bytes, marker_dir: Path):
    """``(what, entry, bytes, marker)`` for a payload in every serialised entry, in every
    ``.pth`` file, and as a pickled value of a plain entry and of a new entry."""
    for key in serialised_entries(zip_bytes):
        m = marker_dir / f"data.{key}"
        yield "serialised entry", key, with_data_entry(zip_bytes, key, pickle_payload(m)), m
    with zipfile.ZipFile(io.BytesIO(zip_bytes)) as zf:
        pths = sorted(n for n in zf.namelist() if n.endswith(".pth"))
    for name in pths:
        m = marker_dir / name
        yield "network file", name, _rezip(zip_bytes, replace={name: torch_payload(m)}), m
    for key, new in (("gamma", False), ("evil", True)):
        m = marker_dir / f"data.{key}"
        yield "plain/new entry", key, with_data_entry(zip_bytes, key, pickle_payload(m), new), m


def replace_entry(zip_bytes: bytes, name: str, data: bytes) -> bytes:
    """The zip with entry ``name`` replaced by ``data``."""
    return _rezip(zip_bytes, replace={name: data})
