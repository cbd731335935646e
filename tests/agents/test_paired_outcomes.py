"""scripts/paired_outcomes.py pairs episodes by training seed and episode seed."""

from __future__ import annotations

import csv

from scripts.paired_outcomes import compare, load

FIELDS = ["policy", "density", "train_seed", "seed", "success", "collision", "at_fault",
          "fault_reason", "contact_ped_age"]


def _row(policy, ts, seed, success):
    return {"policy": policy, "density": 3, "train_seed": ts, "seed": seed,
            "success": str(success), "collision": str(not success), "at_fault": "False",
            "fault_reason": "" if success else "appeared", "contact_ped_age": "0.5"}


def test_seeds_of_a_pooled_row_are_all_paired(tmp_path):
    rows = []
    for seed in range(4):  # reference: 2 training seeds; A: the same 2; B: seed 0; base: none
        rows += [_row("ref", 0, seed, True), _row("ref", 1, seed, seed < 2)]
        rows += [_row("A", 0, seed, seed != 0), _row("A", 1, seed, True)]
        rows += [_row("B", 0, seed, False), _row("base", "", seed, seed == 3)]
    path = tmp_path / "episodes.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)
    out = {r["policy"]: r for r in compare(load(str(path), 3), "ref")}
    key = "only this (vs ref)"
    # A vs ref: seed 0 of train seed 0 lost (ref won); seeds 2, 3 of train seed 1 won (ref lost)
    assert (out["A"]["episodes"], out["A"][key], out["A"]["only reference"]) == (8, 2, 1)
    # B has training seed 0 only: 4 pairs, all lost where ref won
    assert (out["B"]["episodes"], out["B"][key], out["B"]["only reference"]) == (4, 0, 4)
    # a baseline pairs with every training seed of the reference
    assert (out["base"]["episodes"], out["base"][key], out["base"]["only reference"]) == (8, 1, 5)
