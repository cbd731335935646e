"""The no-training demo: shipped PPO policies vs the baselines and mpc; a GIF of PPO + MIF-WLSTM.

``run_demo(out_dir)`` loads the policies shipped in ``agents/policies/`` (SB3 zips that carry
their configs), evaluates each with the baselines on the same few held-out episodes, writes
``demo_comparison.md`` and a GIF of PPO + MIF-WLSTM crossing the forum, and returns a dict.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.benchmark import (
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
    from agents.artifact import read_metadata
    from agents.config import density_of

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

    from agents.rollout import load_policy, record_episode

    torch.set_num_threads(1)  # batch-1 inference
    extra = {"density": int(density)} if density is not None else {}
    _, doc = record_episode(path, load_policy(model_path, extra), seed=seed)
    return {"gif": doc["out"], "frames": doc["frames"], "success": doc["info"]["success"],
            "collision": doc["info"]["collision"]}


def run_demo(
    out_dir: str | Path = "demo_out", episodes: int = 20, density: int = 3,
    baselines: Sequence[str] = ("stay", "straight", "orca"), workers: int = 2, gif: bool = True,
    policy_dir: str | Path = POLICY_DIR, planners: Sequence[str] = ("cv",),
) -> dict[str, Any]:
    """Compare the shipped policies and the baselines on the same held-out episodes.

    Args:
        out_dir: where ``demo_comparison.md`` and the GIF (``ppo_mif_wlstm.gif``, or of the
            next available setup: mif-ilm, cv, oracle, none) go.
        episodes: episodes per policy (episode seeds 0 ... episodes - 1, split "test").
        density: crowd density; shipped policies trained at other densities are skipped.
        baselines: baseline names to include.
        workers: processes for the evaluation.
        gif: also record the GIF (episode seed 0).
        policy_dir: folder of shipped policies.
        planners: predictors whose forecasts the ``mpc`` planner reads, one row each (online
            forecasts: no cache build).

    Returns:
        ``{"rows": pooled rows, "table": markdown, "gif": path or None, "policies": [...]}``.
    """
    from crowdnav_mif.io import markdown_table

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models = [m for m in shipped_policies(policy_dir)
              if model_cell(m, 1)["density"] == int(density)]
    cells = [baseline_cell(b, density, episodes) for b in baselines]
    online = {"observation": {"forecast_mode": "online"}}
    cells += [planner_cell(p, density, episodes, env=online) for p in planners]
    cells += [model_cell(m, episodes) for m in models]
    rows = pooled_rows(run_grid(cells, workers, progress=False))
    table = markdown_table(markdown_rows(rows))
    (out / "demo_comparison.md").write_text(
        f"Held-out pedestrians, density x{density}, {episodes} episodes per row "
        "(the same episodes for every row):\n\n" + table + "\n", encoding="utf-8")
    gif_info = None
    by_obs = {model_cell(m, 1)["observation"]: m for m in reversed(models)}
    pick = next((o for o in ("mif-wlstm", "mif-ilm", "cv", "oracle", "none") if o in by_obs),
                None)
    if gif and pick is not None:  # PPO + MIF-WLSTM when shipped, else the next forecast setup
        name = f"ppo_{pick.replace('-', '_')}.gif"
        gif_info = {**record_gif(by_obs[pick], out / name, seed=0), "observation": pick}
    return {"rows": rows, "table": table, "gif": gif_info, "policies": [str(m) for m in models]}
