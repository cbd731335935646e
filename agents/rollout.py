"""The rollout layer: one way to build an env for a policy, load a policy, and run an episode.

Every caller that runs a policy in the env goes through here: ``evaluate``, the benchmark's
cells, the demo, ``render-episode``. So a saved model's agent-side observation options
(goal frame, forecast subset, dropped entries: :func:`agents.config.obs_options`) are
applied in one place, and the same seed gives the same episode record whoever runs it.

- :func:`make_env`: ``gym.make`` plus the wrappers a model needs.
- :class:`Policy`: ``reset(env)`` and ``act(obs, env) -> action``; :class:`SB3Policy` wraps
  a trained model, :mod:`agents.baselines` holds the one registry of non-learned policies.
- :func:`load_policy`: a saved zip with the env it was trained for (split "test" unless
  overridden) and its observation options, as a :class:`PolicySetup`; :func:`policy_setup`
  also takes a baseline name.
- :func:`run_episode` / :func:`run_episodes`: the episode loop, optionally recording
  trajectories and rendered frames; :func:`record_episode` writes the frames as GIF/MP4.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


class EpisodeSeeds(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Resets through a fixed list of episode seeds (cycling) and adds ``info["is_success"]``.

    ``rewind()`` restarts the list, so every evaluation sees the same held-out episodes and the
    learning curve is not blurred by episode sampling noise.
    """

    def __init__(self, env: gym.Env, seeds: Sequence[int] | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, seeds=None if seeds is None else list(seeds))
        super().__init__(env)
        self.seeds = list(seeds) if seeds is not None else None
        self._next = 0

    def rewind(self) -> None:
        """Start again from the first seed."""
        self._next = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset with the next listed seed unless one is given."""
        if seed is None and self.seeds:
            seed = self.seeds[self._next % len(self.seeds)]
            self._next += 1
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any):
        """Step; at episode end copy ``success`` to SB3's ``is_success``."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and "success" in info:
            info = {**info, "is_success": bool(info["success"])}
        return obs, reward, terminated, truncated, info


def make_env(
    env_id: str, env_config: Mapping[str, Any], seeds: Sequence[int] | None = None,
    render_mode: str | None = None, drop_observations: Sequence[str] = (),
    forecast_subset: Mapping[str, Any] | None = None, goal_frame: bool = False,
    forecast_features: bool = False, residual: Mapping[str, Any] | None = None,
    held_forecast: bool = False, expert: Mapping[str, Any] | None = None,
    planner_costs: Mapping[str, Any] | None = None,
    privileged_costs: Mapping[str, Any] | None = None, expert_truth: bool = False,
) -> EpisodeSeeds:
    """``gym.make(env_id, config=env_config)`` wrapped in :class:`EpisodeSeeds`.

    ``drop_observations`` names Dict entries removed before the policy sees them
    (``FilterObservation``); a non-empty ``forecast_subset`` (``top_n``, ``points``) reduces
    the forecast (:class:`agents.obs_wrappers.ForecastSubset`); ``goal_frame`` puts
    observations and actions in the goal-aligned frame (:class:`~agents.obs_wrappers.GoalFrame`);
    ``forecast_features`` adds the predicted closest approaches
    (:class:`~agents.obs_wrappers.ForecastFeatures`, computed on the full forecast); a
    non-empty ``residual`` (``scale``, ``planner``) makes actions corrections to the MPC
    planner's (:class:`agents.residual.ResidualPlanner`: it reads the full forecast);
    ``held_forecast`` (innermost, under all of them) replaces the forecast by the pedestrians
    held in place (:class:`~agents.obs_wrappers.HeldForecast`, the forecast-swap ablation);
    ``planner_costs`` (kwargs of :class:`~agents.obs_wrappers.PlannerCosts`; None: off) adds
    the planner's predicted risk of candidate velocities from the full forecast;
    ``privileged_costs`` (the same kwargs; None: off) adds the same terms against the true
    future (:class:`~agents.obs_wrappers.PrivilegedCosts`, for a privileged critic only);
    ``expert`` (MPCPlanner kwargs; None: off) labels each observation with the planner's
    action in this policy's action space, ``info["expert_action"]`` (:mod:`agents.bc`: the
    planner reads the env's own observation, below every other wrapper; with
    ``expert_truth`` it plans on the pedestrians' recorded future instead).
    Importing ``crowdnav_mif``
    registers the forum ids, also inside SubprocVecEnv workers.
    """
    import crowdnav_mif  # noqa: F401  (registers the Gymnasium ids)

    kwargs: dict[str, Any] = {"config": dict(env_config)}
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    env = gym.make(env_id, **kwargs)
    if expert is not None:
        from crowdnav_mif.agents.bc import PlannerExpert

        env = PlannerExpert(env, expert, truth=expert_truth)
    if held_forecast:
        from crowdnav_mif.agents.obs_wrappers import HeldForecast

        env = HeldForecast(env)
    if residual:
        from crowdnav_mif.agents.residual import ResidualPlanner

        env = ResidualPlanner(env, **dict(residual))
    if forecast_features:
        from crowdnav_mif.agents.obs_wrappers import ForecastFeatures

        env = ForecastFeatures(env)
    if planner_costs is not None:
        from crowdnav_mif.agents.obs_wrappers import PlannerCosts

        env = PlannerCosts(env, **dict(planner_costs))
    if privileged_costs is not None:
        from crowdnav_mif.agents.obs_wrappers import PrivilegedCosts

        env = PrivilegedCosts(env, **dict(privileged_costs))
    if forecast_subset and "forecast" in env.observation_space.spaces:
        from crowdnav_mif.agents.obs_wrappers import ForecastSubset

        env = ForecastSubset(env, **dict(forecast_subset))
    if drop_observations:
        keys = list(env.observation_space.spaces)
        unknown = sorted(set(drop_observations) - set(keys))
        if unknown:
            raise ValueError(f"drop_observations: no entry '{unknown[0]}' (entries: {keys})")
        env = gym.wrappers.FilterObservation(env, [k for k in keys if k not in drop_observations])
    if goal_frame:
        from crowdnav_mif.agents.obs_wrappers import GoalFrame

        env = GoalFrame(env)
    if expert is not None:
        from crowdnav_mif.agents.bc import ExpertAction

        env = ExpertAction(env)
    return EpisodeSeeds(env, seeds)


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
        data_source, data_dir, data_digest: the crowd the episode ran on
            (:func:`crowd_provenance`; empty for envs without a replayed crowd).
        trajectory: robot positions (steps + 1, 2) [m] when recorded, else None.
        pedestrians: pedestrian positions per step, a list of (n_t, 2) arrays [m], when
            recorded, else None.
        frames: rendered RGB frames (``env.render()``, first and every ``frame_every``-th
            step and the last) when recorded, else None.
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
    data_source: str = ""
    data_dir: str = ""
    data_digest: str = ""
    trajectory: np.ndarray | None = field(default=None, repr=False)
    pedestrians: list[np.ndarray] | None = field(default=None, repr=False)
    frames: list[np.ndarray] | None = field(default=None, repr=False)

    def as_row(self) -> dict[str, Any]:
        """A flat dict without the trajectory; ``return`` for ``reward_sum``."""
        d = asdict(self)
        d.pop("trajectory")
        d.pop("pedestrians")
        d.pop("frames")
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
    max_steps: int = 100_000, record_frames: bool = False, frame_every: int = 1,
) -> EpisodeRecord:
    """Roll out one episode from ``env.reset(seed=seed)`` until it terminates or truncates.

    The one episode loop of the project: evaluation, the benchmark, the demo and
    ``render-episode`` all run it. ``record_frames`` keeps ``env.render()`` frames (the env
    needs ``render_mode="rgb_array"``); rendering reads the state and never changes it.
    """
    if frame_every < 1:
        raise ValueError(f"frame_every must be >= 1, got {frame_every}")
    obs, info = env.reset(seed=int(seed))
    policy.reset(env)
    first = _scene(env)
    start = np.asarray(first.robot_pos, float) if first is not None else np.full(2, math.nan)
    goal = np.asarray(first.goal, float) if first is not None else np.full(2, math.nan)
    snaps = [_snapshot(env)] if record_trajectory else None
    frames = [np.asarray(env.render())] if record_frames else None
    total, steps = 0.0, 0
    for _ in range(max_steps):
        obs, reward, terminated, truncated, info = env.step(policy.act(obs, env))
        total += float(reward)
        steps += 1
        if snaps is not None:
            snaps.append(_snapshot(env))
        if frames is not None and (steps % frame_every == 0 or terminated or truncated):
            frames.append(np.asarray(env.render()))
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
        **crowd_provenance(env),
        trajectory=np.stack([r for r, _ in snaps]) if have else None,
        pedestrians=[p for _, p in snaps] if have else None,
        frames=frames,
    )


def crowd_provenance(env: gym.Env) -> dict[str, str]:
    """Which crowd ``env`` replays: ``data_source``, ``data_dir``, ``data_digest``.

    ``data_source`` is the env's (``"edinburgh"`` | ``"synthetic"``), ``data_dir`` the
    resolved absolute data directory of a real-data crowd (empty for the synthetic one),
    ``data_digest`` a SHA-256 over every replayed day's tracks (ids, start steps and
    positions: :func:`envs.cache_store.day_digest`), so two runs can tell whether they saw
    the same data. Empty strings for an env without a replayed crowd. Computed once per
    crowd.
    """
    u = env.unwrapped
    crowd = getattr(u, "crowd_source", None)
    source = getattr(u, "data_source", None)
    if crowd is None or source is None or not hasattr(crowd, "days"):
        return {"data_source": str(source or ""), "data_dir": "", "data_digest": ""}
    cached = getattr(crowd, "_provenance", None)
    if cached is None:
        import hashlib

        from crowdnav_mif.envs.cache_store import day_digest

        h = hashlib.sha256()
        for day in crowd.days:
            h.update(day_digest(day).encode())
        data_dir = ""
        if source == "edinburgh":
            from crowdnav_mif.paths import resolve_data_dir

            data_dir = str(Path(resolve_data_dir(u.config.get("data"))).resolve())
        cached = {"data_source": str(source), "data_dir": data_dir,
                  "data_digest": h.hexdigest()}
        crowd._provenance = cached
    return dict(cached)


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


@dataclass
class PolicySetup:
    """A policy with the env it runs in.

    Attributes:
        policy: the :class:`Policy`.
        env_id: registered env id.
        env_config: the env config (for a saved model: its training env on split "test"
            with the overrides laid over it).
        obs_options: agent-side observation options (keyword arguments of :func:`make_env`).
        meta: the saved model's metadata (empty for a baseline).
    """

    policy: Policy
    env_id: str
    env_config: dict[str, Any]
    obs_options: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def make_env(self, render_mode: str | None = None) -> gym.Env:
        """The env this policy was built for, with its observation wrappers."""
        return make_env(self.env_id, self.env_config, render_mode=render_mode,
                        **self.obs_options)


def load_policy(
    path: str | Path, env_overrides: Mapping[str, Any] | None = None,
    deterministic: bool = True, name: str | None = None, check_data: bool = True,
    trust_pickle: bool | None = None,
) -> PolicySetup:
    """A saved SB3 zip as a :class:`PolicySetup`, using only what the zip carries.

    The env is the model's training env on split "test" (held-out pedestrians) with
    ``env_overrides`` (e.g. ``{"density": 3}``) laid over it, and the model's observation
    options re-applied. A model trained on the Edinburgh data never runs on the synthetic
    crowd (``check_data``): without a data directory it is an error.

    The zip is loaded without unpickling (:func:`agents.artifact.load_model`): its
    serialised entries are rebuilt from the recorded config, the network digest and
    finiteness are checked. ``trust_pickle`` (None: ``$CROWDNAV_MIF_TRUST_PICKLE``) loads
    it the SB3 way instead, running its pickles.

    Raises:
        FileNotFoundError, agents.artifact.PolicyLoadError: no loadable model at ``path``.
        DataNotFoundError: the model needs the real data and none is configured.
    """
    from crowdnav_mif.agents.artifact import load_model, read_metadata
    from crowdnav_mif.agents.config import heldout_env_config, obs_options

    meta = read_metadata(path)
    cfg = meta["config"]
    env_cfg = heldout_env_config(cfg, **dict(env_overrides or {}))
    if check_data:
        require_training_data(path, meta, env_cfg)
    model, meta = load_model(path, trust_pickle=trust_pickle)
    return PolicySetup(SB3Policy(model, name=name or str(cfg.get("name", "ppo")),
                                 deterministic=deterministic),
                       str(cfg["env_id"]), env_cfg, obs_options(cfg), dict(meta))


def policy_setup(
    spec: str | Path, env_config: Mapping[str, Any] | None = None,
    env_id: str = "CrowdNavForum-v0", **policy_kwargs: Any,
) -> PolicySetup:
    """A saved model (a path ending in ``.zip``) or a baseline by name, with its env.

    For a model ``env_config`` holds overrides of its own held-out env; for a baseline it is
    the env config (the ``mpc`` planner reads the forecasts of ``observation.predictor``).

    Raises:
        ValueError: an unknown baseline name (the message lists the known ones).
        FileNotFoundError: a ``.zip`` that does not exist.
    """
    if str(spec).endswith(".zip"):
        return load_policy(spec, env_config)
    from crowdnav_mif.agents.baselines import make_baseline

    return PolicySetup(make_baseline(str(spec), **policy_kwargs), env_id,
                       dict(env_config or {}))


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


def record_episode(
    out: str | Path, setup: PolicySetup, seed: int = 0, every: int = 1,
    fps: int | None = None, max_steps: int = 100_000,
) -> tuple[EpisodeRecord, dict[str, Any]]:
    """Run one episode of ``setup`` with ``render_mode="rgb_array"`` and write its frames.

    Args:
        out: ``.gif`` or ``.mp4`` path (MP4 needs imageio's ffmpeg plugin).
        setup: the policy and its env (:func:`load_policy`, :func:`policy_setup`).
        seed: the episode's reset seed.
        every: keep every n-th frame (smaller files).
        fps: frames per second (default: real time, ``render_fps / every``).
        max_steps: safety limit of the episode loop.

    Returns:
        (the episode record without its frames, ``{"out", "frames", "steps", "info"}``
        with the episode-end metrics).
    """
    from crowdnav_mif.envs.recording import write_frames

    env = setup.make_env(render_mode="rgb_array")
    try:
        rec = run_episode(env, setup.policy, seed, max_steps=max_steps, record_frames=True,
                          frame_every=every)
        rate = fps or max(1, round(float(env.metadata.get("render_fps", 5) or 5) / every))
    finally:
        env.close()
    frames = rec.frames or []
    rec.frames = None
    path = write_frames(frames, out, rate)
    row = rec.as_row()
    return rec, {"out": str(path), "frames": len(frames), "steps": rec.steps,
                 "info": {k: row[k] for k in END_KEYS}}
