"""The shipped policies, loaded pickle-free, reproduce their published rows bit for bit.

Each shipped zip's network is byte-identical to the best checkpoint of one run of the 2M-step
table (``results/benchmark/ppo2m/episodes.csv.gz``, 500 held-out x3 episodes): its first five
episodes must come out equal in every field (the collision-attribution inputs
``contact_*`` to 1e-12: one published value differs in its last bit under SB3's own loader
too). ``ppo_residual_cv`` is the 1M-step pilot's,
whose published rows predate later env changes: there the pickle-free load must give the
same records as SB3's own (pickling) load. The two MIF-WLSTM policies need the MIF-WLSTM
forecast cache of the test split (minutes per day to build): marked slow. The published
table keeps full float64 digits; a value written at the 6 significant digits of later tables
must equal the reproduced value rounded the same way.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from crowdnav_mif.agents.evaluate import evaluate_model

from crowdnav_mif.io import read_csv

ROOT = Path(__file__).resolve().parents[2]
PUBLISHED = ROOT / "results" / "benchmark" / "ppo2m" / "episodes.csv.gz"
#: shipped policy -> the run whose best checkpoint it is (docs/agents.md, "Shipped policies")
SOURCE = {"ppo_none": "ppo_none-d3-s0", "ppo_cv": "ppo_cv-d3-s2",
          "ppo_oracle": "ppo_oracle-d3-s0", "ppo_oracle_reward": "ppo_oracle_reward-d3-s2",
          "ppo_mif_wlstm": "ppo_mif_wlstm-d3-s0",
          "ppo_residual_mif_wlstm": "ppo_residual_mif_wlstm-d3-s2"}
SLOW = ("ppo_mif_wlstm", "ppo_residual_mif_wlstm")
N = 5


def _published(run: str) -> list[dict[str, str]]:
    model = f"results/training/{run}/best/best_model.zip"
    rows = [r for r in read_csv(PUBLISHED) if r["model"] == model and r["density"] == "3"]
    return sorted((r for r in rows if int(r["seed"]) < N), key=lambda r: int(r["seed"]))


def _full_precision(rows: list[dict[str, str]]) -> bool:
    """Whether the published rows keep float64 digits (else they were written at 6)."""
    digits = [len(re.sub(r"[^0-9]", "", t.split("e")[0]).lstrip("0"))
              for r in rows for t in r.values() if re.fullmatch(r"-?\d+\.\d+(e-?\d+)?", t)]
    return any(d > 6 for d in digits)


def _equal(value, text: str, key: str = "", full: bool = True) -> bool:
    if not full and isinstance(value, float) and math.isfinite(value) and text not in ("", "nan"):
        return float(text) == float(f"{value:.6g}")  # agents.paired.write_table's precision
    if key.startswith("contact_") and isinstance(value, float) and not math.isnan(value):
        # the attribution's inputs: one published value differs in its last bit, with
        # SB3's own loader as well (env arithmetic since then), outcome fields do not
        return math.isclose(float(text), value, rel_tol=1e-12)
    if isinstance(value, bool):
        return str(value) == text
    if isinstance(value, float):
        return (math.isnan(value) and text == "nan") or float(text) == value
    if isinstance(value, int):
        return int(text) == value
    return str(value) == text


def _check(name: str) -> None:
    rows = _published(SOURCE[name])
    assert len(rows) == N
    full = _full_precision(rows)
    recs, _ = evaluate_model(ROOT / "agents" / "policies" / f"{name}-d3.zip", n_episodes=N)
    for rec, row in zip(recs, rows, strict=True):
        got = rec.as_row()
        keys = [k for k in got if k in row and k != "data_dir"]  # the data path is local
        assert len(keys) >= 25
        diff = {k: (got[k], row[k]) for k in keys if not _equal(got[k], row[k], k, full)}
        assert diff == {}, f"{name} seed {row['seed']}: {diff}"


@pytest.mark.realdata
@pytest.mark.parametrize("name", [n for n in SOURCE if n not in SLOW])
def test_shipped_policy_reproduces_its_published_rows(name, data_dir, monkeypatch):
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(data_dir))
    _check(name)


@pytest.mark.slow
@pytest.mark.realdata
@pytest.mark.parametrize("name", SLOW)
def test_shipped_mif_wlstm_policy_reproduces_its_published_rows(name, data_dir, monkeypatch):
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(data_dir))
    _check(name)


@pytest.mark.realdata
def test_residual_cv_loads_pickle_free_as_sb3_loads_it(data_dir, monkeypatch):
    monkeypatch.setenv("CROWDNAV_MIF_DATA", str(data_dir))
    path = ROOT / "agents" / "policies" / "ppo_residual_cv-d3.zip"
    safe, _ = evaluate_model(path, n_episodes=N)
    monkeypatch.setenv("CROWDNAV_MIF_TRUST_PICKLE", "1")
    trusted, _ = evaluate_model(path, n_episodes=N)
    assert [r.as_row() for r in safe] == [r.as_row() for r in trusted]
