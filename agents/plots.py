"""Benchmark figures: outcome rates with 95% CIs, and example trajectories on the forum floor."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_rates(rows: Sequence[Mapping[str, Any]], path: str | Path,
               paired: Sequence[Mapping[str, Any]] | None = None) -> Path:
    """Grouped bars of success / collision / at-fault / timeout per policy, one panel per density.

    With ``paired`` (:func:`agents.paired.paired_by_density`) a second row of panels shows
    each row's success difference from the reference row in points, with its 95 % paired
    bootstrap interval and the exact McNemar p above it.

    Args:
        rows: pooled rows (:func:`agents.benchmark.pooled_rows`).
        path: output PNG.
        paired: paired comparisons of the same rows (optional).
    """
    plt = _pyplot()
    densities = sorted({int(r["density"]) for r in rows}) or [1]
    n_rows = 2 if paired else 1
    fig, axes = plt.subplots(n_rows, len(densities), figsize=(5.5 * len(densities), 4 * n_rows),
                             squeeze=False)
    for ax, d in zip(axes[0], densities, strict=True):
        _rate_panel(ax, [r for r in rows if int(r["density"]) == d], d)
    if paired:
        for ax, d in zip(axes[1], densities, strict=True):
            _paired_panel(ax, [r for r in rows if int(r["density"]) == d],
                          [p for p in paired if int(p["density"]) == d], d)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


_COLOURS = {"success": "tab:green", "collision": "tab:red", "at_fault": "tab:purple",
            "timeout": "tab:grey"}


def _rate_panel(ax: Any, sub: Sequence[Mapping[str, Any]], d: int) -> None:
    """One density's grouped bars with Wilson intervals."""
    width = 0.8 / len(_COLOURS)
    x = np.arange(len(sub))
    for j, key in enumerate(_COLOURS):
        val = np.array([100 * r.get(key, np.nan) for r in sub])
        err = np.array([[100 * (r.get(key, np.nan) - r.get(f"{key}_low", np.nan)) for r in sub],
                        [100 * (r.get(f"{key}_high", np.nan) - r.get(key, np.nan)) for r in sub]])
        err = np.nan_to_num(err).clip(min=0)
        ax.bar(x + (j - 1.5) * width, np.nan_to_num(val), width, yerr=err, capsize=2,
               label=key.replace("_", "-"), color=_COLOURS[key])
    ax.set_xticks(x, [r["policy"] for r in sub], rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 100)
    ax.set_ylabel("% of episodes (95% Wilson CI)")
    counts = sorted({int(r["episodes"]) for r in sub})
    shown = "-".join(str(c) for c in (counts[:1] + counts[-1:] if len(counts) > 1 else counts))
    ax.set_title(f"density x{d}, {shown or 0} episodes/row (seeds pooled)")


def _paired_panel(ax: Any, sub: Sequence[Mapping[str, Any]],
                  paired: Sequence[Mapping[str, Any]], d: int) -> None:
    """One density's success differences from the reference, in the rate panel's order."""
    by = {p["policy"]: p for p in paired}
    x = np.arange(len(sub))
    ref = paired[0]["reference"] if paired else None
    for i, r in enumerate(sub):
        p = by.get(r["policy"])
        if p is None or not p["pairs"] or p["policy"] == p["reference"]:
            continue
        v, lo, hi = (100 * p[k] for k in ("success_diff", "success_diff_low",
                                          "success_diff_high"))
        colour = "tab:green" if lo > 0 else "tab:red" if hi < 0 else "tab:blue"
        ax.errorbar(i, v, yerr=[[v - lo], [hi - v]], fmt="o", color=colour, capsize=3)
        ax.annotate(f"{p['only_this']}/{p['only_reference']}\np={p['mcnemar_p']:.2g}", (i, hi),
                    textcoords="offset points", xytext=(0, 3), ha="center", fontsize=6)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_xticks(x, [r["policy"] for r in sub], rotation=30, ha="right", fontsize=8)
    ax.set_xlim(-0.5, len(sub) - 0.5)
    ax.set_ylabel("success minus reference [points]")
    ax.set_title(f"x{d}: paired against {ref or 'no reference row'} (95% bootstrap; "
                 "only this/only ref, McNemar p)", fontsize=8)


def plot_trajectories(results: Sequence[Mapping[str, Any]], path: str | Path,
                      density: int | None = None) -> Path | None:
    """Robot paths of every policy on the first recorded episode of one density.

    Pedestrians are drawn as faint dots along their tracks. Returns None when no cell
    recorded trajectories.
    """
    have = [r for r in results if r.get("trajectories")]
    if not have:
        return None
    d = density if density is not None else max(int(r["cell"]["density"]) for r in have)
    have = [r for r in have if int(r["cell"]["density"]) == d] or have
    seed = have[0]["trajectories"][0]["seed"]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5.5))
    same = [t for r in have for t in r["trajectories"] if t["seed"] == seed]
    first = max(same, key=lambda t: len(t["robot"]))  # the longest shows most pedestrians
    peds = [np.asarray(p).reshape(-1, 2) for p in first["pedestrians"]]
    if peds:
        allp = np.concatenate(peds)
        ax.scatter(allp[:, 0], allp[:, 1], s=2, c="0.75", label="pedestrians (all steps)")
    for res in have:
        tr = next((t for t in res["trajectories"] if t["seed"] == seed), None)
        if tr is None:
            continue
        xy = np.asarray(tr["robot"])
        end = res["records"][0]
        tag = "success" if end["success"] else "collision" if end["collision"] else "timeout"
        ax.plot(xy[:, 0], xy[:, 1], lw=1.8, label=f"{res['cell']['label']} ({tag})")
    ax.plot(*first["robot"][0], "ko", label="start")
    ax.plot(*first["goal"], "k*", ms=14, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"episode seed {seed}, density x{d}")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_curves(curves: Mapping[str, Sequence[Mapping[str, float]]], path: str | Path) -> Path:
    """EvalCallback learning curves: held-out success rate and mean return vs env steps."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for name, curve in curves.items():
        t = [c["timesteps"] for c in curve]
        a1.plot(t, [c.get("success_rate", np.nan) for c in curve], marker=".", label=name)
        a2.plot(t, [c["mean_return"] for c in curve], marker=".", label=name)
    a1.set_ylabel("held-out success rate (train split, fixed seeds)")
    a2.set_ylabel("held-out mean return")
    for a in (a1, a2):
        a.set_xlabel("env steps")
        a.grid(alpha=0.3)
    a1.legend(fontsize=7)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
