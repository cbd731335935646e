"""A forecast-driven sampling MPC planner: the navigator that uses predictions directly.

Each action step the planner scores a fixed set of candidate robot velocities, each held
for the look-ahead ``horizon_s``, against the pedestrians' forecast trajectories and takes
the cheapest (receding horizon: re-planned every action step). The forecasts are the env's
own *forecast observation* of whatever predictor the env is configured with
(``observation.predictor``), so the planner's view of the crowd is exactly what a learned
policy would see:

- ``none``: no forecast in the observation; the ``pedestrians`` entries are held at their
  current positions over the look-ahead.
- any predictor (``cv``, ``lm``, ``lstm``, ``mif-ilm``, ``mif-wlstm``, ``oracle``):
  ``forecast`` (K, N, H, 2) relative positions at the H horizon points, with
  ``forecast_prob`` (K, N); linearly interpolated in time from the current position
  (``pedestrians``) through the H points onto the plan grid.

Cost of candidate velocity v (all terms dimensionless, lower is better)::

    J(v) = w_collision * sum_{k,n} p_kn * hit_kn(v) * exp(-t_kn(v) / tau)
         + w_proximity * sum_{k,n} p_kn * mean_t max(0, 1 - gap_kn(v, t) / comfort)
         - w_progress * (|g| - min_t |g - x_v(t)|) / (v_max * horizon_s)
         + w_smooth * |v - v_prev|^2 / v_max^2

where hit_kn says trajectory n of pedestrian k comes within ``margin`` of the robot's
surface (centre distance < r_robot + r_ped + margin) at some plan time before the robot
reaches the goal, t_kn is the first such time, p_kn the trajectory's probability (the
probabilities of one pedestrian renormalised to sum to 1; ``mode_weights`` "uniform" weighs
its stored trajectories alike, "top1" keeps the most probable alone), x_v(t) the robot's position
(clipped onto the floor, as the env does) and g the goal. The first term is the expected
number of pedestrians hit, discounted by how soon; the second keeps a ``comfort`` distance
where no contact is predicted (and tells directions apart when one already is); the third
is the progress to the goal over the look-ahead; the last one penalises changes of velocity.

Candidates: stop, and ``n_headings`` headings (the first toward the goal) x ``speeds``
(fractions of v_max), plus the previous velocity. The (candidates x trajectories x plan
times) distances, about 118k at 10 pedestrians x 3 trajectories x 40 plan times (4 s) x 98
candidates, are one compiled loop (:mod:`agents.contact_kernel`, numba; bit for bit the
numpy formulation it replaced, with a broad phase that skips blocks of plan times too far
apart to count), 0.77 ms per decision against 3.13 ms for numpy
(``scripts/bench/bench_planner.py``; budget 2 ms). A torch sampler such as
``pytorch-mppi`` would buy nothing here: its iterative importance sampling over action
sequences needs tens of samples x iterations per decision plus torch's per-call overhead
(tens of microseconds per op on CPU), and the forecast is a fixed set of trajectories, not a
differentiable dynamics model that MPPI's rollouts would need.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from crowdnav_mif.agents.contact_kernel import contact_terms
from crowdnav_mif.agents.schema import PlannerConfig

from crowdnav_mif.schema import defaults, validate


class MPCPlanner:
    """Sampling MPC over constant-velocity candidates against forecast trajectories.

    Args:
        **config: :class:`agents.schema.PlannerConfig` keys (defaults, units and ranges
            there): ``horizon_s``, ``plan_dt``, ``n_headings``, ``speeds``, ``margin``,
            ``tau``, ``comfort``, ``w_collision``, ``w_proximity``, ``w_progress``,
            ``w_smooth``, ``mode_weights``. An unknown key or a bad value raises ConfigError
            naming it.
    """

    name = "mpc"

    def __init__(self, **config: Any) -> None:
        c = validate(PlannerConfig, config, where="mpc planner config")
        self.horizon_s, self.plan_dt = c["horizon_s"], c["plan_dt"]
        self.n_headings, self.speeds = c["n_headings"], np.asarray(c["speeds"], float)
        self.margin, self.tau, self.comfort = c["margin"], c["tau"], c["comfort"]
        self.w = (c["w_collision"], c["w_proximity"], c["w_progress"], c["w_smooth"])
        self.mode_weights = c["mode_weights"]
        self.prev = np.zeros(2)

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The defaults (:class:`agents.schema.PlannerConfig`), as JSON-able values.

        A benchmark cell stores them resolved, so a changed default gives a new cell key
        instead of reusing stale results. Keys added later
        (``PlannerConfig.KEYLESS_AT_DEFAULT``) are left out while at their default, so the
        cells stored before them keep their keys.
        """
        out = defaults(PlannerConfig)
        for k in PlannerConfig.KEYLESS_AT_DEFAULT:
            if out[k] == PlannerConfig.model_fields[k].default:
                del out[k]
        return out

    # --- policy protocol ----------------------------------------------------------------

    def reset(self, env: gym.Env, truth: bool = False) -> None:
        """Read the env's forecast layout and constants; forget the previous velocity.

        With ``truth`` the planner is laid out for the env's true future
        (``env.unwrapped.true_future()``: one trajectory per pedestrian slot at the env's
        forecast points), whatever forecast the observation holds, if any.
        """
        u = env.unwrapped
        shapes = u.builder.shapes
        if "pedestrians" not in shapes:
            raise ValueError("mpc needs the 'pedestrians' observation module")
        self.predictor = str(u.config["observation"]["predictor"])
        shape = shapes.get("forecast")
        if truth:
            shape = (int(shapes["pedestrians"][0]), 1, int(u.spec_f.n_points), 2)
        knots = (u.spec_f.sub + 1) * u.dt if shape is not None else None
        self.setup(int(shapes["pedestrians"][0]), shape, knots,
                   float(u.v_max), float(u.config["goal_tolerance"]),
                   float(u.r_robot + u.r_ped), u.scene().bounds, float(u.r_robot),
                   float(u.dt_action))

    def setup(
        self, k: int, forecast_shape: tuple[int, ...] | None, knot_times: np.ndarray | None,
        v_max: float, goal_tolerance: float, contact: float,
        bounds: tuple[float, float, float, float], robot_radius: float,
        dt_action: float = 0.2,
    ) -> None:
        """Configure the planner without an env (what :meth:`reset` reads from it).

        Args:
            k: pedestrian slots K of the observation.
            forecast_shape: (K, N, H, 2) of the ``forecast`` entry, None without forecasts.
            knot_times: times of the H forecast points after now [s], (H,).
            v_max: robot speed limit [m/s].
            goal_tolerance: success radius [m].
            contact: robot + pedestrian radius [m].
            bounds: floor (x_min, y_min, x_max, y_max) [m].
            robot_radius: [m] (the robot's centre stays this far inside the floor).
            dt_action: seconds one action lasts [s] (the last step slows to stop at the goal).
        """
        self.k, self.f_shape = int(k), forecast_shape
        self.uses_forecast = forecast_shape is not None
        horizon = self.horizon_s
        if self.uses_forecast:
            knots = np.concatenate([[0.0], np.asarray(knot_times, float)])
            horizon = min(horizon, float(knots[-1]))
            eye = np.eye(len(knots))  # linear interpolation weights from now + H points
        self.times = np.arange(1, int(round(horizon / self.plan_dt)) + 1) * self.plan_dt
        if self.uses_forecast:
            self.interp = np.stack([np.interp(self.times, knots, eye[i])
                                    for i in range(len(knots))], axis=1)  # (J, H + 1)
        self.v_max, self.tol, self.contact = float(v_max), float(goal_tolerance), float(contact)
        self.dt_action = float(dt_action)
        self.lo = np.asarray(bounds[:2], float) + robot_radius
        self.hi = np.asarray(bounds[2:], float) - robot_radius
        self.prev = np.zeros(2)

    def act(self, obs: dict[str, np.ndarray], env: gym.Env) -> np.ndarray:
        """Plan a world velocity and turn it into an action."""
        u = env.unwrapped
        v = self.plan(obs, np.asarray(u.scene().robot_pos, float))
        return np.asarray(u.velocity_to_action(v), dtype=np.float32)

    # --- planning -----------------------------------------------------------------------

    def futures(self, obs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Pedestrian trajectories on the plan grid relative to the robot and their weights.

        Returns:
            positions (M, J, 2) [m] at :attr:`times`, weights (M,) (one pedestrian's
            trajectories sum to 1).
        """
        peds = obs["pedestrians"].reshape(self.k, 4)
        present = obs["pedestrians_mask"] > 0.5
        now = peds[present, :2].astype(float)
        if not self.uses_forecast:
            return np.repeat(now[:, None], len(self.times), axis=1), np.ones(len(now))
        k, n, h, _ = self.f_shape
        traj = obs["forecast"].reshape(k, n, h, 2)[present].astype(float)  # (m, N, H, 2)
        prob = obs["forecast_prob"].reshape(k, n)[present].astype(float)
        total = prob.sum(1, keepdims=True)
        lone = total[:, 0] <= 0  # no forecast for a present pedestrian: hold it in place
        prob[lone, 0], total[lone] = 1.0, 1.0
        traj[lone, 0] = now[lone, None]
        knots = np.concatenate([np.broadcast_to(now[:, None, None], traj[:, :, :1].shape),
                                traj], axis=2)  # (m, N, H + 1, 2)
        if self.mode_weights == "top1":  # the most probable trajectory, alone
            prob = np.where(np.arange(n)[None] == np.argmax(prob, 1)[:, None], 1.0, 0.0)
            total = np.ones_like(total)
        elif self.mode_weights == "uniform":  # every stored trajectory alike
            prob = (prob > 0).astype(float)
            total = prob.sum(1, keepdims=True)
        keep = prob > 0
        pos = np.einsum("jh,mhd->mjd", self.interp, knots[keep])
        return pos, (prob / total)[keep]

    def candidates(self, goal: np.ndarray) -> np.ndarray:
        """Candidate velocities [m/s], (C, 2): stop, headings x speeds, previous."""
        base = math.atan2(goal[1], goal[0])
        ang = base + 2 * math.pi * np.arange(self.n_headings) / self.n_headings
        dirs = np.stack([np.cos(ang), np.sin(ang)], 1)
        v = (self.speeds[:, None, None] * self.v_max * dirs[None]).reshape(-1, 2)
        return np.concatenate([np.zeros((1, 2)), v, self.prev[None]])

    def plan(self, obs: dict[str, np.ndarray], robot_pos: np.ndarray) -> np.ndarray:
        """The velocity [m/s], (2,), of least expected cost."""
        goal = obs["robot"][:2].astype(float)
        cands = self.candidates(goal)
        cost = self.costs(cands, goal, robot_pos, *self.futures(obs))
        best = cands[int(np.argmin(cost))]
        dist = float(np.hypot(*goal))
        speed = float(np.hypot(*best))
        if speed > 1e-9 and dist < speed * self.dt_action:  # do not overshoot the goal
            best = best / speed * (dist / self.dt_action)
        self.prev = best.copy()
        return best

    def costs(
        self, cands: np.ndarray, goal: np.ndarray, robot_pos: np.ndarray, peds: np.ndarray,
        weights: np.ndarray,
    ) -> np.ndarray:
        """Expected cost of each candidate (module docstring), (C,).

        Args:
            cands: velocities (C, 2) [m/s].
            goal: goal relative to the robot (2,) [m].
            robot_pos: absolute robot position (2,) [m] (for the floor bounds).
            peds: pedestrian trajectories (M, J, 2) relative to the robot [m].
            weights: their probabilities (M,).
        """
        w_col, w_prox = self.w[:2]
        cost, risk, prox = self.cost_terms(cands, goal, robot_pos, peds, weights)
        if risk is None:
            return cost
        return cost + w_col * risk + w_prox * prox

    def cost_terms(
        self, cands: np.ndarray, goal: np.ndarray, robot_pos: np.ndarray, peds: np.ndarray,
        weights: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The terms of :meth:`costs` apart, from one evaluation of the distances.

        Returns:
            the weighted progress and smoothness terms (C,), then the unweighted expected
            collision risk and proximity cost (C,) each, both None when no pedestrian can
            be reached within the look-ahead (both are then 0).
        """
        w_prog, w_smooth = self.w[2:]
        t = self.times
        # x and y apart: numpy loops over a trailing axis of 2 slowly (an inner loop per pair)
        (rx, ry), (gx, gy) = robot_pos, goal
        px = np.clip(rx + cands[:, 0, None] * t, self.lo[0], self.hi[0]) - rx  # (C, J)
        py = np.clip(ry + cands[:, 1, None] * t, self.lo[1], self.hi[1]) - ry
        to_goal = np.hypot(gx - px, gy - py)  # (C, J)
        progress = (np.hypot(gx, gy) - to_goal.min(1)) / (self.v_max * t[-1])
        cost = -w_prog * progress + w_smooth * ((cands - self.prev) ** 2).sum(1) / self.v_max**2
        if len(peds) == 0:
            return cost, None, None
        reach = self.contact + self.margin + self.v_max * t[-1]
        near = np.hypot(peds[..., 0], peds[..., 1]).min(1) < reach  # others cannot be reached
        if not near.any():
            return cost, None, None
        peds, weights = peds[near].astype(np.float32), weights[near]
        arrived = np.maximum.accumulate(to_goal < self.tol, axis=1)  # the episode is over
        # one compiled loop over (candidate, trajectory, plan time): agents.contact_kernel
        first, prox = contact_terms(
            px.astype(np.float32), py.astype(np.float32),
            np.ascontiguousarray(peds[..., 0]), np.ascontiguousarray(peds[..., 1]),
            arrived, t, np.float32(self.contact), np.float32(self.margin),
            np.float32(-1.0 / self.comfort))
        risk = np.exp(-first / self.tau) @ weights
        prox = prox @ weights / len(t)
        return cost, risk, prox
