"""Forecast-swap ablation: does a trained policy read what its forecast says?

Behind ``crowdnav-mif forecast-swap``. Every saved forecast policy is evaluated on the same
held-out (test-split) episodes with the forecast in its observation coming from another
source than the one it was trained with:

- ``own``: its training predictor (the benchmark's row);
- ``held``: every pedestrian held at its current position (``agents.obs_wrappers.
  HeldForecast``): a forecast that says nothing about motion;
- a predictor name (``cv``, ``mif-wlstm``, ``oracle``, ...): that predictor's forecast, same
  layout (top-3 intentions x 8 points; the agent-side reductions apply unchanged).

If a policy's success does not move between ``held`` and ``oracle``, the policy ignores the
forecast's content, and no better predictor can help it; if it rises with ``oracle``, the
learner does use forecasts and their accuracy limits it. Each row is paired with the
policy's ``own`` row on the same episodes (McNemar's exact test on the discordant pairs).

Each finished cell (policy x source) is a CSV under ``OUT/cells``, reused when the command
runs again (interrupted work resumes); the tables are ``OUT/results.md`` and
``OUT/results.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.stats import mcnemar_p

from crowdnav_mif.predictors import gives_forecasts


def run_tag(path: Path) -> str:
    """``<run>/<file stem>`` of a saved model (``ppo_cv-d3-s0/best_model``)."""
    run = path.parent.parent if path.parent.name in ("best", "checkpoints") else path.parent
    return f"{run.name}/{path.stem}"


def cell_key(model: str | Path, source: str, density: int) -> str:
    """What a cell's episodes depend on, as a short digest.

    The model file's digest, the swapped setup's env config and observation options, and
    the forecast source resolved: a built-in or plug-in predictor by its forecast-cache key
    (config with defaults, version, weight digests), the env's own sources (held positions,
    the oracle) by name. A retrained model under the same run name, or a changed predictor
    default, gets a new cell instead of reusing stale episodes.
    """
    import json

    from crowdnav_mif.agents.benchmark import builtin_predictor_key

    from crowdnav_mif.io import file_digest, stable_hash
    from crowdnav_mif.predictors import predictor_entry

    setup = swapped_setup(model, source, density)
    obs = setup.env_config["observation"]
    name = str(obs.get("predictor", "none"))
    entry = predictor_entry(name)
    pred = name if entry.ground_truth or not entry.forecasts else builtin_predictor_key(
        name, json.dumps(obs.get("predictor_config", {}) or {}, sort_keys=True))
    return stable_hash({"model": file_digest(model), "source": source, "predictor": pred,
                        "env": json.loads(json.dumps(setup.env_config, default=str)),
                        "obs_options": json.loads(json.dumps(setup.obs_options,
                                                             default=str))})[:12]


def cell_path(out: Path, model: Path, source: str, density: int, episodes: int,
              seed_start: int) -> Path:
    """Where a finished cell is stored (named by run, source and episodes; :func:`cell_key`)."""
    tag = run_tag(model).replace("/", "__")
    key = cell_key(model, source, density)
    return out / "cells" / f"{tag}__{source}__d{density}__n{episodes}__s{seed_start}__{key}.csv"


def swapped_setup(model: str | Path, source: str, density: int) -> Any:
    """The saved policy's :class:`agents.rollout.PolicySetup` with ``source``'s forecast.

    Raises:
        ValueError: the policy has no forecast in its observation.
    """
    from crowdnav_mif.agents.rollout import load_policy

    setup = load_policy(model, {"density": density})
    obs = setup.env_config["observation"]
    if not gives_forecasts(obs.get("predictor", "none")):
        raise ValueError(f"{model}: trained without a forecast in its observation "
                         f"(observation.predictor 'none'): nothing to swap")
    if source == "held":
        setup.obs_options["held_forecast"] = True
    elif source != "own":  # the swapped-in predictor at its default config
        obs["predictor"] = source
        obs["predictor_config"] = {}
    return setup


def evaluate_cell(model: str, source: str, density: int, episodes: int, seed_start: int,
                  path: str) -> str:
    """Evaluate one policy with one forecast source and write its episodes (atomically)."""
    import torch
    from crowdnav_mif.agents.evaluate import episode_seeds
    from crowdnav_mif.agents.rollout import run_episodes

    from crowdnav_mif.io import write_csv

    torch.set_num_threads(1)
    setup = swapped_setup(model, source, density)
    env = setup.make_env()
    try:
        records = run_episodes(env, setup.policy, episode_seeds(episodes, seed_start))
    finally:
        env.close()
    rows = [{"model": run_tag(Path(model)), "source": source, "density": density,
             **r.as_row()} for r in records]
    write_csv(path, rows)
    return path


def _evaluate_job(job: tuple[str, str, int, int, int, str]) -> str:
    return evaluate_cell(*job)


def _read(path: Path) -> dict[int, dict[str, str]]:
    from crowdnav_mif.io import read_csv

    return {int(r["seed"]): r for r in read_csv(path)}


def _pct(k: int, n: int) -> str:
    from crowdnav_mif.agents.stats import wilson_interval

    return wilson_interval(k, n).fmt(percent=True)


def _row(tag: str, source: str, eps: dict[int, dict[str, str]],
         own: dict[int, dict[str, str]]) -> dict[str, Any]:
    n = len(eps)
    won = {s: r["success"] == "True" for s, r in eps.items()}
    common = sorted(set(eps) & set(own))
    only = sum(won[s] and own[s]["success"] != "True" for s in common)
    only_own = sum(not won[s] and own[s]["success"] == "True" for s in common)
    p = mcnemar_p(only, only_own)
    count = {k: sum(r[k] == "True" for r in eps.values())
             for k in ("success", "collision", "at_fault", "timeout")}
    return {
        "policy": tag, "forecast in obs": source, "episodes": n,
        "success % [95% CI]": _pct(count["success"], n),
        "at-fault %": f"{100 * count['at_fault'] / n:.1f}",
        "collision %": f"{100 * count['collision'] / n:.1f}",
        "timeout %": f"{100 * count['timeout'] / n:.1f}",
        "only this / only own": "-" if source == "own" else f"{only} / {only_own}",
        "McNemar p": "-" if source == "own" else (f"{p:.3f}" if p >= 0.001 else "< 0.001"),
    }


def summarize(cells: dict[tuple[str, str], Path], sources: list[str]) -> list[dict[str, Any]]:
    """One row per (policy, source), paired with the policy's ``own`` row."""
    rows = []
    for (tag, source), path in cells.items():
        own = _read(cells[(tag, "own")]) if (tag, "own") in cells else {}
        rows.append(_row(tag, source, _read(path), own))
    order = {s: i for i, s in enumerate(sources)}
    rows.sort(key=lambda r: (r["policy"], order.get(r["forecast in obs"], math.inf)))
    return rows


def pivot(rows: list[dict[str, Any]], sources: list[str]) -> list[dict[str, Any]]:
    """Success % per policy (rows) and forecast source (columns) from :func:`summarize`.

    A value differing from the policy's own row with McNemar p < 0.05 is marked ``*``.
    """
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        cell = r["success % [95% CI]"].split(" [")[0]
        if r["McNemar p"] not in ("-", "") and (r["McNemar p"] == "< 0.001"
                                                or float(r["McNemar p"]) < 0.05):
            cell += " *"
        out.setdefault(r["policy"], {"policy": r["policy"]})[r["forecast in obs"]] = cell
    return [{"policy": p, **{s: v.get(s, "") for s in sources}} for p, v in out.items()]


@dataclass
class SwapResult:
    """What :func:`run_swap` did: the rows, the Markdown text, cells reused and run."""

    rows: list[dict[str, Any]]
    text: str
    reused: int
    ran: int


def run_swap(models: Sequence[Path], sources: Sequence[str], out: Path, density: int = 3,
             episodes: int = 500, seed_start: int = 0, workers: int = 1,
             say: Callable[[str], None] | None = None) -> SwapResult:
    """Evaluate every policy with every forecast source; write ``OUT/results.{md,csv}``.

    ``own`` is always evaluated (added first when missing): every row is paired with it.
    Finished cells under ``OUT/cells`` are reused.

    Raises:
        FileNotFoundError: a model file does not exist.
        ValueError: a policy has no forecast in its observation.
    """
    from crowdnav_mif.io import atomic_write, markdown_table, write_csv

    missing = [str(m) for m in models if not Path(m).is_file()]
    if missing:
        raise FileNotFoundError(f"no such model file: {missing[0]}")
    sources = list(sources) if "own" in sources else ["own", *sources]
    cells = {(run_tag(m), s): cell_path(out, m, s, density, episodes, seed_start)
             for m in models for s in sources}
    jobs = [(str(m), s, density, episodes, seed_start, str(cells[(run_tag(m), s)]))
            for m in models for s in sources if not cells[(run_tag(m), s)].is_file()]
    say = say or (lambda line: None)
    say(f"{len(cells) - len(jobs)} cells reused, {len(jobs)} to run")
    _run_jobs(jobs, workers, say)
    rows = summarize(cells, sources)
    write_csv(out / "results.csv", rows)
    text = (f"Forecast swap at x{density}, {episodes} held-out episodes per cell "
            f"(seeds {seed_start}..{seed_start + episodes - 1}); "
            f"paired with each policy's own forecast.\n\n{markdown_table(rows)}\n\n"
            f"Success % by the forecast in the observation (* differs from the policy's own "
            f"forecast, McNemar p < 0.05):\n\n"
            f"{markdown_table(pivot(rows, sources))}\n")
    with atomic_write(out / "results.md", "w") as fh:
        fh.write(text)
    return SwapResult(rows, text, len(cells) - len(jobs), len(jobs))


def _run_jobs(jobs: list[tuple[str, str, int, int, int, str]], workers: int,
              say: Callable[[str], None]) -> None:
    if workers > 1 and len(jobs) > 1:
        from crowdnav_mif.pool import map_unordered

        for _, done in map_unordered(_evaluate_job, jobs, workers):
            say(f"finished {done}")
    else:
        for job in jobs:
            say(f"finished {_evaluate_job(job)}")
