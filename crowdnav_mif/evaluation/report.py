"""Tables of the predictor evaluation beside the paper's figures; markdown, CSV, JSON."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.evaluation.windows import FilterRun
from crowdnav_mif.io import markdown_table
from crowdnav_mif.io import write_csv as _write_csv

#: Table II of the paper: ID -> (tau, IMM, NTI, IEA %, NLL, min AOE, min FOE, mean AOE,
#: mean FOE); IEA is N/A (None) for NTI = 34.
PAPER_TABLE_II: dict[int, tuple] = {
    1: (1, True, 1, 75.0, 7.773, 0.448, 0.774, 0.665, 1.236),
    2: (1, True, 3, 92.3, 4.411, 0.298, 0.455, 0.686, 1.279),
    3: (1, True, 34, None, 2.412, 0.221, 0.283, 0.778, 1.463),
    4: (10, True, 1, 77.2, 7.717, 0.411, 0.698, 0.636, 1.179),
    5: (10, True, 3, 89.0, 5.664, 0.315, 0.493, 0.640, 1.187),
    6: (10, True, 34, None, 4.689, 0.282, 0.421, 0.650, 1.206),
    7: (1, False, 1, 73.0, 7.970, 0.494, 0.865, 0.711, 1.325),
    8: (1, False, 3, 88.4, 5.035, 0.367, 0.591, 0.732, 1.368),
    9: (1, False, 34, None, 3.821, 0.318, 0.478, 0.813, 1.529),
    10: (10, False, 1, 62.6, 8.699, 0.564, 1.001, 0.790, 1.479),
    11: (10, False, 3, 79.6, 7.455, 0.514, 0.891, 0.793, 1.484),
    12: (10, False, 34, None, 7.168, 0.503, 0.866, 0.795, 1.489),
}
#: Table I of the paper (mean AOE, mean FOE) [m]
PAPER_TABLE_I: dict[str, tuple[float, float]] = {
    "SF": (3.124, 3.909), "LSTM": (2.132, 3.005), "SLSTM": (1.524, 2.510),
    "ALSTM": (0.986, 1.311), "SGAN": (1.042, 2.088),
    "MIF-WLSTM_1": (0.665, 1.236), "MIF-WLSTM_4": (0.636, 1.179),
}
#: Table III of the paper (AOE, FOE, MOE) [m]; None = N/A
PAPER_TABLE_III: dict[str, tuple] = {
    "LM": (2.401, 4.987, 5.044), "ILM": (0.580, None, 1.040), "LSTM": (1.778, 3.459, 3.570),
    "ILSTM": (1.394, 2.440, 2.604), "WLSTM": (0.427, 0.201, 0.792),
}


#: the paper columns of :func:`table_ii`
PAPER_COLUMNS: tuple[str, ...] = ("paper IEA %", "paper NLL", "paper mean AOE", "paper mean FOE")


def mif_name(model: str, tau: float, imm: bool) -> str:
    """Label of one MIF variant, e.g. ``"MIF-WLSTM tau=10 IMM"``."""
    return f"MIF-{model.upper()} tau={tau:g} {'IMM' if imm else 'noIMM'}"


def _r(x: Any, nd: int = 3) -> Any:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return round(float(x), nd)


def table_ii(run: FilterRun, models: Sequence[str]) -> list[dict[str, Any]]:
    """Parametric study (paper Table II) at 20 steps for each MIF motion model."""
    rows = []
    a = run.acc
    for model in models:
        for pid, (tau, imm, nti, *paper) in PAPER_TABLE_II.items():
            name = mif_name(model, tau, imm)
            key = (name, str(nti), "h20")
            if a.count(key, "mean_aoe") == 0:
                continue
            iea = a.mean((name, "iea", "final"), "iea1" if nti == 1 else "iea3")
            rows.append({
                "method": f"MIF-{model.upper()}", "ID": pid, "tau": tau,
                "IMM": "yes" if imm else "no", "NTI": nti,
                "IEA %": _r(100 * iea, 1) if nti < 34 else "n/a",
                "NLL": _r(a.mean(key, "nll")),
                "min AOE": _r(a.mean(key, "min_aoe")), "min FOE": _r(a.mean(key, "min_foe")),
                "mean AOE": _r(a.mean(key, "mean_aoe")), "mean FOE": _r(a.mean(key, "mean_foe")),
                # the paper's Table II is a study of MIF-WLSTM only
                **({"paper IEA %": paper[0] if paper[0] is not None else "n/a",
                    "paper NLL": paper[1], "paper mean AOE": paper[4], "paper mean FOE": paper[5]}
                   if model == "wlstm" else dict.fromkeys(PAPER_COLUMNS, "n/a")),
            })
    return rows


def table_i(run: FilterRun, baselines: Sequence[str], models: Sequence[str]) -> list[dict]:
    """Comparison at 20 steps (paper Table I): baselines and MIF IDs 1 and 4 (NTI = 1)."""
    rows = []
    a = run.acc
    for b in baselines:
        key = (b, "-", "h20")
        if a.count(key, "mean_aoe"):
            p = PAPER_TABLE_I.get(b.upper(), (None, None))
            rows.append({"method": b.upper(), "mean AOE": _r(a.mean(key, "mean_aoe")),
                         "mean FOE": _r(a.mean(key, "mean_foe")), "paper AOE": _r(p[0]),
                         "paper FOE": _r(p[1]), "windows": a.count(key, "mean_aoe")})
    for model in models:
        for pid, tau in ((1, 1.0), (4, 10.0)):
            key = (mif_name(model, tau, True), "1", "h20")
            if not a.count(key, "mean_aoe"):
                continue
            p = PAPER_TABLE_I.get(f"MIF-{model.upper()}_{pid}", (None, None))
            rows.append({"method": f"MIF-{model.upper()}_{pid}",
                         "mean AOE": _r(a.mean(key, "mean_aoe")),
                         "mean FOE": _r(a.mean(key, "mean_foe")), "paper AOE": _r(p[0]),
                         "paper FOE": _r(p[1]), "windows": a.count(key, "mean_aoe")})
    return rows


def long_horizon(run: FilterRun, names: Sequence[str]) -> list[dict[str, Any]]:
    """Mean AOE/FOE at 2 s, 5 s and to the end of the track (NTI = 1 and 34 for the MIF).

    A run that scored the planner's horizons (1, 3, 4 s) gets their columns too, and NLL
    columns for the horizons whose NLL was computed; a default run's table is unchanged.
    """
    rows = []
    a = run.acc
    spans = [("h20", "2 s"), ("h50", "5 s"), ("end", "to end")]
    extra = [(f"h{k}", f"{k // 10} s") for k in (10, 30, 40)]
    planner = any(a.count((n, t, h), "mean_aoe") for n in names for t in ("-", "1", "34")
                  for h, _ in extra)
    if planner:
        spans = [extra[0], spans[0], extra[1], extra[2], *spans[1:]]
    for name in names:
        for nti in ("-", "1", "34"):
            if not a.count((name, nti, "h20"), "mean_aoe"):
                continue
            row: dict[str, Any] = {"method": name, "NTI": nti if nti != "-" else ""}
            for hz, label in spans:
                row[f"AOE {label}"] = _r(a.mean((name, nti, hz), "mean_aoe"))
                row[f"FOE {label}"] = _r(a.mean((name, nti, hz), "mean_foe"))
            for hz, label in spans if planner else ():  # n/a where not computed
                row[f"NLL {label}"] = _r(a.mean((name, nti, hz), "nll"))
            row["windows 5 s"] = a.count((name, nti, "h50"), "mean_aoe")
            rows.append(row)
    return rows


def table_iii_with_paper(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Table III rows (goal given) with the paper's numbers beside the "all" rows."""
    out = []
    for r in rows:
        p = PAPER_TABLE_III.get(r["model"], (None, None, None))
        show = r["observed"] == "all"
        out.append({
            "model": r["model"], "observed": r["observed"], "AOE": _r(r["AOE"]),
            "FOE": _r(r["FOE"]), "MOE": _r(r["MOE"]), "n": r["n"],
            "paper AOE": _r(p[0]) if show else "", "paper FOE": _r(p[1]) if show else "",
            "paper MOE": _r(p[2]) if show else "",
        })
    return out


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rows to CSV (:func:`crowdnav_mif.io.write_csv`)."""
    _write_csv(path, rows)


def write_markdown(path: Path, sections: list[tuple[str, str, list[dict[str, Any]]]]) -> str:
    """``(title, note, rows)`` sections to one markdown file; returns the text."""
    parts = []
    for title, note, rows in sections:
        parts.append(f"## {title}\n\n{note}\n\n{markdown_table(rows)}\n" if note else
                     f"## {title}\n\n{markdown_table(rows)}\n")
    text = "\n".join(parts)
    path.write_text(text, encoding="utf-8")
    return text
