"""The Gymnasium crowd-navigation environment of the Edinburgh Informatics Forum."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crowdnav_mif import forum
from crowdnav_mif.config import ConfigError
from crowdnav_mif.schema import defaults, validate

from .attribution import NO_CONTACT, collision_info
from .crowd import EpisodeCrowd, ReplayCrowd
from .episode import EpisodeStats, make_crowd, make_forecast_source, validate_config
from .forecast_cache import ForecastFrame, ForecastSpec, OracleSource
from .observations import ObsContext, ObservationBuilder
from .reactive import (
    ReactivePedestrians,
    reactive_forecasts,
)
from .rewards import (
    StepOutcome,
    compute_rewards,
    forecast_intrusion,
    prediction_intrusion,
)
from .schema import EnvConfig
from .world import PedMotion, World

_FAR = 1.0e6  # [m] stand-in position of absent pedestrians in distance computations


def _sq_dist(xy: np.ndarray, p: np.ndarray | tuple[float, float]) -> np.ndarray:
    """Squared distances of the points ``xy`` (n, 2) to ``p``, x and y apart.

    The same numbers as ``((xy - p) ** 2).sum(1)``, without numpy's slow loop over a
    trailing axis of 2.
    """
    dx, dy = xy[:, 0] - p[0], xy[:, 1] - p[1]
    return dx * dx + dy * dy


@dataclass(frozen=True)
class Scene:
    """The state a non-learned planner needs (``env.unwrapped.scene()``).

    Attributes:
        robot_pos: [m], (2,). robot_vel: [m/s], (2,). robot_heading: [rad]. goal: [m], (2,).
        robot_radius: [m]. v_max: [m/s]. dt_action: seconds per action [s].
        ped_pos: present pedestrians [m], (n, 2). ped_vel: their velocities [m/s], (n, 2).
        ped_radius: [m]. bounds: floor (x_min, y_min, x_max, y_max) [m].
        ped_ids: their episode indices, (n,). action_type: "holonomic" or "unicycle".
        time: episode time [s].
    """

    robot_pos: np.ndarray
    robot_vel: np.ndarray
    robot_heading: float
    goal: np.ndarray
    robot_radius: float
    v_max: float
    dt_action: float
    ped_pos: np.ndarray
    ped_vel: np.ndarray
    ped_radius: float
    bounds: tuple[float, float, float, float]
    ped_ids: np.ndarray
    action_type: str
    time: float


class CrowdNavForumEnv(gym.Env):
    """A robot crosses the Edinburgh Informatics Forum among replayed pedestrians.

    ## Description
    The forum floor (15.8 m x 11.9 m, :data:`crowdnav_mif.forum.FLOOR`) is a pymunk space with
    static walls; the robot is a dynamic circle (radius 0.3 m) driven by velocity commands;
    pedestrians are kinematic circles (0.3 m) moved along recorded Edinburgh tracks (or the
    synthetic forum crowd), entering and leaving through the floor's edges as recorded. With
    ``pedestrians="replay"`` (default) they do not react to the robot; ``"reactive"`` makes
    them yield to it (ORCA) and return to their recorded paths (:mod:`envs.reactive`).
    Physics runs at the data's dt = 0.1 s; one action lasts
    ``frame_skip`` physics steps (default 2, i.e. 0.2 s). Train and test replay disjoint
    pedestrians; ``density`` k overlays k time windows for busier scenes.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, scaled to the limits and clipped (out-of-range values
    are clipped; NaN or inf raises ``ValueError``):

    - ``"holonomic"``: (vx, vy) * v_max in the world frame, speed capped at v_max (1.2 m/s).
    - ``"unicycle"``: (v, w): forward speed v * v_max [m/s] (negative = reverse) and turn
      rate w * w_max (2 rad/s).

    ``env.unwrapped.velocity_to_action(v_world)`` maps a desired world velocity to an action.

    ## Observation Space
    A ``Dict`` of float32 Boxes composed from observation modules
    (:mod:`envs.observations`), all relative to the robot, world axes, metres:

    - ``robot`` (7,): goal dx, dy, distance [m]; vx, vy [m/s]; cos, sin of the heading.
    - ``pedestrians`` (K, 4): relative x, y [m], vx, vy [m/s] of the K nearest (default 6),
      nearest first; ``pedestrians_mask`` (K,): 1 present, 0 padding.
    - ``forecast`` (K, N, H, 2): predicted positions relative to the robot at H horizon
      points (default 8 over 4 s) for the top-N intentions (default 3; an intention
      predictor is asked for at least N distinct ones, ``observation.distinct_intentions``);
      ``forecast_prob`` (K, N); ``belief`` (K, 34). Dropped with
      ``observation.predictor = "none"``.

    ## Rewards
    Named terms, weights in ``config["rewards"]``, each weighted term in
    ``info["rewards"]`` every step (the reward is their sum): success (+10), collision (-20),
    discomfort (-10 per m s of intrusion below a 0.25 m gap), potential-based progress (+1 per
    m), forecast intrusion (0: off), wall contact (-0.1). See :mod:`envs.rewards`.

    ## Starting State
    A time window of a day of the split (with at least ``min_peds`` pedestrians present),
    robot start and goal uniformly inside two of the 34 goal regions (clipped onto the
    floor), at least 8 m apart and at least 1 m (surface gap) from every pedestrian; robot at
    rest, heading toward the goal.

    ## Episode End
    Terminated on success (goal within 0.3 m) or collision (a pymunk robot-pedestrian
    contact); truncated at the time limit ``max(30 s, 2 x straight-line time at v_max)``.
    At the end ``info`` holds ``success``, ``collision``, ``timeout`` (bool),
    ``time_to_goal`` [s] (nan unless success), ``path_length`` [m], ``min_distance`` [m]
    (smallest surface gap to any pedestrian; nan if none was ever present),
    ``intrusion_ratio`` (share of action steps with a gap under 0.25 m), ``mean_jerk``
    [m/s^3], and who caused a collision: ``at_fault`` (bool), ``fault_reason`` and the
    rule's inputs ``contact_*`` (robot speed, pedestrian age, approach and closing speeds,
    relative velocity; NaN without a collision), see :mod:`envs.attribution`.

    ## Arguments
    ``gym.make("CrowdNavForum-v0", config={...}, render_mode=None)``; the keys, defaults,
    units and ranges are the typed schema :class:`envs.schema.EnvConfig` (docs/env.md, "Config
    values"), which the (partial) dict, or an ``EnvConfig``, is validated into: an unknown
    key or a bad value raises ``ConfigError`` naming its path and the allowed values.
    ``crowd`` is ``"replay"`` (real data: a data
    directory asked for by ``data`` or ``$CROWDNAV_MIF_DATA`` must hold track files; the
    synthetic crowd only when none is asked for or found), ``"synthetic"``, or a
    :class:`envs.crowd.ReplayCrowd` built from any tracks. ``env.data_source`` and the
    reset ``info["data_source"]`` say which crowd is replayed.

    ## Version History
    - v0: initial version. Forecast slots of an intention predictor hold N distinct
      intentions (``observation.distinct_intentions``, default true; before: the MIF's
      ``nti`` 1 left slots 2..N as padding after the first filter iteration).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(
        self,
        config: dict[str, Any] | EnvConfig | None = None,
        crowd: str | ReplayCrowd = "replay",
        render_mode: str | None = None,
    ) -> None:
        self.config = validate_config(config)  # envs.schema.EnvConfig, as a plain dict
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        c = self.config
        self.crowd_source = crowd if isinstance(crowd, ReplayCrowd) else make_crowd(c, crowd)
        self.data_source = self.crowd_source.source  # "edinburgh" | "synthetic", in reset info
        self.dt, self.frame_skip = float(c["dt"]), int(c["frame_skip"])
        self.dt_action = self.dt * self.frame_skip
        self.v_max, self.w_max = float(c["v_max"]), float(c["w_max"])
        self.r_robot, self.r_ped = float(c["robot_radius"]), float(c["ped_radius"])
        obs_cfg = c["observation"]
        self.spec_f = ForecastSpec(
            horizon=max(1, round(obs_cfg["horizon_s"] / self.dt)),
            n_points=int(obs_cfg["n_points"]),
            top_n=int(obs_cfg["top_n"]),
            stride=self.frame_skip,
            seed=int(obs_cfg["forecast_seed"]),
        )
        self.builder = ObservationBuilder(obs_cfg)
        self.forecaster = make_forecast_source(obs_cfg, self.spec_f, self.crowd_source)
        self.reactive = None  # the pedestrians' avoidance step in "reactive" mode
        if c["pedestrians"] == "reactive":
            self.reactive = ReactivePedestrians(c["reactive"], self.r_robot, self.r_ped, self.dt)
            self.forecaster = reactive_forecasts(self.forecaster, self.reactive)
        # rewards.prediction_source "oracle": the reward reads the true futures whatever the
        # observation holds (the control that separates the reward's effect from the obs')
        self._reward_oracle = (OracleSource(self.spec_f)
                               if c["rewards"]["prediction_source"] == "oracle" else None)
        self.observation_space = self.builder.space
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.world = World(forum.FLOOR, self.r_robot, self.r_ped, self.dt)
        diagonal = math.hypot(forum.FLOOR[2] - forum.FLOOR[0], forum.FLOOR[3] - forum.FLOOR[1])
        self._max_steps_cap = self._time_limit_steps(diagonal)
        self._renderer: Any = None
        self._episode: EpisodeCrowd | None = None
        self._done = False
        #: the replay's future for :meth:`true_future` (made on first use, per episode)
        self._truth: OracleSource | None = None
        self._truth_episode: EpisodeCrowd | None = None

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The default config: :class:`envs.schema.EnvConfig` (units, ranges) as a dict."""
        return defaults(EnvConfig)

    # --- Gymnasium API --------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Sample a window, start and goal; everything from ``self.np_random``."""
        super().reset(seed=seed)
        length = self.frame_skip * self._max_steps_cap + 2 + self.spec_f.horizon
        ep, start, goal = self._sample_episode(length)
        if self.reactive is None:
            self._pos_far = np.where(ep.present[..., None], ep.pos, _FAR)
            self._motion = PedMotion.from_positions(ep.pos, self.dt)
        else:  # the observed crowd: its rows are rewritten as the pedestrians yield
            ep, self._pos_far, self._motion = self.reactive.reset(ep, _FAR)
        self._episode = ep
        self.goal, self.t, self.steps, self._done = goal, 0, 0, False
        self.max_steps = self._time_limit_steps(float(np.linalg.norm(goal - start)))
        self.heading = math.atan2(goal[1] - start[1], goal[0] - start[0])
        self.robot_vel = np.zeros(2)
        self.world.reset(start)
        if self.forecaster is not None:
            rng = np.random.default_rng(self.np_random.integers(2**63))
            self.forecaster.reset(ep, rng)
        if self._reward_oracle is not None:
            self._reward_oracle.reset(ep, self.np_random)
        self.stats = EpisodeStats(start)
        self.stats.add_gap(self._nearest_gap(0, start))
        obs = self._observe()
        return obs, {"data_source": self.data_source}

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        """Apply one action for ``frame_skip`` physics steps."""
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (terminated or truncated): call reset()")
        a = self._check_action(action)
        x0, y0 = self.world.robot_xy
        outcome = self._advance(a)
        x1, y1 = self.world.robot_xy
        outcome.dist_before = math.hypot(self.goal[0] - x0, self.goal[1] - y0)
        outcome.dist_after = math.hypot(self.goal[0] - x1, self.goal[1] - y1)
        self.steps += 1
        obs = self._observe()
        if self.config["rewards"]["forecast_intrusion"] != 0.0 and self._last_forecast is not None:
            outcome.forecast_intrusion = self._forecast_intrusion(np.array((x1, y1)))
        if self.config["rewards"]["prediction_intrusion"] != 0.0:
            outcome.prediction_intrusion = self._prediction_intrusion(np.array((x1, y1)))
        rewards = compute_rewards(outcome, self.config["rewards"])
        terminated = outcome.success or outcome.collision
        truncated = not terminated and self.steps >= self.max_steps
        info: dict[str, Any] = {"rewards": rewards}
        if terminated or truncated:
            self._done = True
            info.update(self.stats.summary(outcome.success, outcome.collision, truncated,
                                           self.t * self.dt))
            info.update(self._fault_info() if outcome.collision else NO_CONTACT)
        if self.render_mode == "human":
            self.render()
        return obs, float(sum(rewards.values())), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``) or a window update (``human``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        if self._episode is None:
            raise RuntimeError("call reset() before render()")
        from .render import Renderer

        if self._renderer is None:
            self._renderer = Renderer(forum.FLOOR, human=self.render_mode == "human",
                                      fps=self.metadata["render_fps"])
        return self._renderer.draw(self.scene(), self.stats.path, self._last_forecast,
                                   self._last_near)

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def prebuild_forecast_cache(self) -> float:
        """Build the forecast cache of every day now (else each is built on first use).

        Returns:
            Seconds taken (0 when forecasts are not cached).
        """
        import time

        from .forecast_cache import CachedSource

        t0 = time.perf_counter()
        if isinstance(self.forecaster, CachedSource):
            for day in self.crowd_source.days:
                self.forecaster.day_cache(day)
        return time.perf_counter() - t0

    def set_density(self, density: int) -> None:
        """Overlay ``density`` time windows from the next ``reset`` on (a curriculum's knob)."""
        self.config["density"] = validate(EnvConfig, {**self.config, "density": density},
                                          where="set_density")["density"]

    # --- planner access -------------------------------------------------------------------

    @property
    def episode(self) -> EpisodeCrowd | None:
        """The current episode's replayed crowd; None before the first reset.

        Its recorded positions ``pos`` (T, n, 2) [m], ``vel``, ``present`` (T, n) and
        ``start_rel`` [steps] let diagnostics score forecasts against the recording. Read
        it, never change it: the env steps through it.
        """
        return self._episode

    def scene(self) -> Scene:
        """The current state for non-learned planners (see :class:`Scene`)."""
        if self._episode is None:
            raise RuntimeError("call reset() before scene()")
        ids = np.flatnonzero(self._episode.present[self.t])
        return Scene(
            robot_pos=self.world.robot_pos, robot_vel=self.robot_vel.copy(),
            robot_heading=self.heading, goal=self.goal.copy(), robot_radius=self.r_robot,
            v_max=self.v_max, dt_action=self.dt_action, ped_pos=self._episode.pos[self.t, ids],
            ped_vel=self._episode.vel[self.t, ids], ped_radius=self.r_ped, bounds=forum.FLOOR,
            ped_ids=ids, action_type=self.config["action_type"], time=self.t * self.dt,
        )

    def true_future(self) -> ForecastFrame:
        """The recorded future of the pedestrians in the last observation (privileged).

        What the ``oracle`` predictor would forecast for the observation's pedestrian slots,
        in their order (nearest first): one trajectory each (probability 1) at the env's
        forecast points, absolute positions [m], held at the exit point after a pedestrian
        leaves. For privileged learners, e.g. a critic that sees what the actor cannot
        (:class:`agents.obs_wrappers.PrivilegedCosts`); never part of the observation. In
        ``reactive`` mode it is the replay's future, not the yielding crowd's.
        """
        if self._episode is None:
            raise RuntimeError("call reset() before true_future()")
        if self._truth is None or self._truth_episode is not self._episode:
            self._truth = OracleSource(self.spec_f)
            self._truth.reset(self._episode, self.np_random)  # reads no random numbers
            self._truth_episode = self._episode
        return self._truth.get(self.t - self.t % self.frame_skip, self._last_near)

    def velocity_to_action(self, v_world: np.ndarray) -> np.ndarray:
        """The action that best realises a desired world velocity [m/s], in Box(-1, 1)."""
        v = np.asarray(v_world, np.float64).reshape(2)
        if self.config["action_type"] == "holonomic":
            return np.clip(v / self.v_max, -1.0, 1.0).astype(np.float32)
        speed = float(np.hypot(*v))
        if speed < 1e-9:
            return np.zeros(2, np.float32)
        err = (math.atan2(v[1], v[0]) - self.heading + math.pi) % (2 * math.pi) - math.pi
        w = np.clip(err / self.dt_action, -self.w_max, self.w_max)
        fwd = speed * max(math.cos(err), 0.0)
        return np.clip([fwd / self.v_max, w / self.w_max], -1.0, 1.0).astype(np.float32)

    # --- internals ------------------------------------------------------------------------

    def _time_limit_steps(self, distance: float) -> int:
        c = self.config
        limit = max(float(c["min_time_limit"]), c["time_limit_factor"] * distance / self.v_max)
        return int(math.ceil(limit / self.dt_action - 1e-9))

    def _check_action(self, action: np.ndarray) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            a = a.reshape(-1)
            if a.shape != (2,):
                raise ValueError(f"action must have shape (2,), got {np.shape(action)}")
        x, y = float(a[0]), float(a[1])  # two floats: math is cheaper than numpy here
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"action contains NaN or inf: {a.tolist()}")
        return np.array((min(max(x, -1.0), 1.0), min(max(y, -1.0), 1.0)))

    def _command(self, a: np.ndarray) -> tuple[float, float]:
        """Robot velocity [m/s] for one physics step (updates the unicycle heading)."""
        if self.config["action_type"] == "holonomic":
            vx, vy = float(a[0]) * self.v_max, float(a[1]) * self.v_max
            s = math.hypot(vx, vy)
            if s > self.v_max:
                vx, vy = vx * self.v_max / s, vy * self.v_max / s
            if s > 1e-3:
                self.heading = math.atan2(vy, vx)
            return vx, vy
        h = self.heading + float(a[1]) * self.w_max * self.dt
        self.heading = (h + math.pi) % (2 * math.pi) - math.pi
        speed = float(a[0]) * self.v_max
        return speed * math.cos(self.heading), speed * math.sin(self.heading)

    def _advance(self, a: np.ndarray) -> StepOutcome:
        collision = wall = success = False
        discomfort, step_gap = 0.0, math.inf
        d_c = float(self.config["rewards"]["discomfort_distance"])
        tol, (gx, gy) = float(self.config["goal_tolerance"]), self.goal
        for _ in range(self.frame_skip):
            bx, by = self.world.robot_xy
            if self.reactive is not None:
                self.reactive.step(self.t, (bx, by), self.robot_vel)
            contacts = self.world.step(self._command(a), self._motion, self.t)
            self.t += 1
            x, y = self.world.robot_xy
            self.robot_vel = np.array(((x - bx) / self.dt, (y - by) / self.dt))
            self.stats.add_position(x, y)
            gap = self._nearest_gap(self.t, (x, y))
            step_gap = min(step_gap, gap)
            discomfort += max(0.0, d_c - gap) * self.dt
            if self.forecaster is not None:
                self.forecaster.observe(self.t)
            wall |= contacts.wall
            collision |= bool(contacts.peds)
            self._touched = sorted(contacts.peds)
            success = math.hypot(gx - x, gy - y) < tol
            if collision or success:
                break
        success = success and not collision
        self.stats.add_gap(step_gap, action_step=True, discomfort_distance=d_c)
        self.stats.add_velocity(self.robot_vel, self.dt_action)
        return StepOutcome(success, collision, wall, discomfort, 0.0, 0.0)

    def _fault_info(self) -> dict[str, Any]:
        """Who caused the collision of this step (:mod:`envs.attribution`)."""
        assert self._episode is not None
        return collision_info(self.scene(), self._touched, self._episode.start_rel, self.dt)

    def _nearest_gap(self, t: int, p: np.ndarray | tuple[float, float]) -> float:
        row = self._pos_far[t]
        if row.shape[0] == 0:
            return math.inf
        return math.sqrt(float(_sq_dist(row, p).min())) - self.r_robot - self.r_ped

    def _observe(self) -> dict[str, np.ndarray]:
        ep = self._episode
        assert ep is not None
        p = self.world.robot_pos
        t_obs = self.t - self.t % self.frame_skip
        d2 = _sq_dist(self._pos_far[self.t], p)
        k = int(self.config["observation"]["k_nearest"])
        order = np.argsort(d2, kind="stable")[:k]
        near = order[d2[order] < _FAR]
        self._last_near = near
        forecast = None
        if self.forecaster is not None:
            forecast = self.forecaster.get(t_obs, near)
        self._last_forecast = forecast
        ctx = ObsContext(
            robot_pos=p, robot_vel=self.robot_vel, heading=self.heading, goal=self.goal,
            v_max=self.v_max, near_ids=near, near_pos=ep.pos[self.t, near],
            near_vel=ep.vel[self.t, near], forecast=forecast,
        )
        return self.builder.observe(ctx)

    def _forecast_intrusion(self, p: np.ndarray) -> float:
        f: ForecastFrame = self._last_forecast
        times = (self.spec_f.sub + 1) * self.dt
        return forecast_intrusion(
            p, self.robot_vel, f.traj, f.prob, times, self.r_robot + self.r_ped,
            float(self.config["rewards"]["forecast_decay"]),
        )

    def _prediction_intrusion(self, p: np.ndarray) -> float:
        """CrowdNav++'s term from the observation's forecasts, or the oracle's (control)."""
        f = self._last_forecast
        if self._reward_oracle is not None:
            f = self._reward_oracle.get(self.t - self.t % self.frame_skip, self._last_near)
        if f is None:
            return 0.0
        return prediction_intrusion(p, f.traj, f.prob, self.r_robot + self.r_ped)

    def _sample_episode(self, length: int) -> tuple[EpisodeCrowd, np.ndarray, np.ndarray]:
        """Windows, then start/goal pairs until one is clear of pedestrians."""
        c, rng = self.config, self.np_random
        best: tuple[float, EpisodeCrowd, np.ndarray, np.ndarray] | None = None
        for _ in range(20):
            wins = self.crowd_source.sample_windows(
                rng, int(c["density"]), self.frame_skip, int(c["min_peds"]), separation=length
            )
            ep = self.crowd_source.episode(wins, length)
            peds = ep.pos[0, ep.present[0]]
            for _ in range(8):
                start, goal, clear = _sample_start_goal(rng, peds, c, self.r_robot, self.r_ped)
                if best is None or clear > best[0]:
                    best = (clear, ep, start, goal)
                if clear >= c["spawn_clearance"]:
                    return ep, start, goal
        if best is None:
            raise ConfigError("cannot sample a start and goal (check min_goal_distance)")
        return best[1], best[2], best[3]


def _sample_start_goal(
    rng: np.random.Generator, peds: np.ndarray, c: dict[str, Any], r_robot: float, r_ped: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """Start and goal in two goal regions >= min_goal_distance apart; their clearance [m]."""
    margin = r_robot + 0.05
    lo = np.array(forum.FLOOR[:2]) + margin
    hi = np.array(forum.FLOOR[2:]) - margin
    for _ in range(50):
        regions = rng.choice(forum.N_INTENTIONS, size=2, replace=False)
        pts = np.clip(forum.sample_in_regions(regions, rng), lo, hi)
        if np.linalg.norm(pts[0] - pts[1]) >= c["min_goal_distance"]:
            break
    else:
        raise ConfigError(f"min_goal_distance {c['min_goal_distance']} m is not reachable")
    if len(peds) == 0:
        return pts[0], pts[1], math.inf
    gaps = np.linalg.norm(pts[:, None] - peds[None], axis=-1) - r_robot - r_ped
    return pts[0], pts[1], float(gaps.min())
