"""Paired comparison of benchmark rows, and the episode tables they are read from.

Every row of a density is compared with a reference row (default ``mpc + cv``) on the
episodes both ran (:func:`agents.stats.pair_episodes`: the same episode seed and, for PPO
rows pooled over training seeds, the same training seed). The benchmark writes the result
into results.md, results.json and the plot; ``crowdnav-mif compare`` recomputes it from an
existing run's ``episodes.csv.gz`` (or an older ``episodes.csv``).
"""

from __future__ import annotations

import csv
import gzip
import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.stats import N_BOOTSTRAP, paired_rows

#: the default reference row
REFERENCE = "mpc + cv"


def read_table(path: str | Path) -> list[dict[str, str]]:
    """Rows of a ``.csv`` or ``.csv.gz`` file (gzip read by its magic bytes, not its name).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not CSV (e.g. a truncated gzip), naming the file.
    """
    p = Path(path)
    raw = p.read_bytes()
    try:
        text = gzip.decompress(raw).decode("utf-8") if raw[:2] == b"\x1f\x8b" else raw.decode(
            "utf-8")
    except (OSError, EOFError, UnicodeDecodeError) as exc:
        raise ValueError(f"{p}: not a readable CSV or gzip-compressed CSV: {exc}") from None
    return list(csv.DictReader(io.StringIO(text, newline="")))


def write_table(path: str | Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write dicts as CSV, gzip-compressed when ``path`` ends in ``.gz``; atomic.

    :func:`crowdnav_mif.io.write_csv`: columns are every key in order of first appearance;
    the gzip header carries no file name or time, so the same rows give the same bytes.
    Floats are written to 6 significant digits (0.1 mm on the floor's coordinates): the
    per-episode tables are the largest tracked results, and full float64 digits doubled them.
    """
    from crowdnav_mif.io import write_csv

    return Path(write_csv(path, [{k: _short(v) for k, v in r.items()} for r in rows]))


def _short(v: Any) -> Any:
    """A float at 6 significant digits (as written); other values unchanged."""
    if isinstance(v, float) and math.isfinite(v):
        return float(f"{v:.6g}")
    return v


def episodes_path(folder: str | Path, name: str = "episodes") -> Path:
    """``<folder>/<name>.csv.gz``, or the older ``<name>.csv`` when only that exists."""
    gz, plain = Path(folder) / f"{name}.csv.gz", Path(folder) / f"{name}.csv"
    return plain if plain.is_file() and not gz.is_file() else gz


def truthy(v: Any) -> bool:
    """A success/collision cell of a record or CSV row as bool (``"True"`` -> True)."""
    if isinstance(v, str):
        if v not in ("True", "False", "true", "false", "1", "0", ""):
            raise ValueError(f"not a boolean: {v!r}")
        return v in ("True", "true", "1")
    return bool(v)


def outcomes_by_row(records: Iterable[Mapping[str, Any]]
                    ) -> dict[int, dict[str, dict[tuple[str, int], bool]]]:
    """Success by density, row label and (training seed, episode seed).

    ``records`` are episode rows with ``policy``, ``density``, ``train_seed`` (empty or None
    for rows without one), ``seed`` and ``success``, as in ``episodes.csv.gz``.
    """
    out: dict[int, dict[str, dict[tuple[str, int], bool]]] = {}
    for r in records:
        ts = r.get("train_seed")
        key = ("" if ts in (None, "", "None") else str(int(float(ts))), int(r["seed"]))
        out.setdefault(int(r["density"]), {}).setdefault(str(r["policy"]), {})[key] = truthy(
            r["success"])
    return out


def paired_by_density(records: Iterable[Mapping[str, Any]], reference: str = REFERENCE,
                      n_boot: int = N_BOOTSTRAP, seed: int = 0,
                      densities: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """Every row against ``reference`` at each density that has it.

    Returns:
        One dict per (density, row) (:func:`agents.stats.paired_outcome` keys, with
        ``policy``, ``reference`` and ``density``); densities without the reference row
        are left out (:func:`missing_reference` names them).
    """
    rows = []
    for d, by_row in sorted(outcomes_by_row(records).items()):
        if (densities is not None and d not in densities) or reference not in by_row:
            continue
        rows += [{**r, "density": d} for r in paired_rows(by_row, reference, n_boot, seed)]
    return rows


def missing_reference(records: Iterable[Mapping[str, Any]], reference: str) -> list[int]:
    """Densities of ``records`` without a row ``reference``."""
    return [d for d, by_row in sorted(outcomes_by_row(records).items())
            if reference not in by_row]


def _p(p: float) -> str:
    if math.isnan(p):
        return "n/a"
    return f"{p:.4f}" if p >= 1e-4 else f"{p:.1e}" if p > 0 else "< 1e-300"  # underflow


def paired_markdown_rows(paired: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The human table: counts, exact McNemar p, difference in points [95% bootstrap]."""
    out = []
    for r in paired:
        same = r["policy"] == r["reference"]
        diff = "reference" if same else "n/a" if not r["pairs"] else (
            f"{100 * r['success_diff']:+.1f} [{100 * r['success_diff_low']:+.1f}, "
            f"{100 * r['success_diff_high']:+.1f}]")
        out.append({
            "policy": r["policy"], "density": f"x{r['density']}",
            "paired episodes": str(r["pairs"]),
            "success": f"{r['success']} vs {r['reference_success']}",
            "only this / only reference": "-" if same else
            f"{r['only_this']} / {r['only_reference']}",
            "McNemar p (exact)": "-" if same else _p(r["mcnemar_p"]),
            "success difference, points [95% paired bootstrap]": diff,
        })
    return out
