"""A seeded corrupter of forecast-cache folders: every variant is rebuilt or loads the truth.

For each variant a valid cache folder is damaged at random (bit flips, zeroed blocks,
truncation, appended bytes, a deleted or emptied file, garbled or edited metadata, files
swapped); loading must then either return exactly the original arrays (the damage missed
everything that matters, e.g. trailing whitespace in the JSON) or detect the damage, warn
and rebuild. Never a traceback and never other numbers.
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
from crowdnav_mif.envs.cache_store import FIELDS, ForecastCacheWarning, cache_path, load_or_build
from crowdnav_mif.envs.crowd import DayReplay
from crowdnav_mif.envs.forecast_frame import ForecastSpec

from crowdnav_mif.predictors import make_predictor

N_VARIANTS = 200
FILES = ["meta.json", *(f"{f}.npy" for f in FIELDS)]


def _corrupt(path: Path, rng: np.random.Generator) -> str:
    kind = str(rng.choice(["flip", "zero", "truncate", "append", "delete", "empty", "swap",
                           "meta_edit"]))
    name = str(rng.choice(FILES))
    f = path / name
    data = bytearray(f.read_bytes())
    if kind == "flip":
        for _ in range(int(rng.integers(1, 4))):
            i = int(rng.integers(len(data)))
            data[i] ^= 1 << int(rng.integers(8))
        f.write_bytes(bytes(data))
    elif kind == "zero":
        i = int(rng.integers(len(data)))
        data[i:i + int(rng.integers(1, 64))] = b"\0" * len(data[i:i + 64])
        f.write_bytes(bytes(data[: len(f.read_bytes())]))
    elif kind == "truncate":
        f.write_bytes(bytes(data[: int(rng.integers(len(data)))]))
    elif kind == "append":
        f.write_bytes(bytes(data) + rng.bytes(int(rng.integers(1, 64))))
    elif kind == "delete":
        f.unlink()
    elif kind == "empty":
        f.write_bytes(b"")
    elif kind == "swap":
        other = path / str(rng.choice([x for x in FILES if x != name]))
        a, b = f.read_bytes(), other.read_bytes()
        f.write_bytes(b)
        other.write_bytes(a)
    else:  # a plausible edit of one metadata number
        meta = json.loads((path / "meta.json").read_text())
        meta["step0"] = int(meta["step0"]) + int(rng.choice([-2, 2, 4]))
        (path / "meta.json").write_text(json.dumps(meta))
    return f"{kind} {name}"


def test_seeded_cache_corruptions_are_rebuilt_or_harmless(tracks_maker, tmp_path, monkeypatch):
    monkeypatch.setenv("CROWDNAV_MIF_CACHE", str(tmp_path / "cache"))
    day = DayReplay("F1", tracks_maker(20, "F1", seed=3, duration=800))
    pred, spec = make_predictor("cv"), ForecastSpec()
    good = load_or_build(day, pred, spec, progress=False)
    truth = {"step0": good.step0, **{f: np.array(getattr(good, f)) for f in FIELDS}}
    path = cache_path(day, pred, spec)
    pristine = tmp_path / "pristine"
    shutil.copytree(path, pristine)
    rng = np.random.default_rng(0)
    outcomes = {"rebuilt": 0, "harmless": 0, "bad": []}
    for v in range(N_VARIANTS):
        shutil.rmtree(path)
        shutil.copytree(pristine, path)
        what = _corrupt(path, rng)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                got = load_or_build(day, pred, spec, progress=False)
            except Exception as exc:  # noqa: BLE001 - counted, reported below
                outcomes["bad"].append(f"{v} {what}: {type(exc).__name__}: {exc}")
                continue
        same = got.step0 == truth["step0"] and all(
            np.array_equal(np.asarray(getattr(got, f)), truth[f]) for f in FIELDS)
        warned = any(issubclass(w.category, ForecastCacheWarning) for w in caught)
        if not same:
            outcomes["bad"].append(f"{v} {what}: other numbers loaded (warned: {warned})")
        else:
            outcomes["rebuilt" if warned else "harmless"] += 1
    print(f"cache fuzz: tried {N_VARIANTS}, rebuilt {outcomes['rebuilt']}, harmless "
          f"{outcomes['harmless']}, bad {len(outcomes['bad'])}")
    assert not outcomes["bad"], outcomes["bad"][:5]
    assert outcomes["rebuilt"] >= 0.9 * N_VARIANTS  # nearly every variant damages something
