"""The navigation benchmark: policies x observation modules x seeds x densities.

A *cell* is a plain JSON-able dict; :func:`run_cell` is a pure function of it (same cell,
same result), so :func:`run_grid` runs a grid on either engine of :mod:`crowdnav_mif.engine`
(the local process pool, or Ray: ``engine=Engine("ray")``) with the same results and the
same cache keys. Every cell of one grid uses the same episode seeds, density and split,
hence the same pedestrians, starts and goals; :func:`check_same_episodes` verifies it from
the records.

Cell keys::

    label        row name, e.g. "PPO + mif-wlstm"
    policy       "ppo" | a baseline name (agents.baselines.BASELINES, "mpc" included)
    model        path of the SB3 zip (ppo only)
    observation  predictor of the observation ("none" for baselines; the planner's
                 forecasts for "mpc")
    train_seed   the model's training seed (None for baselines)
    train_density  the density the model was trained at (None for baselines)
    density      crowd density of the evaluation episodes
    env_id, env  the evaluation environment (split "test": held-out pedestrians)
    obs_options  agent-side observation options of the model (agents.config.obs_options)
    episodes     {"start": first episode seed, "n": number of episodes}
    policy_kwargs  keyword arguments of a baseline
    record_trajectories  how many first episodes keep their trajectories
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.agents.config import (
    deep_update,
    env_density,
    heldout_env_config,
    obs_options,
    predictor_of,
)
from crowdnav_mif.agents.stats import summarize, summary_row

from crowdnav_mif.engine import Engine, GridError, TaskFailure, run_tasks


def baseline_cell(
    name: str, density: int, n_episodes: int, env_id: str = "CrowdNavForum-v0",
    env: Mapping[str, Any] | None = None, seed_start: int = 0, record_trajectories: int = 0,
    **policy_kwargs: Any,
) -> dict[str, Any]:
    """A cell for a non-learned baseline (observation module "none": it reads the scene)."""
    env_cfg = deep_update({"split": "test", "observation": {"predictor": "none"}}, env or {})
    env_cfg["density"] = int(density)
    return {
        "label": name, "policy": name, "model": None, "observation": "none",
        "train_seed": None, "train_density": None, "density": int(density),
        "env_id": env_id, "env": env_cfg,
        "episodes": {"start": int(seed_start), "n": int(n_episodes)},
        "policy_kwargs": dict(policy_kwargs), "record_trajectories": int(record_trajectories),
    }


#: the standard table (``crowdnav-mif benchmark --sweep``): replayed pedestrians at four
#: densities, the planner fed by every forecast, the baselines and the shipped policies at
#: every density; MIF-WLSTM at its default config. Chunks of 50 episodes keep a stopped
#: sweep's finished part, chunk by chunk across every row and density.
SWEEP: dict[str, Any] = {
    "densities": [1, 3, 6, 10],
    "episodes": {1: 500, 3: 500, 6: 1000, 10: 1000},
    "planners": ["none", "cv", "lm", "lstm", "mif-ilm", "mif-wlstm", "oracle"],
    "baselines": ["stay", "straight", "orca"],
    "chunk": 50,
    "out": "results/benchmark/sweep",
}

#: env observation overrides of planner cells: 10 pedestrian slots (the default forecast
#: spec, 4 s x 8 points x top 3, is kept so the cells share the forecast caches of PPO runs)
PLANNER_OBSERVATION: dict[str, Any] = {"k_nearest": 10}


def planner_cell(
    predictor: str, density: int, n_episodes: int, env_id: str = "CrowdNavForum-v0",
    env: Mapping[str, Any] | None = None, seed_start: int = 0, record_trajectories: int = 0,
    policy: str = "mpc", **policy_kwargs: Any,
) -> dict[str, Any]:
    """A cell for a forecast-driven planner (``mpc``) fed by ``predictor``'s forecasts.

    The predictor is the env's ``observation.predictor`` ("none": pedestrians held at their
    current positions); the planner reads it from the observation.
    """
    if policy == "mpc":  # resolved parameters: part of the cell's key
        from crowdnav_mif.agents.planner import MPCPlanner

        policy_kwargs = {**MPCPlanner.default_config(), **policy_kwargs}
    obs = {**PLANNER_OBSERVATION, "predictor": str(predictor)}
    env_cfg = deep_update({"split": "test", "observation": obs}, env or {})
    env_cfg["density"] = int(density)
    return {
        "label": f"{policy} + {predictor}", "policy": policy, "model": None,
        "observation": str(predictor), "train_seed": None, "train_density": None,
        "density": int(density), "env_id": env_id, "env": env_cfg,
        "episodes": {"start": int(seed_start), "n": int(n_episodes)},
        "policy_kwargs": dict(policy_kwargs), "record_trajectories": int(record_trajectories),
    }


def model_label(cfg: Mapping[str, Any], observation: str, timesteps: int | None = None) -> str:
    """The table label of a PPO model: ``PPO + <predictor>`` and its variants.

    ``PPO residual + ...`` for a residual-on-planner policy; ``..., oracle reward`` when the
    reward reads the oracle but the observation does not (the reward control); ``..., no
    prediction reward`` for a forecast setup whose config sets the prediction-aware term to 0
    (the reward ablation; configs without a ``rewards`` entry keep the plain label);
    ``PPO + held`` for a policy trained on held forecasts (``held_forecast``: the forecast
    layout without its information); ``BC + PPO ...`` for a policy warm-started by cloning
    the planner (a non-empty ``bc`` entry, :mod:`agents.bc`), ``BC only ...`` for its step-0
    model (``timesteps`` 0: the clone before PPO); ``..., privileged critic`` for a policy
    trained with a critic that read the true future (``privileged_critic``; the actor acts
    on the observation alone); ``..., truth teacher`` for a clone of the planner that read
    the true future (``bc.expert`` "truth").
    """
    from crowdnav_mif.predictors import predictor_entry

    entry = predictor_entry(observation)  # "none": no forecast; "oracle": the ground truth
    head = "PPO residual" if cfg.get("residual") else "PPO"
    if cfg.get("bc"):
        head = "BC only" + head[3:] if timesteps == 0 else f"BC + {head}"
    if cfg.get("held_forecast", False) and entry.forecasts:
        observation = "held"
    rewards = cfg.get("env", {}).get("rewards", {})
    source = rewards.get("prediction_source", "observation")
    tail = ", oracle reward" if source == "oracle" and not entry.ground_truth else ""
    if entry.forecasts and "prediction_intrusion" in rewards \
            and float(rewards["prediction_intrusion"]) == 0.0:
        tail = ", no prediction reward"  # the reward ablation: the term set to 0 explicitly
    if cfg.get("bc") and cfg["bc"].get("expert", _bc_default("expert")) == "truth":
        tail += ", truth teacher"
    if cfg.get("privileged_critic") is not None and (timesteps is None or timesteps > 0):
        tail += ", privileged critic"  # (a step-0 clone has had no update from that critic)
    return f"{head} + {observation}{tail}"


def _bc_default(key: str) -> Any:
    """A default of the ``bc`` entry (:data:`agents.bc.BC_DEFAULTS`)."""
    from crowdnav_mif.agents.bc import BC_DEFAULTS

    return BC_DEFAULTS[key]


def model_cell(
    model: str | Path, n_episodes: int, density: int | None = None, seed_start: int = 0,
    env: Mapping[str, Any] | None = None, record_trajectories: int = 0,
) -> dict[str, Any]:
    """A cell for a saved PPO model; its env comes from the model's own metadata.

    Args:
        model: the SB3 zip.
        n_episodes: number of episodes.
        density: evaluation density (default: the training density).
        seed_start: first episode seed.
        env: extra env overrides laid over the model's held-out env config.
        record_trajectories: keep trajectories of this many first episodes.
    """
    from crowdnav_mif.agents.artifact import read_metadata

    meta = read_metadata(model)
    cfg = meta["config"]
    trained_at = env_density(cfg["env"])
    extra = dict(env or {})
    if density is not None:
        extra["density"] = int(density)
    env_cfg = heldout_env_config(cfg, **extra)
    obs = predictor_of({"env": env_cfg})
    return {
        "label": model_label(cfg, obs, meta.get("timesteps")), "policy": "ppo",
        "model": str(model), "observation": obs,
        "train_seed": int(cfg["seed"]), "train_density": trained_at,
        "density": env_density(env_cfg),
        "env_id": cfg["env_id"], "env": env_cfg,
        "obs_options": obs_options(cfg),
        "episodes": {"start": int(seed_start), "n": int(n_episodes)},
        "policy_kwargs": {}, "record_trajectories": int(record_trajectories),
    }


def cell_setup(cell: Mapping[str, Any]) -> Any:
    """The cell's policy and env as an :class:`agents.rollout.PolicySetup`."""
    from crowdnav_mif.agents.rollout import (
        PolicySetup,
        load_policy,
        policy_setup,
        require_training_data,
    )

    if cell["policy"] == "ppo":
        loaded = load_policy(cell["model"], name=cell["label"], check_data=False)
        require_training_data(cell["model"], loaded.meta, cell["env"])
        return PolicySetup(loaded.policy, cell["env_id"], dict(cell["env"]),
                           dict(cell.get("obs_options", {})), loaded.meta)
    return policy_setup(cell["policy"], cell["env"], cell["env_id"],
                        **cell.get("policy_kwargs", {}))


def run_cell(cell: Mapping[str, Any]) -> dict[str, Any]:
    """Evaluate one cell; a pure function of ``cell`` (JSON-able in, JSON-able out).

    Returns:
        ``{"cell", "data" (the crowd: data_source, resolved data_dir, data_digest),
        "summary" (flat rates/means with CI bounds), "records" (per episode, each with the
        same data fields), "trajectories" (robot and pedestrian positions of the first
        episodes), "why" (collision and near-miss events, :mod:`agents.why`; None for an
        env the probe cannot read), "wall_s"}``.
    """
    import torch
    from crowdnav_mif.agents.evaluate import episode_seeds
    from crowdnav_mif.agents.rollout import crowd_provenance, run_episodes
    from crowdnav_mif.agents.why import WhyProbe, probe_supported

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    setup = cell_setup(cell)
    env = setup.make_env()
    if probe_supported(env):
        env = WhyProbe(env)
    try:
        eps = cell["episodes"]
        recs = run_episodes(env, setup.policy, episode_seeds(eps["n"], eps["start"]),
                            record_trajectories=int(cell.get("record_trajectories", 0)))
        data = crowd_provenance(env)
    finally:
        env.close()
    rows = [r.as_row() for r in recs]
    trajs = [
        {"seed": r.seed, "robot": r.trajectory.tolist(), "goal": [r.goal_x, r.goal_y],
         "pedestrians": [p.tolist() for p in r.pedestrians or []]}
        for r in recs if r.trajectory is not None
    ]
    why = env.events if isinstance(env, WhyProbe) else None
    return {"cell": dict(cell), "data": data, "summary": summary_row(summarize(rows)),
            "records": rows, "trajectories": trajs, "why": why,
            "wall_s": time.perf_counter() - t0}


def cell_predictor(cell: Mapping[str, Any]) -> str:
    """The predictor name of a cell's observation (``"none"`` when unset)."""
    from crowdnav_mif.agents.config import predictor_of

    return predictor_of({"env": cell.get("env", {})})


def cell_key(cell: Mapping[str, Any]) -> str:
    """A cell's cache key: the cell, its model file's digest and its predictor's identity.

    The identity of a plug-in predictor (distribution version and source digest) makes an
    edited plug-in miss the cache instead of reusing a stale cell; a built-in predictor's
    resolved forecast-cache key (its config with every default filled in, its version and
    its weights' digests, :func:`builtin_predictor_key`) does the same for a changed
    default or retrained weights. The env's own sources (``none``, ``oracle``) have none.
    """
    from crowdnav_mif.io import file_digest, stable_hash
    from crowdnav_mif.predictors.base import name_identity, predictor_entry

    digest = file_digest(cell["model"]) if cell.get("model") else None
    name = cell_predictor(cell)
    ident = name_identity(name)
    if ident is None and predictor_entry(name).origin == "builtin":
        obs = cell.get("env", {}).get("observation", {})
        ident = builtin_predictor_key(name, json.dumps(obs.get("predictor_config") or {},
                                                       sort_keys=True))
    if ident is None:
        return stable_hash(dict(cell), digest)[:24]
    return stable_hash(dict(cell), digest, ident)[:24]


@functools.lru_cache(maxsize=64)
def builtin_predictor_key(name: str, config_json: str) -> str:
    """The forecast-cache key digest of a built-in predictor at a config (JSON of overrides).

    The model trained for a cell's policy may carry its own predictor config; this resolves
    the one the env would build (``make_predictor(name, **config)``).
    """
    from crowdnav_mif.io import stable_hash
    from crowdnav_mif.predictors import make_predictor
    from crowdnav_mif.predictors.base import predictor_cache_key

    return stable_hash(predictor_cache_key(make_predictor(name, **json.loads(config_json))))


def portable_cell(cell: Mapping[str, Any]) -> dict[str, Any]:
    """The cell with its predictor named so a worker process resolves it the same way.

    A name registered only in this process (:func:`crowdnav_mif.predictors.register_predictor`)
    becomes its class's ``module:Class`` (:func:`crowdnav_mif.predictors.portable_name`);
    other names are kept. The label is unchanged.

    Raises:
        KeyError: an unknown predictor. PredictorError: a class no worker can import.
    """
    from crowdnav_mif.predictors import portable_name, predictor_class, predictor_entry

    name = cell_predictor(cell)
    entry = predictor_entry(name)
    if entry.has_class:
        predictor_class(name)  # importable here, before any worker starts
    ported = portable_name(name)
    if ported == name:
        return dict(cell)
    env = deep_update(dict(cell["env"]), {"observation": {"predictor": ported}})
    return {**cell, "env": env}


def _load_cached(cache: Path | None, cell: Mapping[str, Any]) -> dict[str, Any] | None:
    if cache is None:
        return None
    path = cache / f"{cell_key(cell)}.json"
    return json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None


def _store(cache: Path | None, res: Mapping[str, Any]) -> None:
    """Write a finished cell atomically (temp file + ``os.replace``)."""
    if cache is None:
        return
    from crowdnav_mif.io import atomic_write

    with atomic_write(cache / f"{cell_key(res['cell'])}.json", "w") as fh:  # names it if full
        fh.write(json.dumps(res, default=str))


def run_cell_task(task: Mapping[str, Any]) -> dict[str, Any]:
    """:func:`run_cell` on a worker, after checking the model file is the driver's.

    ``task`` is ``{"cell", "model_digest", "predictor_identity"}``: the model travels as a
    path (relative paths resolve in the driver's working directory, see
    :mod:`crowdnav_mif.engine`) and a worker whose copy of the model, or of a plug-in
    predictor, differs from the one the cell's key was made from refuses the cell.
    """
    from crowdnav_mif.io import file_digest
    from crowdnav_mif.predictors.base import name_identity

    cell = task["cell"]
    if task.get("model_digest") and file_digest(cell["model"]) != task["model_digest"]:
        raise ValueError(f"model {cell['model']} on this worker differs from the driver's")
    mine = name_identity(cell_predictor(cell))
    if mine != task.get("predictor_identity"):
        raise ValueError(f"predictor '{cell_predictor(cell)}' on this worker ({mine}) differs "
                         f"from the driver's ({task.get('predictor_identity')})")
    return run_cell(cell)


def check_distinct_models(cells: Sequence[Mapping[str, Any]]) -> None:
    """Raise ``ValueError`` naming both files if two models would pool into one table row.

    Rows pool the cells of one label and density across training seeds; two different model
    files with the same label, training seed and training density (say a setup's run and an
    ablation run of the same config) would be counted as one seed, silently.
    """
    owners: dict[tuple[Any, ...], str] = {}
    for c in cells:
        if not c.get("model"):
            continue
        key = (c["label"], c.get("train_seed"), c.get("train_density"), c["density"])
        first = owners.setdefault(key, str(c["model"]))
        if first != str(c["model"]):
            raise ValueError(
                f"models {first} and {c['model']} would share the row '{c['label']}' (training "
                f"seed {key[1]}, trained at x{key[2]}, density x{key[3]}); benchmark them "
                "separately (--out) or train one under another setup")


def run_grid(
    cells: Sequence[Mapping[str, Any]], workers: int | None = None, progress: bool = True,
    cache: str | Path | None = None, engine: Engine | None = None,
) -> list[dict[str, Any]]:
    """Run cells on an engine (default: a local pool of ``workers`` processes).

    With ``cache`` (a directory) the grid is resumable: each cell is written there as
    ``<cell_key>.json`` the moment it arrives (the same keys whatever the engine), and cells
    found there are not run again (a cell is a pure function of its dict, so an identical
    dict means an identical result).

    Returns the results in the order of ``cells``.

    Raises:
        GridError: some cells raised; every other cell finished and was written, and
            ``<cache>/failed.json`` holds each failed cell with its error and traceback.
    """
    engine = (engine or Engine()).check()  # Ray missing: one line, before any cell runs
    cells = [portable_cell(c) for c in cells]  # unknown predictors: before any cell runs
    check_distinct_models(cells)
    cache_dir = Path(cache) if cache is not None else None
    if cache_dir is not None:
        cache_dir.mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any] | None] = [_load_cached(cache_dir, c) for c in cells]
    todo = [i for i, r in enumerate(results) if r is None]
    bar = _bar(len(cells), progress)
    bar.update(len(cells) - len(todo))
    try:
        failures = _run_todo(cells, todo, results, workers, engine, cache_dir, bar)
    finally:
        bar.close()
    _report_failures(failures, len(todo), cache_dir)
    return [r for r in results if r is not None]


def _run_todo(cells: Sequence[Mapping[str, Any]], todo: list[int], results: list[Any],
              workers: int | None, engine: Engine, cache_dir: Path | None,
              bar: Any) -> list[TaskFailure]:
    """Run the missing cells, storing each as it arrives; returns the failures."""
    from crowdnav_mif.io import file_digest
    from crowdnav_mif.predictors.base import name_identity

    tasks = [{"cell": dict(cells[i]),
              "model_digest": file_digest(cells[i]["model"]) if cells[i].get("model") else None,
              "predictor_identity": name_identity(cell_predictor(cells[i]))}
             for i in todo]
    failures = []
    # Ctrl-C / SIGTERM: outstanding cells cancelled, workers ended, KeyboardInterrupt
    with contextlib.closing(run_tasks(run_cell_task, tasks, workers, engine)) as stream:
        for k, res in stream:
            if isinstance(res, TaskFailure):
                failures.append(dataclasses.replace(res, item=tasks[k]["cell"]))
                continue
            results[todo[k]] = res
            _store(cache_dir, res)
            bar.update(1)
    return failures


def _report_failures(failures: list[TaskFailure], ran: int, cache_dir: Path | None) -> None:
    """Raise GridError for failed cells (written to ``failed.json``); clear a stale one."""
    path = cache_dir / "failed.json" if cache_dir is not None else None
    if not failures:
        if path is not None:
            path.unlink(missing_ok=True)
        return
    where = ""
    if path is not None:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps([{"cell": f.item, "error": f.error, "host": f.host,
                                    "traceback": f.traceback} for f in failures],
                                  indent=2, default=str), encoding="utf-8")
        os.replace(tmp, path)
        where = f" (details: {path})"
    raise GridError(failures, ran, describe=_describe_cell, where=where)


def _describe_cell(cell: Mapping[str, Any]) -> str:
    return (f"{cell['label']} x{cell['density']} episodes {cell['episodes']['start']}+"
            f"{cell['episodes']['n']} key {cell_key(cell)[:12]}")


def _bar(n: int, on: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=n, desc="benchmark cells", disable=not on)


def split_cell(cell: Mapping[str, Any], chunk: int) -> list[dict[str, Any]]:
    """A cell as consecutive cells of at most ``chunk`` episodes (pooled again by label).

    With a resumable grid a slow cell then keeps its finished part; only the first chunk
    records trajectories.
    """
    eps = cell["episodes"]
    out = []
    for start in range(int(eps["start"]), int(eps["start"]) + int(eps["n"]), int(chunk)):
        n = min(int(chunk), int(eps["start"]) + int(eps["n"]) - start)
        out.append({**cell, "episodes": {"start": start, "n": n},
                    "record_trajectories": cell.get("record_trajectories", 0)
                    if start == eps["start"] else 0})
    return out


def check_same_episodes(results: Iterable[Mapping[str, Any]]) -> bool:
    """Whether every row of a density saw identical episode seeds, starts and goals.

    A row is a (label, density) pair; the cells of one row (episode chunks, training seeds)
    are pooled first, so a row split into chunks compares as a whole.
    """
    rows: dict[tuple[str, int], dict[int, tuple[Any, ...]]] = {}
    for res in results:
        eps = rows.setdefault((res["cell"]["label"], int(res["cell"]["density"])), {})
        for r in res["records"]:
            ep = (round(r["start_x"], 6), round(r["start_y"], 6), round(r["goal_x"], 6),
                  round(r["goal_y"], 6))
            if eps.setdefault(int(r["seed"]), ep) != ep:
                return False
    ref: dict[int, dict[int, tuple[Any, ...]]] = {}
    for (_, density), eps in rows.items():
        if ref.setdefault(density, eps) != eps:
            return False
    return True


def pooled_rows(results: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per (label, density): episodes of all training seeds pooled, with CIs."""
    groups: dict[tuple[str, int], list[Mapping[str, Any]]] = {}
    for res in results:
        groups.setdefault((res["cell"]["label"], int(res["cell"]["density"])), []).append(res)
    rows = []
    for (label, density), members in groups.items():
        recs = [r for m in members for r in m["records"]]
        seeds = sorted({m["cell"]["train_seed"] for m in members} - {None})
        trained = sorted({m["cell"].get("train_density") for m in members} - {None})
        by_seed: dict[int, list[Mapping[str, Any]]] = {}
        for m in members:  # a cell split into episode chunks counts once per training seed
            by_seed.setdefault(m["cell"]["train_seed"] or 0, []).extend(m["records"])
        per_seed = [round(100 * sum(bool(r["success"]) for r in v) / max(len(v), 1), 1)
                    for _, v in sorted(by_seed.items())]
        rows.append({"policy": label, "observation": members[0]["cell"]["observation"],
                     "density": density, "train_seeds": seeds, "train_densities": trained,
                     "success_by_seed": per_seed,
                     **summary_row(summarize(recs)), **reason_counts(recs)})
    return sorted(rows, key=lambda r: (r["density"], _order(r["policy"])))


def reason_counts(records: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """Collisions by the attribution rule's reason (envs.attribution), ``collisions_<reason>``.

    Records without a verdict (from before attribution existed) count under ``unjudged``.
    """
    from crowdnav_mif.envs.attribution import REASONS

    out = {f"collisions_{r}": 0 for r in (*REASONS, "unjudged")}
    for r in records:
        if r.get("collision"):
            reason = r.get("fault_reason") or "unjudged"
            out[f"collisions_{reason}"] = out.get(f"collisions_{reason}", 0) + 1
    return out


def _order(label: str) -> tuple[int, str]:
    preds = ["none", "cv", "lm", "lstm", "mif-ilm", "mif-wlstm", "oracle"]
    known = ["stay", "straight", "orca", *(f"mpc + {p}" for p in preds),
             *(f"PPO + {p}" for p in preds), *(f"BC + PPO + {p}" for p in preds)]
    return (known.index(label) if label in known else len(known), label)


def markdown_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The human table of pooled rows (:func:`agents.report.markdown_rows`)."""
    from crowdnav_mif.agents.report import markdown_rows as rows_md

    return rows_md(rows)


def write_outputs(results: Sequence[Mapping[str, Any]], out_dir: str | Path,
                  reference: str | None = None) -> dict[str, Path]:
    """Write the tables and plots of a run (:func:`agents.report.write_outputs`)."""
    from crowdnav_mif.agents.paired import REFERENCE
    from crowdnav_mif.agents.report import write_outputs as write

    return write(results, out_dir, REFERENCE if reference is None else reference)
