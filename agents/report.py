"""A benchmark run's written outputs: tables, paired statistics, why-it-loses, plots.

Files of :func:`write_outputs` (in the run's folder):

- ``results.md``: the pooled table (rates with 95 % Wilson intervals), the paired table
  (every row against the reference row: discordant counts, exact McNemar p, success
  difference with a 95 % paired bootstrap interval) and the why-it-loses table;
- ``results.csv`` (pooled rows), ``cells.csv`` (per cell), ``results.json`` (all of it);
- ``episodes.csv.gz`` (per episode) and ``why.csv.gz`` (per collision and near miss,
  :mod:`agents.why`), gzip-compressed CSV (``crowdnav-mif compare`` reads them, and the
  plain ``.csv`` of older runs);
- ``rates.png`` (rates and, below, the paired differences) and ``trajectories.png``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.stats import RATE_KEYS

_RATE_NAMES = {"at_fault": "at-fault collision"}


def _pct(r: Mapping[str, Any], k: str) -> str:
    if r["episodes"] == 0 or math.isnan(r.get(k, math.nan)):
        return "n/a"
    return f"{100 * r[k]:.1f} [{100 * r[k + '_low']:.1f}, {100 * r[k + '_high']:.1f}]"


def _num(r: Mapping[str, Any], k: str, d: int = 2) -> str:
    if math.isnan(r[k]):
        return "n/a"
    return f"{r[k]:.{d}f} ± {(r[k + '_high'] - r[k + '_low']) / 2:.{d}f}"


def markdown_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The human table: rates in % with 95% Wilson CIs, means ± 95% t half-width."""
    return [{
        "policy": r["policy"], "density": f"x{r['density']}",
        "trained at": ",".join(f"x{d}" for d in r.get("train_densities", [])) or "-",
        "seeds": ",".join(map(str, r["train_seeds"])) or "-", "episodes": str(r["episodes"]),
        **{f"{_RATE_NAMES.get(k, k)} % [95% CI]": _pct(r, k) for k in RATE_KEYS},
        "collisions appeared/stopped/side-rear/drove-in": "/".join(
            str(r.get(f"collisions_{k}", 0)) for k in
            ("appeared", "stopped", "not_approaching", "robot_drove_in")),
        "success by seed %": "/".join(map(str, r.get("success_by_seed", []))) if len(
            r.get("success_by_seed", [])) > 1 else "-",
        "time to goal [s]": _num(r, "time_to_goal"), "path [m]": _num(r, "path_length"),
        "min dist [m]": _num(r, "min_distance"), "intrusion": _num(r, "intrusion_ratio", 3),
    } for r in rows]


def cell_id(res: Mapping[str, Any]) -> dict[str, Any]:
    """The identifying columns of a cell's rows in the CSV files."""
    c = res["cell"]
    return {"policy": c["label"], "observation": c["observation"], "density": c["density"],
            "train_seed": c["train_seed"], "train_density": c.get("train_density"),
            "model": c["model"] or "", **res.get("data", {})}


def whole_cells(results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One summary row per cell, the episode chunks of a split cell merged (``cells.csv``).

    A chunked grid (``--chunk``) runs a cell as consecutive cells of a few episodes; they are
    an execution detail, so the cell table pools them again (their episodes, summed wall
    time), in first-seen order. Unchunked cells are their own rows.
    """
    from crowdnav_mif.agents.stats import summarize, summary_row

    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for res in results:
        groups.setdefault(tuple(sorted(cell_id(res).items(), key=lambda kv: kv[0])),
                          []).append(res)
    rows = []
    for members in groups.values():
        recs = [rec for m in members for rec in m["records"]]
        summary = (members[0]["summary"] if len(members) == 1
                   else summary_row(summarize(recs)))
        rows.append({**cell_id(members[0]), **summary,
                     "wall_s": sum(float(m["wall_s"]) for m in members)})
    return rows


def why_events(results: Sequence[Mapping[str, Any]]) -> tuple[list[dict[str, Any]], int]:
    """Every cell's why events with its id columns, and how many cells had none recorded."""
    events, missing = [], 0
    for res in results:
        if res.get("why") is None:
            missing += 1
            continue
        c = res["cell"]
        events += [{"policy": c["label"], "density": c["density"],
                    "train_seed": c["train_seed"], **e} for e in res["why"]]
    return events, missing


def paired_section(paired: Sequence[Mapping[str, Any]], reference: str,
                   missing: Sequence[int]) -> str:
    """The results.md section of the paired comparison."""
    from crowdnav_mif.agents.paired import paired_markdown_rows

    from crowdnav_mif.io import markdown_table

    head = (f"## Paired against `{reference}`\n\nEach row against the reference on the "
            "episodes both ran (same episode seed; PPO rows seed by seed): episodes only this "
            "row / only the reference solved, McNemar's exact two-sided p on them, and the "
            "success difference (row minus reference, percentage points) with a 95 % paired "
            "bootstrap interval (10,000 resamples, seed 0).\n\n")
    body = markdown_table(paired_markdown_rows(paired)) + "\n" if paired else ""
    gaps = "".join(f"\nNo row `{reference}` at x{d}: no paired comparison there.\n"
                   for d in missing)
    return head + body + gaps


def why_section(events: Sequence[Mapping[str, Any]], missing_cells: int,
                episodes: Mapping[tuple[str, int], int]) -> str:
    """The results.md section of the why-it-loses table."""
    from crowdnav_mif.agents.why import LAST_DECISIONS, NEAR_MISS_GAP, TURN_DEG, WINDOW_S, why_table

    from crowdnav_mif.io import markdown_table

    head = (f"## Why rows lose: the pedestrian at each collision and near miss\n\n"
            f"One event per collision and per other pedestrian closer than "
            f"{NEAR_MISS_GAP} m (surface gap); its behaviour over the {WINDOW_S:g} s before "
            f"(turning: heading change > {TURN_DEG:g} deg between the first and last second) "
            f"and the error of the observed forecast of it at 1, 2 and 4 s ahead (the most "
            f"probable trajectory; mean over the last {LAST_DECISIONS} decisions before the "
            "event; `none`: the held position).\n\n")
    rows = why_table(events, episodes)
    body = markdown_table(rows, floatfmt="g") + "\n" if rows else "No collisions or near misses.\n"
    note = (f"\n{missing_cells} cell(s) ran without the probe (cached from before it, or an "
            "env it cannot read): their episodes are not in this table.\n"
            if missing_cells else "")
    return head + body + note


def write_outputs(results: Sequence[Mapping[str, Any]], out_dir: str | Path,
                  reference: str) -> dict[str, Path]:
    """Write every file of the module docstring; returns the written paths by name."""
    from crowdnav_mif.agents.benchmark import check_same_episodes, pooled_rows
    from crowdnav_mif.agents.paired import missing_reference, paired_by_density, write_table
    from crowdnav_mif.agents.plots import plot_rates, plot_trajectories
    from crowdnav_mif.agents.why import why_table

    from crowdnav_mif.io import atomic_write, markdown_table, write_csv

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pooled = pooled_rows(results)
    episodes = [{**cell_id(res), **rec} for res in results for rec in res["records"]]
    paired = paired_by_density(episodes, reference)
    events, no_probe = why_events(results)
    n_eps = {(r["policy"], int(r["density"])): int(r["episodes"]) for r in pooled}
    same = check_same_episodes(results)
    paths = {"markdown": out / "results.md", "pooled_csv": out / "results.csv",
             "cells_csv": out / "cells.csv", "episodes_csv": out / "episodes.csv.gz",
             "why_csv": out / "why.csv.gz", "json": out / "results.json"}
    md = (markdown_table(markdown_rows(pooled)) + "\n\nAll cells of a density saw the same "
          f"episodes (seeds, starts, goals): {'yes' if same else 'NO'}.\n\n"
          + paired_section(paired, reference, missing_reference(episodes, reference)) + "\n"
          + why_section(events, no_probe, n_eps))
    with atomic_write(paths["markdown"], "w") as fh:
        fh.write(md)
    write_csv(paths["pooled_csv"], [
        {**r, "train_seeds": " ".join(map(str, r["train_seeds"])),
         "train_densities": " ".join(map(str, r["train_densities"])),
         "success_by_seed": " ".join(map(str, r["success_by_seed"]))} for r in pooled])
    cells = whole_cells(results)
    write_csv(paths["cells_csv"], cells)
    write_table(paths["episodes_csv"], episodes)
    write_table(paths["why_csv"], events)
    doc = {"pooled": pooled,
           "cells": [{k: v for k, v in c.items() if k != "wall_s"} for c in cells],
           "same_episodes": same, "reference": reference, "paired": paired,
           "why": why_table(events, n_eps)}
    with atomic_write(paths["json"], "w") as fh:
        fh.write(json.dumps(doc, indent=2, default=str) + "\n")
    paths["rates_plot"] = plot_rates(pooled, out / "rates.png", paired=paired)
    traj = plot_trajectories(results, out / "trajectories.png")
    if traj is not None:
        paths["trajectories_plot"] = traj
    return paths
