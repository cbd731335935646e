r"""Pair the rows of two benchmark runs on the episodes both ran.

docs/agents.md, "Privileged critic". Usage::

    python scripts/experiments/pair_runs.py results/benchmark/dense_learned \
        results/benchmark/dense_learned/privileged --density 10 --check "mpc + cv" \
        --reference "BC + PPO + cv" --out pair_out/episodes.csv.gz

A benchmark run pairs its own rows; a row evaluated later (a new model) is paired with an
earlier run's rows when both ran the same episodes. This writes the rows of ``--density``
of the first run and the rows of the second that the first lacks into one episodes file,
after checking that the rows both runs hold (``--check``, e.g. a planner row) agree episode
by episode (``--rename`` gives a row of the second run another label first, for two runs
of one setup) (the same seeds, starts, goals and outcomes), then prints ``crowdnav-mif
compare`` of that file against ``--reference`` and the at-fault collisions paired the same
way (episodes only this row / only the reference collided at fault, exact McNemar p).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import subprocess
import sys
from pathlib import Path

from crowdnav_mif.agents.stats import mcnemar_p

SAME = ("seed", "start_x", "start_y", "goal_x", "goal_y", "success", "collision", "steps")


def _rows(run: Path) -> list[dict[str, str]]:
    path = run / "episodes.csv.gz" if run.is_dir() else run
    with gzip.open(path, "rt", newline="") as fh:
        return list(csv.DictReader(fh))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("first", type=Path)
    ap.add_argument("second", type=Path)
    ap.add_argument("--density", default="10")
    ap.add_argument("--check", nargs="+", required=True, help="rows both runs hold")
    ap.add_argument("--reference", required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--rename", nargs=2, action="append", default=[], metavar=("ROW", "AS"),
                    help="the second run's row ROW enters as AS (two runs of one setup share "
                         "a label; repeatable)")
    args = ap.parse_args()
    first = [r for r in _rows(args.first) if r["density"] == args.density]
    second = [r for r in _rows(args.second) if r["density"] == args.density]
    names = dict(args.rename)
    for r in second:
        r["policy"] = names.get(r["policy"], r["policy"])
    for row in args.check:
        a = {r["seed"]: tuple(r[k] for k in SAME) for r in first if r["policy"] == row}
        b = {r["seed"]: tuple(r[k] for k in SAME) for r in second if r["policy"] == row}
        if not a or a != b:
            sys.exit(f"row '{row}' differs between the runs (or is missing): they did not run "
                     "the same episodes")
    have = {r["policy"] for r in first}
    rows = first + [r for r in second if r["policy"] not in have]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(args.out, "wt", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(first[0]))
        writer.writeheader()
        writer.writerows(rows)
    subprocess.run([sys.executable, "-m", "crowdnav_mif", "compare", str(args.out),
                    "--reference", args.reference],
                   check=True)
    fault: dict[str, dict[tuple[str, str], bool]] = {}
    for r in rows:  # a row pooled over training seeds holds one episode per (seed, episode)
        key = (r.get("train_seed") or "", r["seed"])
        fault.setdefault(r["policy"], {})[key] = r["at_fault"] == "True"
    ref = fault[args.reference]
    ref_by_episode: dict[str, list[bool]] = {}
    for (_, episode), v in ref.items():
        ref_by_episode.setdefault(episode, []).append(v)

    def ref_of(key: tuple[str, str]) -> list[bool]:
        """The reference's verdicts paired with ``key``.

        The same training seed, else the reference's one row, else (a row without training
        seeds against a pooled reference) the reference's episode of every training seed, as
        ``compare`` pairs success.
        """
        if key in ref:
            return [ref[key]]
        if ("", key[1]) in ref:
            return [ref[("", key[1])]]
        return ref_by_episode.get(key[1], []) if key[0] == "" else []

    print(f"\nat-fault collisions against '{args.reference}' ({sum(ref.values())} episodes):")
    for policy, f in fault.items():
        if policy == args.reference:
            continue
        pairs = [(f[k], r) for k in f for r in ref_of(k)]
        only = sum(a and not b for a, b in pairs)
        other = sum(b and not a for a, b in pairs)
        print(f"  {policy}: {sum(f.values())} at fault; only this {only} / only reference "
              f"{other}, p = {mcnemar_p(only, other):.3g}")


if __name__ == "__main__":
    main()
