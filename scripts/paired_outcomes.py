"""Paired comparison of benchmark rows on their common episodes, and where collisions happen.

    .venv/bin/python -m scripts.paired_outcomes results/benchmark/nav/episodes.csv \
        --density 3 --reference "mpc + cv" [--json]

For every row of the density: episodes in common with the reference, successes, how many
episodes only this row / only the reference solved (the discordant pairs behind a McNemar
test, with its exact two-sided p-value), and the collisions by the attribution rule's reason
with the age of the touched pedestrian at contact (median and the share younger than 3 s).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from collections import defaultdict
from typing import Any

import numpy as np
from scipy import stats as sps


def load(path: str, density: int) -> dict[str, dict[tuple[str, int], dict[str, str]]]:
    """Episode rows of ``density`` by policy label and (training seed, episode seed).

    A PPO row pooled over training seeds keeps every seed's episodes; baselines and planners
    have the training seed "".
    """
    rows: dict[str, dict[tuple[str, int], dict[str, str]]] = defaultdict(dict)
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            if int(r["density"]) == density:
                rows[r["policy"]][(r.get("train_seed", "") or "", int(r["seed"]))] = r
    return rows


def pairs(eps: dict[tuple[str, int], dict[str, str]],
          base: dict[tuple[str, int], dict[str, str]]) -> list[tuple[dict, dict]]:
    """(row episode, reference episode) pairs on the same training and episode seed.

    A row without training seeds (a baseline) pairs each episode seed with every training
    seed of the other side.
    """
    common = sorted(set(eps) & set(base))
    if common:
        return [(eps[k], base[k]) for k in common]
    if {t for t, _ in eps} == {""}:
        return [(eps[("", s)], base[(t, s)]) for t, s in sorted(base) if ("", s) in eps]
    if {t for t, _ in base} == {""}:
        return [(eps[(t, s)], base[("", s)]) for t, s in sorted(eps) if ("", s) in base]
    return []


def mcnemar_p(only: int, only_ref: int) -> float:
    """McNemar's exact two-sided p-value from the discordant pair counts (1.0 without any)."""
    return float(sps.binomtest(only, only + only_ref).pvalue) if only + only_ref else 1.0


def compare(rows: dict[str, dict[tuple[str, int], dict[str, str]]],
            ref: str) -> list[dict[str, Any]]:
    """One summary per row against the reference row on their paired episodes (:func:`pairs`)."""
    base = rows[ref]
    out = []
    for label, eps in rows.items():
        paired = pairs(eps, base)
        won = [a["success"] == "True" for a, _ in paired]
        ref_won = [b["success"] == "True" for _, b in paired]
        only = sum(a and not b for a, b in zip(won, ref_won, strict=True))
        only_ref = sum(b and not a for a, b in zip(won, ref_won, strict=True))
        p = mcnemar_p(only, only_ref)
        hits = [a for a, _ in paired if a["collision"] == "True"]
        ages = np.array([float(h["contact_ped_age"]) for h in hits if h["fault_reason"]])
        fault_ages = np.array([float(h["contact_ped_age"]) for h in hits
                               if h["at_fault"] == "True"])
        reasons: dict[str, int] = defaultdict(int)
        for h in hits:
            reasons[h["fault_reason"] or "unjudged"] += 1
        out.append({
            "policy": label, "episodes": len(paired), "success": sum(won),
            f"only this (vs {ref})": only, "only reference": only_ref,
            "mcnemar p": round(p, 4), "collisions": len(hits),
            "at fault": int(len(fault_ages)), "reasons": dict(reasons),
            "at-fault ped age median [s]": _median(fault_ages),
            "collision ped age < 3 s": f"{int((ages < 3.0).sum())}/{len(ages)}",
        })
    return out


def _median(x: np.ndarray) -> float:
    return round(float(np.median(x)), 2) if len(x) else math.nan


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("episodes_csv")
    p.add_argument("--density", type=int, default=3)
    p.add_argument("--reference", default="mpc + cv")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rows = load(args.episodes_csv, args.density)
    if args.reference not in rows:
        print(f"no row '{args.reference}' at density {args.density}", file=sys.stderr)
        return 1
    table = compare(rows, args.reference)
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    from crowdnav_mif.io import markdown_table

    print(markdown_table([{k: (json.dumps(v) if isinstance(v, dict) else v)
                           for k, v in r.items()} for r in table]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
