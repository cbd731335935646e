"""Paired statistics (McNemar, paired bootstrap), episode pairing and ``crowdnav-mif compare``."""

from __future__ import annotations

import csv
import gzip
import json
import math

import pytest
from crowdnav_mif.agents.paired import paired_by_density, read_table, write_table
from crowdnav_mif.agents.stats import (
    mcnemar_p,
    pair_episodes,
    paired_bootstrap_diff,
    paired_outcome,
)

from crowdnav_mif.cli import main


def _exact_two_sided(k: int, n: int) -> float:
    """Hand-computed: twice the smaller binomial tail at p = 1/2 (capped at 1)."""
    lo = min(k, n - k)
    return min(1.0, 2 * sum(math.comb(n, i) for i in range(lo + 1)) / 2**n)


@pytest.mark.parametrize(("only", "only_ref", "p"), [
    (35, 19, 0.0402), (58, 22, 0.0000701), (11, 13, 0.8388), (15, 3, 0.00754), (0, 3, 0.25),
])
def test_mcnemar_exact_against_hand_computed_tails(only, only_ref, p):
    assert mcnemar_p(only, only_ref) == pytest.approx(_exact_two_sided(only, only + only_ref))
    assert mcnemar_p(only, only_ref) == pytest.approx(p, rel=2e-3)


def test_mcnemar_without_discordant_pairs_is_one():
    assert mcnemar_p(0, 0) == 1.0


def test_paired_bootstrap_matches_the_normal_approximation():
    # 1000 pairs, 35 only this, 19 only the reference: d = 0.016; the paired difference has
    # variance (p10 + p01 - d^2) / n = (0.054 - 0.000256) / 1000, sd 0.007331, so the 95 %
    # interval is about 0.016 -+ 1.96 * 0.007331 = [0.00163, 0.03037]
    est = paired_bootstrap_diff(35, 19, 1000, n_boot=20_000, seed=0)
    assert est.value == pytest.approx(0.016)
    assert est.low == pytest.approx(0.00163, abs=0.0015)
    assert est.high == pytest.approx(0.03037, abs=0.0015)
    assert paired_bootstrap_diff(35, 19, 1000, seed=3) == paired_bootstrap_diff(35, 19, 1000,
                                                                              seed=3)
    zero = paired_bootstrap_diff(0, 0, 50)
    assert (zero.value, zero.low, zero.high) == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="only_this \\+ only_ref <= n"):
        paired_bootstrap_diff(3, 3, 5)


def test_paired_outcome_counts_discordant_pairs():
    this = [True, True, False, False, True, True]
    ref = [True, False, True, False, False, True]
    out = paired_outcome(this, ref)
    assert (out["pairs"], out["success"], out["reference_success"]) == (6, 4, 3)
    assert (out["only_this"], out["only_reference"]) == (2, 1)
    assert out["mcnemar_p"] == pytest.approx(1.0)  # 2 of 3 discordant: 2 * 4/8 > 1 -> 1
    assert out["success_diff"] == pytest.approx(1 / 6)
    assert out["success_diff_low"] <= out["success_diff"] <= out["success_diff_high"]


def test_pooled_seeds_pair_seed_by_seed():
    ref = {(t, s): True for t in ("0", "1") for s in range(3)}
    ppo = {("1", s): False for s in range(3)}
    base = {("", s): s == 0 for s in range(3)}
    assert len(pair_episodes(ppo, ref)) == 3  # training seed 1 only
    assert len(pair_episodes(base, ref)) == 6  # a baseline against every training seed
    assert len(pair_episodes(ref, base)) == 6


FIELDS = ["policy", "density", "train_seed", "seed", "success"]


def _episodes(tmp_path, gz: bool):
    rows = []
    for s in range(20):  # ref wins 0-14; A wins 5-19 (5 only ref, 5 only A); B loses 0-9
        rows.append({"policy": "ref", "density": 3, "train_seed": "", "seed": s,
                     "success": s < 15})
        rows.append({"policy": "A", "density": 3, "train_seed": "", "seed": s,
                     "success": s >= 5})
        rows.append({"policy": "B", "density": 3, "train_seed": "", "seed": s,
                     "success": s >= 10})
        rows.append({"policy": "A", "density": 6, "train_seed": "", "seed": s,
                     "success": True})
    path = tmp_path / ("episodes.csv.gz" if gz else "episodes.csv")
    write_table(path, rows)
    return path


def test_tables_round_trip_csv_and_gzip(tmp_path):
    gz, plain = _episodes(tmp_path, True), _episodes(tmp_path, False)
    assert gzip.decompress(gz.read_bytes()) == plain.read_bytes()
    assert read_table(gz) == read_table(plain)
    with plain.open() as fh:
        assert next(csv.reader(fh)) == FIELDS
    (tmp_path / "torn.csv.gz").write_bytes(gz.read_bytes()[:30])
    with pytest.raises(ValueError, match="torn.csv.gz: not a readable CSV"):
        read_table(tmp_path / "torn.csv.gz")


def test_paired_by_density_skips_densities_without_the_reference(tmp_path):
    rows = paired_by_density(read_table(_episodes(tmp_path, True)), "ref")
    by = {r["policy"]: r for r in rows}
    assert {r["density"] for r in rows} == {3}
    assert (by["A"]["only_this"], by["A"]["only_reference"]) == (5, 5)
    assert by["A"]["mcnemar_p"] == pytest.approx(1.0)
    # B: wins 10-14 with ref, 15-19 alone, loses 0-9 of which ref won all: 5 vs 10
    assert (by["B"]["only_this"], by["B"]["only_reference"]) == (5, 10)
    assert by["B"]["mcnemar_p"] == pytest.approx(_exact_two_sided(5, 15))
    assert by["B"]["success_diff"] == pytest.approx(-0.25)


def test_compare_cli_reads_csv_and_gz_and_names_bad_input(tmp_path, capsys):
    gz = _episodes(tmp_path, True)
    assert main(["compare", str(gz), "--reference", "ref", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {(r["policy"], r["only_this"], r["only_reference"]) for r in doc["paired"]} == {
        ("ref", 0, 0), ("A", 5, 5), ("B", 5, 10)}
    plain = _episodes(tmp_path, False)
    assert main(["compare", str(plain), "--reference", "ref", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["paired"] == doc["paired"]
    assert main(["compare", str(tmp_path), "--reference", "ref"]) == 0  # the folder: .csv.gz
    assert "| B | x3 | 20 | 10 vs 15 | 5 / 10 | 0.3018 | -25.0 [" in capsys.readouterr().out
    assert main(["compare", str(gz), "--reference", "C"]) == 1
    assert "--reference 'C': no such row at x3, x6" in capsys.readouterr().err
    assert main(["compare", str(gz), "--reference", "ref", "--density", "9"]) == 1
    assert "--density 9: not in" in capsys.readouterr().err
    assert main(["compare", str(gz), "--reference", "ref", "--why"]) == 1
    assert "no why table at" in capsys.readouterr().err


def test_compare_why_tabulates_the_events_beside_the_episodes(tmp_path, capsys):
    gz = _episodes(tmp_path, True)
    ev = {"density": 3, "train_seed": "", "kind": "collision", "ped": 4, "at_fault": True,
          "behaviour": "turning", "err_1s": 0.5, "err_2s": 1.5, "err_4s": math.nan}
    write_table(tmp_path / "why.csv.gz", [
        {"policy": "A", "seed": 1, **ev}, {"policy": "A", "seed": 2, **ev, "err_1s": 0.3},
        {"policy": "B", "seed": 1, **ev, "kind": "near miss", "behaviour": "straight"},
        {"policy": "A", "seed": 1, **ev, "density": 6}])
    assert main(["compare", str(gz), "--reference", "ref", "--why", "--json"]) == 0
    why = json.loads(capsys.readouterr().out)["why"]
    assert [(r["policy"], r["density"], r["behaviour"], r["collisions"], r["near misses"])
            for r in why] == [("A", "x3", "turning", 2, 0), ("B", "x3", "straight", 0, 1),
                              ("A", "x6", "turning", 1, 0)]  # no reference needed for these
    assert why[0]["err 1 s [m]"] == pytest.approx(0.4) and why[0]["err 4 s [m]"] == "n/a"
    assert why[0]["per 100 episodes"] == pytest.approx(10.0)  # 2 events in 20 episodes
