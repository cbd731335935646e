"""Agent-side observation reductions (the env and its forecast caches stay unchanged).

The forum env's forecast module gives, per pedestrian slot, the top-3 intention trajectories
at 8 horizon points (every 0.5 s over 4 s) and the 34-intention belief: 510 numbers for
K = 6 slots, against 37 for the rest of the observation. With the small PPO budgets of this
project the full vector slows learning down, so an agent config can keep a subset: the
``top_n`` most likely intentions and chosen horizon points. Doing it here, not through the
env's ``top_n`` / ``n_points``, keeps the env's forecast cache key, so the (expensive)
MIF-WLSTM cache built once for the default spec is reused.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ForecastSubset(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Keep the first ``top_n`` intention slots and the horizon ``points`` of the forecast.

    Args:
        env: an env with ``forecast`` (K*N*H*2,) and ``forecast_prob`` (K*N,) entries
            (flattened row-major from (K, N, H, 2) and (K, N)).
        top_n: intention trajectories kept per pedestrian (most likely first).
        points: indices of the horizon points kept (0-based, of H).
    """

    def __init__(self, env: gym.Env, top_n: int, points: Sequence[int]) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, top_n=top_n, points=list(points))
        super().__init__(env)
        cfg = env.unwrapped.config["observation"]
        self.k, self.n, self.h = int(cfg["k_nearest"]), int(cfg["top_n"]), int(cfg["n_points"])
        self.top_n, self.points = int(top_n), np.asarray(list(points), dtype=np.int64)
        if not 1 <= self.top_n <= self.n:
            raise ValueError(f"forecast_subset.top_n must be in 1..{self.n}, got {top_n}")
        if self.points.size == 0 or self.points.min() < 0 or self.points.max() >= self.h:
            raise ValueError(f"forecast_subset.points must be indices in 0..{self.h - 1}")
        sp = dict(env.observation_space.spaces)
        f, p = sp["forecast"], sp["forecast_prob"]
        sp["forecast"] = spaces.Box(float(f.low.min()), float(f.high.max()),
                                    (self.k * self.top_n * self.points.size * 2,), np.float32)
        sp["forecast_prob"] = spaces.Box(float(p.low.min()), float(p.high.max()),
                                         (self.k * self.top_n,), np.float32)
        self.observation_space = spaces.Dict(sp)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """The reduced forecast entries; all others unchanged."""
        out = dict(observation)
        f = np.asarray(observation["forecast"]).reshape(self.k, self.n, self.h, 2)
        out["forecast"] = np.ascontiguousarray(f[:, : self.top_n][:, :, self.points]).ravel()
        pr = np.asarray(observation["forecast_prob"]).reshape(self.k, self.n)
        out["forecast_prob"] = np.ascontiguousarray(pr[:, : self.top_n]).ravel()
        return out


class HeldForecast(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Replaces the forecast by "every pedestrian stays where it is": a forecast without content.

    Each present pedestrian's first trajectory is its current relative position at every
    horizon point, with probability 1; the other trajectories are padding (probability 0,
    as the env pads them). The counterfactual of the forecast-swap ablation
    (``crowdnav-mif forecast-swap``): a policy whose success does not drop when its forecast is
    held does not use what the forecast says about motion. Applied innermost, on the env's
    full forecast, so the agent-side reductions (:class:`ForecastSubset`,
    :class:`ForecastFeatures`) and the residual planner see the held forecast.

    Args:
        env: a forum env with ``pedestrians``, ``pedestrians_mask``, ``forecast`` and
            ``forecast_prob`` entries.
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        if "forecast" not in env.observation_space.spaces:
            raise ValueError("held_forecast needs a forecast in the observation "
                             "(observation.predictor other than 'none')")
        cfg = env.unwrapped.config["observation"]
        self.k, self.n, self.h = int(cfg["k_nearest"]), int(cfg["top_n"]), int(cfg["n_points"])

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """The observation with the held forecast; all other entries unchanged."""
        out = dict(observation)
        now = np.asarray(observation["pedestrians"], np.float32).reshape(self.k, 4)[:, :2]
        present = np.asarray(observation["pedestrians_mask"]).reshape(self.k) > 0.5
        traj = np.zeros((self.k, self.n, self.h, 2), np.float32)
        traj[present, 0] = now[present, None]
        prob = np.zeros((self.k, self.n), np.float32)
        prob[present, 0] = 1.0
        out["forecast"], out["forecast_prob"] = traj.ravel(), prob.ravel()
        return out


def _rotate_pairs(x: np.ndarray, c: float, s: float) -> np.ndarray:
    """Rotate consecutive (x, y) pairs of a flat vector by the angle with cos c, sin s."""
    # as complex numbers: one multiplication instead of slicing and stacking
    z = np.ascontiguousarray(x, dtype=np.float64).view(np.complex128) * complex(c, s)
    return z.view(np.float64)


class GoalFrame(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Observations and holonomic actions in the robot-centred, goal-aligned frame.

    The frame's x axis points from the robot to its goal (the "agent-centric"
    parametrisation of CADRL, Chen et al. 2017, Sec. III-B): every (x, y) pair of the
    observation (goal offset, velocities, heading, pedestrian offsets and velocities,
    forecast points) is rotated by -theta, theta = atan2(goal dy, goal dx), and the action
    (vx, vy), after capping its norm at 1, is rotated back by +theta. A policy then need
    not learn the rotational symmetry of the task from data: (1, 0) is "full speed to the
    goal" wherever the goal is.
    """

    #: entries whose values are all (x, y) pairs; "robot" pairs are indices (0, 1), (3, 4),
    #: (5, 6): goal offset, velocity, (cos, sin) heading; its distance (2) is unchanged
    PAIR_KEYS: tuple[str, ...] = ("pedestrians", "forecast", "planner_velocity")

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        kind = env.unwrapped.config.get("action_type", "holonomic")
        if kind != "holonomic":
            raise ValueError(f"goal_frame needs action_type 'holonomic', got '{kind}'")
        self._cs = (1.0, 0.0)
        # each entry's Box bounds and dtype, read once (np.clip's wrapper costs more here)
        self._boxes = {k: (b.low, b.high, b.dtype) for k, b in self.observation_space.items()}

    @property
    def frame(self) -> tuple[float, float]:
        """(cos theta, sin theta) of the latest observation's frame."""
        return self._cs

    def _frame(self, obs: dict[str, Any]) -> dict[str, Any]:
        g = np.asarray(obs["robot"], dtype=np.float64)
        norm = float(np.hypot(g[0], g[1]))
        c, s = (g[0] / norm, g[1] / norm) if norm > 1e-9 else (1.0, 0.0)
        self._cs = (c, s)
        out = dict(obs)
        r = g.copy()
        for i in (0, 3, 5):
            r[i:i + 2] = _rotate_pairs(g[i:i + 2], c, -s)
        out["robot"] = r
        for key in self.PAIR_KEYS:
            if key in obs:
                out[key] = _rotate_pairs(np.asarray(obs[key], np.float64), c, -s)
        for key, val in out.items():  # back to the Box dtype and bounds (np.clip's values)
            low, high, dtype = self._boxes[key]
            out[key] = np.minimum(np.maximum(val, low), high).astype(dtype)
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset and rotate the first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        return self._frame(obs), info

    def step(self, action: Any):
        """Rotate the action to the world frame, step, rotate the observation."""
        a = np.asarray(action, dtype=np.float64).reshape(2)
        if not np.all(np.isfinite(a)):
            raise ValueError("action has NaN or inf")
        n = float(np.hypot(a[0], a[1]))
        if n > 1.0:
            a = a / n
        c, s = self._cs
        world = np.array([c * a[0] - s * a[1], s * a[0] + c * a[1]], dtype=np.float32)
        obs, reward, terminated, truncated, info = self.env.step(world)
        return self._frame(obs), reward, terminated, truncated, info


def closest_approach(
    traj: np.ndarray, robot_vel: np.ndarray, times: np.ndarray, contact: float,
    moved: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted closest approach of a robot moving at ``robot_vel`` to forecast trajectories.

    Args:
        traj: forecast positions relative to the robot's current position [m], (..., H + 1, 2)
            (the first point is now).
        robot_vel: the robot's velocity over the look-ahead [m/s], (2,).
        times: times of the points after now [s], (H + 1,) (the first is 0).
        contact: robot + pedestrian radius [m].
        moved: ``robot_vel`` already holds the robot's displacement at each time
            ((..., H + 1, 2), broadcasting against ``traj``) instead of a velocity.

    Returns:
        The smallest surface gap [m] (negative: predicted overlap) and its time [s], both (...).
    """
    rel = traj - (robot_vel if moved else times[:, None] * np.asarray(robot_vel, np.float64))
    sq = rel * rel
    gap = np.sqrt(sq[..., 0] + sq[..., 1]) - contact  # (..., H + 1)
    idx = np.argmin(gap, axis=-1)
    return np.take_along_axis(gap, idx[..., None], -1)[..., 0], times[idx]


class ForecastFeatures(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Adds ``forecast_approach``: per forecast trajectory, the predicted closest approach.

    For every pedestrian slot k and intention trajectory n of the forecast, two robot
    motions over the forecast horizon: keeping its current velocity, and heading straight to
    the goal at full speed. For each, the smallest predicted surface gap (clipped to
    [-1, ``max_gap``] m, divided by ``max_gap``) and the time it happens (divided by the
    horizon): 4 numbers per trajectory, 0 for absent slots and zero-probability
    trajectories. A policy reads "this pedestrian will cut my path to the goal in 1.5 s"
    directly instead of having to compute it from 16 coordinates (the "predicted closest
    approach" features of the forecast-aware crowd-navigation literature). Distances and
    times do not depend on the frame, so this can sit under or over ``GoalFrame``.

    Args:
        env: a forum env (or wrapper) with ``forecast`` and ``forecast_prob`` entries.
        max_gap: [m] gaps beyond this are clipped (and count as "far").
    """

    def __init__(self, env: gym.Env, max_gap: float = 5.0) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, max_gap=max_gap)
        super().__init__(env)
        u = env.unwrapped
        sp = dict(env.observation_space.spaces)
        if "forecast" not in sp:
            raise ValueError("forecast_features needs a forecast in the observation "
                             "(observation.predictor other than 'none')")
        cfg = u.config["observation"]
        self.k, self.n, self.h = int(cfg["k_nearest"]), int(cfg["top_n"]), int(cfg["n_points"])
        self.times = np.concatenate([[0.0], (u.spec_f.sub + 1) * u.dt]).astype(np.float64)
        self.v_max, self.contact = float(u.v_max), float(u.r_robot + u.r_ped)
        self.max_gap = float(max_gap)
        sp["forecast_approach"] = spaces.Box(-1.0, 1.0, (self.k * self.n * 4,), np.float32)
        self.observation_space = spaces.Dict(sp)

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        """The observation with ``forecast_approach`` (K * N * 4,) added."""
        robot = np.asarray(observation["robot"], np.float64)
        goal, vel = robot[:2], robot[3:5]
        dist = float(np.hypot(*goal))
        to_goal = goal / dist * self.v_max if dist > 1e-9 else np.zeros(2)
        now = np.asarray(observation["pedestrians"], np.float64).reshape(self.k, 1, 1, 4)[..., :2]
        f = np.asarray(observation["forecast"], np.float64).reshape(self.k, self.n, self.h, 2)
        traj = np.concatenate([np.broadcast_to(now, (self.k, self.n, 1, 2)), f], axis=2)
        # both robot motions at once: (2, K, N, H + 1, 2)
        motion = self.times[:, None] * np.stack([vel, to_goal])[:, None, None, None]
        gap, when = closest_approach(traj, motion, self.times, self.contact, moved=True)
        out = np.empty((self.k, self.n, 4))
        out[..., 0::2] = np.moveaxis(np.clip(gap, -1.0, self.max_gap) / self.max_gap, 0, -1)
        out[..., 1::2] = np.moveaxis(when / self.times[-1], 0, -1)
        live = (np.asarray(observation["forecast_prob"]).reshape(self.k, self.n) > 0)
        live &= np.asarray(observation["pedestrians_mask"]).reshape(self.k, 1) > 0.5
        out *= live[..., None]
        return dict(observation, forecast_approach=out.astype(np.float32).ravel())


class PlannerCosts(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds ``planner_costs``: the planner's predicted risk of candidate velocities.

    For C = 1 + ``n_headings`` x len(``speeds``) candidate velocities (stopping, then evenly
    spaced headings starting at the goal direction, at each speed), the two forecast terms of
    :meth:`agents.planner.MPCPlanner.costs` against the full forecast: the expected
    discounted collision risk and the proximity cost, each clipped to [0, 2] and halved.
    The policy reads "going this way collides in 1 s with probability 0.7" directly, which
    the MPC planner computes but a policy would have to learn from coordinates. The
    candidates are in the goal-aligned frame whatever the wrappers above do (the first
    heading is the goal's), so ``GoalFrame`` leaves the entry as it is.

    Args:
        env: a forum env (or wrapper) with the env's own forecast entries (sits where
            :class:`ForecastFeatures` does).
        n_headings: candidate headings.
        speeds: candidate speeds as fractions of v_max.
    """

    #: the entry this wrapper adds
    key = "planner_costs"

    def __init__(self, env: gym.Env, n_headings: int = 16,
                 speeds: Sequence[float] = (0.5, 1.0)) -> None:
        from crowdnav_mif.agents.planner import MPCPlanner

        gym.utils.RecordConstructorArgs.__init__(self, n_headings=n_headings, speeds=speeds)
        super().__init__(env)
        # one planner, both forecast terms from one evaluation of the distances
        self.planner = MPCPlanner(w_collision=1.0, w_proximity=1.0, w_progress=0.0,
                                  w_smooth=0.0, n_headings=n_headings, speeds=tuple(speeds))
        self.c = 1 + int(n_headings) * len(speeds)
        sp = dict(env.observation_space.spaces)
        if self.key in sp:
            raise ValueError(f"{type(self).__name__}: the observation already has '{self.key}'")
        sp[self.key] = spaces.Box(0.0, 1.0, (2 * self.c,), np.float32)
        self.observation_space = spaces.Dict(sp)

    def _futures(self, obs: dict[str, Any], pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pedestrians' trajectories the costs are computed against: the forecast's."""
        return self.planner.futures(obs)

    def _costs(self, obs: dict[str, Any]) -> dict[str, Any]:
        goal = np.asarray(obs["robot"][:2], float)
        pos = np.asarray(self.env.unwrapped.scene().robot_pos, float)
        cands = self.planner.candidates(goal)[: self.c]  # without the "previous velocity" one
        _, risk, prox = self.planner.cost_terms(cands, goal, pos, *self._futures(obs, pos))
        if risk is None:  # nobody within reach: no risk, no proximity cost
            return dict(obs, **{self.key: np.zeros(2 * self.c, np.float32)})
        costs = np.clip(np.concatenate([risk, prox]), 0.0, 2.0) / 2.0
        return dict(obs, **{self.key: costs.astype(np.float32)})

    def _reset_planner(self) -> None:
        self.planner.reset(self.env)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset; the planner reads the forecast layout."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_planner()
        return self._costs(obs), info

    def step(self, action: Any):
        """Step; costs of the next observation."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._costs(obs), reward, terminated, truncated, info


class PrivilegedCosts(PlannerCosts):
    """Adds ``privileged_costs``: :class:`PlannerCosts`' two terms against the true future.

    The same candidate velocities and terms, computed from the recorded future of the
    observation's pedestrians (``env.unwrapped.true_future()``, what the oracle predictor
    would forecast) instead of the observation's forecast. It is information the robot
    cannot have: only a privileged critic may read it (``privileged_critic`` in an agent
    config; :class:`agents.features.PrivilegedCriticPolicy`, whose actor never sees this
    entry). It needs no forecast module in the observation.

    Args:
        env: a forum env (or wrapper) with the ``pedestrians`` module.
        n_headings: candidate headings.
        speeds: candidate speeds as fractions of v_max.
    """

    key = "privileged_costs"

    def _reset_planner(self) -> None:
        self.planner.reset(self.env, truth=True)

    def _futures(self, obs: dict[str, Any], pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.planner.futures(true_forecast(self.env, obs, pos, self.planner.f_shape))


def true_forecast(env: gym.Env, obs: dict[str, Any], pos: np.ndarray,
                  shape: tuple[int, ...]) -> dict[str, Any]:
    """``obs`` with its forecast entries replaced by the recorded future (privileged).

    What the oracle predictor would put in the observation, in the layout of an
    :class:`agents.planner.MPCPlanner` reset with ``truth=True`` (``shape`` its
    ``f_shape``: K slots x 1 trajectory x H points): ``forecast`` relative to the robot at
    ``pos``, ``forecast_prob`` 1 for each present slot. For privileged learners only (a
    critic's features, an expert's labels), never for an action at test time.
    """
    truth = env.unwrapped.true_future()
    k, _, h, _ = shape
    n = len(truth.traj)
    traj = np.zeros((k, 1, h, 2), np.float32)
    prob = np.zeros((k, 1), np.float32)
    traj[:n, 0] = truth.traj[:, 0] - np.asarray(pos, np.float32)
    prob[:n, 0] = 1.0
    return dict(obs, forecast=traj, forecast_prob=prob)
