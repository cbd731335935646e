"""Non-learned baseline policies, reading the world through ``env.unwrapped.scene()``.

- ``random``: uniform random actions from a generator re-seeded at every reset (so an
  episode seed gives the same episode every time).
- ``stay``: never moves (the floor of the benchmark: every collision it has is a pedestrian
  walking into it).
- ``straight``: head for the goal at full speed, ignoring everyone.
- ``mpc``: the forecast-driven sampling MPC planner of :mod:`agents.planner`, reading the
  forecast observation of whatever predictor the env is configured with.
- ``orca``: ORCA (van den Berg et al., "Reciprocal n-body collision avoidance", ISRR 2011)
  through the ``pyrvo`` binding of the RVO2 library. Replayed pedestrians do not react,
  so the robot cannot count on the half of the avoidance ORCA assigns to them; the
  ``safety_margin`` inflates the pedestrians' radii to compensate.

(pysocialforce, the other maintained option, was tried: its numba JIT costs seconds per
process and its default parameters left the robot stalled, so ORCA is the reactive baseline.)

All turn a desired world-frame velocity into an action with
``env.unwrapped.velocity_to_action(v)``, so they work for both action types.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np


def _goal_velocity(scene: Any, speed: float | None = None) -> np.ndarray:
    """Full-speed velocity toward the goal [m/s], slowed so one action does not overshoot."""
    delta = np.asarray(scene.goal, float) - np.asarray(scene.robot_pos, float)
    dist = float(np.linalg.norm(delta))
    if dist < 1e-9:
        return np.zeros(2)
    v = float(scene.v_max if speed is None else speed)
    v = min(v, dist / float(scene.dt_action))
    return delta / dist * v


class Stay:
    """Never move: the zero action (zero velocity for both action types)."""

    name = "stay"

    def reset(self, env: gym.Env) -> None:
        """Stateless."""

    def act(self, obs: Any, env: gym.Env) -> np.ndarray:
        """The zero action."""
        return np.zeros(2, dtype=np.float32)


class RandomPolicy:
    """Uniform random actions in [-1, 1]^2, re-seeded with ``seed`` at every reset."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    def reset(self, env: gym.Env) -> None:
        """Restart the generator."""
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs: Any, env: gym.Env) -> np.ndarray:
        """A uniform random action."""
        return self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)


class StraightToGoal:
    """Head straight for the goal at ``v_max``."""

    name = "straight"

    def reset(self, env: gym.Env) -> None:
        """Stateless."""

    def act(self, obs: Any, env: gym.Env) -> np.ndarray:
        """Full speed toward the goal."""
        u = env.unwrapped
        return np.asarray(u.velocity_to_action(_goal_velocity(u.scene())), dtype=np.float32)


class ORCAPolicy:
    """ORCA among the pedestrians seen in the scene (pyrvo / RVO2).

    Args:
        time_horizon: [s] how far ahead ORCA guarantees collision freedom.
        neighbor_dist: [m] pedestrians further away are ignored.
        max_neighbors: at most this many nearest pedestrians.
        safety_margin: [m] added to the pedestrians' radius.
    """

    name = "orca"

    def __init__(
        self, time_horizon: float = 2.0, neighbor_dist: float = 8.0, max_neighbors: int = 10,
        safety_margin: float = 0.1,
    ) -> None:
        import pyrvo  # noqa: F401  (fail at construction when the binding is missing)

        self.time_horizon = float(time_horizon)
        self.neighbor_dist = float(neighbor_dist)
        self.max_neighbors = int(max_neighbors)
        self.safety_margin = float(safety_margin)

    def reset(self, env: gym.Env) -> None:
        """Stateless: the simulator is rebuilt each step from the scene."""

    def velocity(self, scene: Any) -> np.ndarray:
        """The ORCA velocity [m/s] of the robot for one action step."""
        import pyrvo

        dt = float(scene.dt_action)
        sim = pyrvo.RVOSimulator()
        sim.set_time_step(dt)
        r_args = (self.neighbor_dist, self.max_neighbors, self.time_horizon,
                  self.time_horizon)
        robot = sim.add_agent(
            tuple(map(float, scene.robot_pos)), *r_args, float(scene.robot_radius),
            float(scene.v_max), tuple(map(float, scene.robot_vel)),
        )
        sim.set_agent_pref_velocity(robot, tuple(map(float, _goal_velocity(scene))))
        ped_r = float(scene.ped_radius) + self.safety_margin
        for p, v in zip(np.asarray(scene.ped_pos, float), np.asarray(scene.ped_vel, float),
                        strict=True):
            speed = float(np.linalg.norm(v))
            a = sim.add_agent(tuple(map(float, p)), *r_args, ped_r, speed + 1e-3,
                              tuple(map(float, v)))
            sim.set_agent_pref_velocity(a, tuple(map(float, v)))
        sim.do_step()
        out = sim.get_agent_velocity(robot)
        return np.array([out.x, out.y], dtype=float)

    def act(self, obs: Any, env: gym.Env) -> np.ndarray:
        """ORCA velocity turned into an action."""
        u = env.unwrapped
        return np.asarray(u.velocity_to_action(self.velocity(u.scene())), dtype=np.float32)


def _mpc(**kwargs: Any) -> Any:
    """The forecast-driven MPC planner (:mod:`agents.planner`), imported on use."""
    from crowdnav_mif.agents.planner import MPCPlanner

    return MPCPlanner(**kwargs)


#: baseline name -> factory (keyword arguments from the benchmark's policy config)
BASELINES: dict[str, Callable[..., Any]] = {
    "random": RandomPolicy,
    "stay": Stay,
    "straight": StraightToGoal,
    "orca": ORCAPolicy,
    "mpc": _mpc,
}


def make_baseline(name: str, **kwargs: Any) -> Any:
    """A baseline policy by name; raises ``ValueError`` naming the known ones."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline '{name}' (known: {', '.join(BASELINES)})")
    return BASELINES[name](**kwargs)
