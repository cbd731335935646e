"""Run a policy on fixed episode seeds and collect one record per episode.

A policy is anything with ``reset(env)`` and ``act(obs, env) -> action``: an SB3 model
(:class:`SB3Policy`) or a non-learned planner from :mod:`agents.baselines`. Episode ``i``
is ``env.reset(seed=seeds[i])``, so every policy evaluated on the same seeds, density and
split faces exactly the same pedestrians, start and goal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from agents.config import heldout_env_config, obs_options

#: info keys copied from the episode's last step (contract of the env).
END_KEYS: tuple[str, ...] = (
    "success", "collision", "timeout", "time_to_goal", "path_length", "min_distance",
    "intrusion_ratio", "mean_jerk",
)
#: attribution inputs at a collision (envs.attribution), copied beside the verdict.
FAULT_KEYS: tuple[str, ...] = (
    "contact_robot_speed", "contact_ped_age", "contact_robot_approach",
    "contact_ped_approach", "contact_closing_speed", "contact_rel_vx", "contact_rel_vy",
)


class Policy(Protocol):
    """What the evaluator runs."""

    name: str

    def reset(self, env: gym.Env) -> None:
        """Called after each ``env.reset``."""

    def act(self, obs: Any, env: gym.Env) -> np.ndarray:
        """The action for observation ``obs`` (``env`` for planners that read the scene)."""


class SB3Policy:
    """A trained SB3 model, acting deterministically (the mean action)."""

    def __init__(self, model: Any, name: str = "ppo", deterministic: bool = True) -> None:
        self.model = model
        self.name = name
        self.deterministic = deterministic

    def reset(self, env: gym.Env) -> None:
        """Stateless: nothing to reset."""

    def act(self, obs: Any, env: gym.Env) -> np.ndarray:
        """``model.predict(obs)``."""
        action, _ = self.model.predict(obs, deterministic=self.deterministic)
        return np.asarray(action)


@dataclass
class EpisodeRecord:
    """One evaluated episode (units: s, m).

    Attributes:
        seed: the episode seed passed to ``reset``.
        success, collision, timeout: how it ended.
        time_to_goal: [s], NaN unless success.
        path_length: [m] robot path.
        min_distance: [m] smallest robot-pedestrian gap (centre distance minus radii,
            as the env reports it).
        intrusion_ratio: share of steps inside the discomfort distance.
        mean_jerk: as the env reports it.
        steps: env steps taken.
        reward_sum: undiscounted return (the stats module calls it "return").
        start_x, start_y, goal_x, goal_y: [m] robot start and goal (NaN without a scene),
            so a benchmark can check that every cell saw the same episodes.
        at_fault, fault_reason, contact_*: who caused a collision and the rule's inputs
            (envs.attribution; False, "" and NaN without a collision or when the env
            does not report them).
        trajectory: robot positions (steps + 1, 2) [m] when recorded, else None.
        pedestrians: pedestrian positions per step, a list of (n_t, 2) arrays [m], when
            recorded, else None.
    """

    seed: int
    success: bool
    collision: bool
    timeout: bool
    time_to_goal: float
    path_length: float
    min_distance: float
    intrusion_ratio: float
    mean_jerk: float
    steps: int
    reward_sum: float
    start_x: float = math.nan
    start_y: float = math.nan
    goal_x: float = math.nan
    goal_y: float = math.nan
    at_fault: bool = False
    fault_reason: str = ""
    contact_robot_speed: float = math.nan
    contact_ped_age: float = math.nan
    contact_robot_approach: float = math.nan
    contact_ped_approach: float = math.nan
    contact_closing_speed: float = math.nan
    contact_rel_vx: float = math.nan
    contact_rel_vy: float = math.nan
    trajectory: np.ndarray | None = field(default=None, repr=False)
    pedestrians: list[np.ndarray] | None = field(default=None, repr=False)

    def as_row(self) -> dict[str, Any]:
        """A flat dict without the trajectory; ``return`` for ``reward_sum``."""
        d = asdict(self)
        d.pop("trajectory")
        d.pop("pedestrians")
        d["return"] = d.pop("reward_sum")
        return d


def _scene(env: gym.Env) -> Any | None:
    scene = getattr(env.unwrapped, "scene", None)
    return scene() if callable(scene) else None


def _snapshot(env: gym.Env) -> tuple[np.ndarray, np.ndarray] | None:
    s = _scene(env)
    if s is None:
        return None
    return (np.asarray(s.robot_pos, dtype=float).copy(),
            np.asarray(s.ped_pos, dtype=float).reshape(-1, 2).copy())


def run_episode(
    env: gym.Env, policy: Policy, seed: int, record_trajectory: bool = False,
    max_steps: int = 100_000,
) -> EpisodeRecord:
    """Roll out one episode from ``env.reset(seed=seed)`` until it terminates or truncates."""
    obs, info = env.reset(seed=int(seed))
    policy.reset(env)
    first = _scene(env)
    start = np.asarray(first.robot_pos, float) if first is not None else np.full(2, math.nan)
    goal = np.asarray(first.goal, float) if first is not None else np.full(2, math.nan)
    snaps = [_snapshot(env)] if record_trajectory else None
    total, steps = 0.0, 0
    for _ in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, env))
        total += float(reward)
        steps += 1
        if snaps is not None:
            snaps.append(_snapshot(env))
        if terminated or truncated:
            break
    else:
        raise RuntimeError(f"episode seed {seed} did not end within {max_steps} steps")
    vals = {k: info.get(k, math.nan) for k in END_KEYS}
    have = bool(snaps) and snaps[0] is not None
    return EpisodeRecord(
        seed=int(seed), success=bool(vals["success"] is True or vals["success"] == 1),
        collision=bool(vals["collision"] is True or vals["collision"] == 1),
        timeout=bool(vals["timeout"] is True or vals["timeout"] == 1),
        **{k: float(vals[k]) for k in END_KEYS[3:]},
        steps=steps, reward_sum=total, start_x=float(start[0]), start_y=float(start[1]),
        goal_x=float(goal[0]), goal_y=float(goal[1]), **_fault_fields(info),
        trajectory=np.stack([r for r, _ in snaps]) if have else None,
        pedestrians=[p for _, p in snaps] if have else None,
    )


def _fault_fields(info: Mapping[str, Any]) -> dict[str, Any]:
    """The attribution entries of the episode-end info (defaults where absent)."""
    out: dict[str, Any] = {"at_fault": bool(info.get("at_fault", False)),
                           "fault_reason": str(info.get("fault_reason", ""))}
    for k in FAULT_KEYS:
        out[k] = float(info.get(k, math.nan))
    return out


def run_episodes(
    env: gym.Env, policy: Policy, seeds: Sequence[int], record_trajectories: int = 0,
    progress: bool = False,
) -> list[EpisodeRecord]:
    """Evaluate ``policy`` on each seed in order.

    Args:
        env: the environment (not closed here).
        policy: a :class:`Policy`.
        seeds: episode seeds.
        record_trajectories: keep robot trajectories for the first this many episodes.
        progress: show a tqdm bar.

    Returns:
        One :class:`EpisodeRecord` per seed, in order.
    """
    it: Any = seeds
    if progress:
        from tqdm import tqdm

        it = tqdm(seeds, desc=f"eval {policy.name}", leave=False)
    return [run_episode(env, policy, s, i < record_trajectories) for i, s in enumerate(it)]


def require_training_data(path: str | Path, meta: Mapping[str, Any],
                          env_cfg: Mapping[str, Any]) -> None:
    """Raise when an Edinburgh-trained forum model would meet the synthetic crowd."""
    from crowdnav_mif import paths

    if not str(meta["config"].get("env_id", "")).startswith("CrowdNavForum"):
        return
    if meta.get("data_source", "edinburgh") != "edinburgh":
        return
    data = env_cfg.get("data")
    if not (paths.data_requested(data) or paths.data_configured(data)):
        raise paths.DataNotFoundError(
            f"{path} was trained on the Edinburgh data, but no data directory is configured "
            f"(none at {paths.resolve_data_dir(data)}); set ${paths.DATA_ENV} rather than "
            "evaluate it on the synthetic crowd"
        )


def episode_seeds(n: int, start: int = 0) -> list[int]:
    """The benchmark's fixed episode seeds ``start ... start + n - 1``."""
    return list(range(int(start), int(start) + int(n)))


def evaluate_model(
    path: str | Path, n_episodes: int = 100, seed_start: int = 0,
    env_overrides: Mapping[str, Any] | None = None, progress: bool = False,
    torch_threads: int | None = 1,
) -> tuple[list[EpisodeRecord], dict[str, Any]]:
    """Evaluate a saved model on held-out episodes using only what the zip carries.

    The env is the model's training env on split "test" (held-out pedestrians) with
    ``env_overrides`` (e.g. ``{"density": 3}``) laid over it. ``torch_threads`` (None:
    leave torch's setting) is 1 by default: batch-1 inference gains nothing from more
    threads and slows down several-fold on a busy machine.

    A model trained on the Edinburgh data (its metadata's ``data_source``; models saved
    before it was recorded count as Edinburgh-trained when their env is the forum env) is
    never evaluated on the synthetic crowd: without a data directory it is an error.

    Returns:
        (records, metadata of the model plus ``eval_data_source``: the crowd evaluated on).

    Raises:
        DataNotFoundError: the model needs the real data and none is configured.
    """
    import torch

    from agents.artifact import load_model
    from agents.train import make_env

    if torch_threads is not None:
        torch.set_num_threads(int(torch_threads))
    model, meta = load_model(path)
    cfg = meta["config"]
    env_cfg = heldout_env_config(cfg, **dict(env_overrides or {}))
    require_training_data(path, meta, env_cfg)
    env = make_env(cfg["env_id"], env_cfg, **obs_options(cfg))
    meta = {**meta, "eval_data_source": getattr(env.unwrapped, "data_source", None)}
    try:
        policy = SB3Policy(model, name=str(cfg.get("name", "ppo")))
        records = run_episodes(env, policy, episode_seeds(n_episodes, seed_start),
                               progress=progress)
    finally:
        env.close()
    return records, meta
