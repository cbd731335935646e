"""scripts/experiments/select_checkpoints.py: which checkpoints it runs and which it keeps."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest


def _script():
    path = Path(__file__).parents[2] / "scripts" / "experiments" / "select_checkpoints.py"
    spec = importlib.util.spec_from_file_location("select_checkpoints", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_checkpoints_thinned_from_a_step_count(tmp_path):
    mod = _script()
    (tmp_path / "checkpoints").mkdir()
    for s in (100000, 200000, 255424, 300000, 355424, 455424, 490304, 600000):
        (tmp_path / "checkpoints" / f"ckpt_{s}_steps.zip").write_bytes(b"")
    (tmp_path / "checkpoints" / "notes.txt").write_text("not a checkpoint")
    kept = [s for s, _ in mod.checkpoints(tmp_path, 200000, 150000)]
    assert kept == [200000, 355424, 600000]
    assert [s for s, _ in mod.checkpoints(tmp_path, 450000, 0)] == [455424, 490304, 600000]
    with pytest.raises(SystemExit, match="no checkpoint at or after 700000 steps"):
        mod.checkpoints(tmp_path, 700000, 0)
    with pytest.raises(SystemExit, match="no checkpoints/ckpt"):
        mod.checkpoints(tmp_path / "checkpoints", 0, 0)


def test_choose_most_successes_then_fewer_at_fault_then_earlier():
    mod = _script()

    def res(label, outcomes):  # outcomes: (success, at_fault) per episode
        return {"cell": {"label": label},
                "records": [{"success": s, "at_fault": f} for s, f in outcomes]}

    labels = {"a@1": ("a", 1, Path("a1")), "a@2": ("a", 2, Path("a2")),
              "a@3": ("a", 3, Path("a3")), "b@1": ("b", 1, Path("b1")),
              "b@2": ("b", 2, Path("b2"))}
    results = [
        res("mpc", [(True, False)] * 3),  # the planner row is not a candidate
        res("a@1", [(True, False), (False, True), (False, False)]),
        res("a@2", [(True, False), (True, False), (False, True)]),
        res("a@3", [(True, False), (True, False), (False, False)]),  # same successes, no fault
        res("b@1", [(True, False), (False, False)]),
        res("b@2", [(True, False)]),  # a cell split in two chunks pools by label
        res("b@2", [(False, False)]),
    ]
    best = mod.choose(results, labels)
    assert best["a"]["steps"] == 3 and best["a"]["successes"] == 2
    assert best["a"]["at_fault"] == 0 and best["a"]["checkpoint"] == "a3"
    assert best["b"]["steps"] == 1 and best["b"]["episodes"] == 2  # a tie: the earlier one
