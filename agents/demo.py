"""The no-training demo: shipped PPO policies vs the baselines and mpc, and one GIF.

``run_demo(out_dir)`` loads the policies shipped in ``agents/policies/`` (SB3 zips that carry
their configs), evaluates each at the density it was trained for with the baselines and the
``mpc`` planner on the same few held-out episodes, writes ``demo_comparison.md`` and a GIF of
one of those episodes chosen by a stated rule (:func:`success_gif`: by default the shipped
``PPO + mif-wlstm`` policy on the first seed on which it reaches the goal), and returns a dict.
Every row reads online forecasts (no day cache is built).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.benchmark import (
    baseline_cell,
    markdown_rows,
    model_cell,
    planner_cell,
    pooled_rows,
    run_grid,
)

POLICY_DIR = Path(__file__).resolve().parent / "policies"


def shipped_policies(policy_dir: str | Path = POLICY_DIR) -> list[Path]:
    """The shipped policy zips (those carrying crowdnav-mif metadata).

    Sorted densest first (x3, the headline setting), then by name.
    """
    from crowdnav_mif.agents.artifact import read_metadata
    from crowdnav_mif.agents.config import density_of

    found = []
    for p in Path(policy_dir).glob("*.zip"):
        try:
            found.append((-density_of(read_metadata(p)["config"]), p.name, p))
        except ValueError:
            continue
    return [p for *_, p in sorted(found)]


def record_gif(model_path: str | Path, path: str | Path, seed: int = 0,
               density: int | None = None) -> dict[str, Any]:
    """Roll out a saved model on one held-out episode (seed ``seed``) and write a GIF.

    Returns:
        ``{"gif": path, "frames": n, "success": bool, "collision": bool}``.
    """
    import torch
    from crowdnav_mif.agents.rollout import load_policy, record_episode

    torch.set_num_threads(1)  # batch-1 inference
    extra = {"density": int(density)} if density is not None else {}
    _, doc = record_episode(path, load_policy(model_path, extra), seed=seed)
    return {"gif": doc["out"], "frames": doc["frames"], "success": doc["info"]["success"],
            "collision": doc["info"]["collision"]}


#: which row the GIF shows, first present wins: the shipped PPO + MIF-WLSTM policy, its
#: residual-on-planner variant, the planner, then the other shipped PPO policies
SHOW_ORDER: tuple[str, ...] = ("PPO + mif-wlstm", "PPO residual + mif-wlstm", "mpc + cv",
                               "PPO + cv", "PPO + oracle", "PPO + none")


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label.lower()).replace("___", "_")


def success_gif(results: Sequence[Mapping[str, Any]], out_dir: str | Path,
                label: str | None = None) -> dict[str, Any] | None:
    """A GIF of one episode of the table, chosen by a stated rule.

    Rule: the row ``label`` (default: the first of :data:`SHOW_ORDER` in the table, else its
    first row) on the first episode seed, in seed order, on which it reaches the goal; when
    it succeeds on none, its first seed, and the rule says so. The episode is re-run through
    the same cell (:func:`agents.benchmark.cell_setup`), so the GIF is the table's episode.

    Returns:
        ``{"gif", "frames", "policy", "seed", "success", "collision", "rule"}``, or None
        without results.
    """
    from crowdnav_mif.agents.benchmark import cell_setup
    from crowdnav_mif.agents.rollout import record_episode

    labels = [r["cell"]["label"] for r in results]
    if not labels:
        return None
    if label is None:
        label = next((x for x in SHOW_ORDER if x in labels), labels[0])
    mine = [r for r in results if r["cell"]["label"] == label]
    recs = sorted((rec for r in mine for rec in r["records"]), key=lambda rec: rec["seed"])
    wins = [rec["seed"] for rec in recs if rec["success"]]
    seeds = [rec["seed"] for rec in recs]
    span = f"test seeds {seeds[0]}-{seeds[-1]}" if len(seeds) > 1 else f"test seed {seeds[0]}"
    if wins:
        seed = wins[0]
        rule = (f"{label}, episode seed {seed}: the first of {span} on which it reaches the "
                f"goal (it does on {len(wins)} of {len(seeds)})")
    else:
        seed = seeds[0]
        rule = f"{label}, episode seed {seed}: it reaches the goal on none of {span}"
    rec, doc = record_episode(Path(out_dir) / f"{_slug(label)}.gif", cell_setup(mine[0]["cell"]),
                              seed=seed)
    table_rec = next(r for r in recs if r["seed"] == seed)
    if bool(table_rec["success"]) != rec.success or table_rec["steps"] != rec.steps:
        raise RuntimeError(f"the GIF's episode differs from the table's ({label}, seed {seed})")
    return {"gif": doc["out"], "frames": doc["frames"], "policy": label, "seed": int(seed),
            "success": rec.success, "collision": rec.collision, "rule": rule}


def run_demo(
    out_dir: str | Path = "demo_out", episodes: int = 20, density: int = 3,
    baselines: Sequence[str] = ("stay", "straight", "orca"), workers: int = 2, gif: bool = True,
    policy_dir: str | Path | None = POLICY_DIR, planners: Sequence[str] = ("cv",),
    show: str | None = None,
) -> dict[str, Any]:
    """Compare the shipped policies and the baselines on the same held-out episodes.

    Args:
        out_dir: where ``demo_comparison.md`` and the GIF go.
        episodes: episodes per policy (episode seeds 0 ... episodes - 1, split "test").
        density: crowd density; shipped policies trained at other densities are skipped
            (each is evaluated at the density it was trained for).
        baselines: baseline names to include.
        workers: processes for the evaluation.
        gif: also record the GIF (:func:`success_gif`: a successful episode of the table,
            chosen by the rule it returns).
        policy_dir: folder of shipped policies (None: none). Policies trained on the
            Edinburgh days are skipped, with a note, when no data directory is configured.
        planners: predictors whose forecasts the ``mpc`` planner reads, one row each.
        show: the row the GIF shows (default: see :func:`success_gif`).

    Returns:
        ``{"rows": pooled rows, "table": markdown, "gif": dict or None, "policies": [...],
        "notes": [...]}``.
    """
    from crowdnav_mif.agents.rollout import require_training_data

    from crowdnav_mif.io import markdown_table
    from crowdnav_mif.paths import DataNotFoundError

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    models = []
    for m in shipped_policies(policy_dir) if policy_dir is not None else []:
        c = model_cell(m, 1)
        if c["density"] != int(density):
            continue
        try:
            from crowdnav_mif.agents.artifact import read_metadata

            require_training_data(m, read_metadata(m), c["env"])
        except DataNotFoundError:
            notes.append(f"skipped {m.name}: trained on the Edinburgh days, and no data "
                         "directory is configured")
            continue
        models.append(m)
    cells = [baseline_cell(b, density, episodes) for b in baselines]
    online = {"observation": {"forecast_mode": "online"}}
    cells += [planner_cell(p, density, episodes, env=online) for p in planners]
    # online forecasts for the models too: a fresh machine has no day caches, and the demo
    # must not build the MIF-WLSTM ones (an hour) for a few episodes
    cells += [model_cell(m, episodes, env=online) for m in models]
    results = run_grid(cells, workers, progress=False)
    rows = pooled_rows(results)
    table = markdown_table(markdown_rows(rows))
    gif_info = success_gif(results, out, show) if gif else None
    shown = f"\n\nGIF: {gif_info['rule']}.\n" if gif_info else "\n"
    (out / "demo_comparison.md").write_text(
        f"Held-out pedestrians, density x{density}, {episodes} episodes per row "
        "(the same episodes for every row):\n\n" + table + shown, encoding="utf-8")
    return {"rows": rows, "table": table, "gif": gif_info, "policies": [str(m) for m in models],
            "notes": notes}
