"""Residual learning on the forecast-driven planner: PPO outputs a correction to its action.

DR-MPC (Han et al. 2024) and residual policy learning (Silver et al. 2018; Johannink et al.
2019) start from a controller that is already safe and let RL learn what it gets wrong,
which needs far fewer samples than learning navigation from scratch. Here the base
controller is :class:`agents.planner.MPCPlanner` on the env's own forecast observation (so
its predictor is the setup's predictor), and the policy's action ``a`` in Box(-1, 1)^2 is a
velocity correction::

    v = clip_norm(v_planner + scale * v_max * a, v_max)

PPO's Gaussian policy starts with a mean near 0, so the untrained residual policy acts as
the planner when evaluated deterministically. The planner's velocity (divided by v_max) is
added to the observation as ``planner_velocity`` so the policy knows what it corrects; the
``GoalFrame`` wrapper above rotates it with the other (x, y) pairs.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from crowdnav_mif.agents.planner import MPCPlanner
from gymnasium import spaces


class ResidualPlanner(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Actions are corrections to the MPC planner's velocity (module docstring).

    Must wrap the env below any wrapper that changes the observation (the planner reads the
    env's full forecast entries).

    Args:
        env: a forum env with holonomic actions.
        scale: the correction's range as a fraction of v_max (|a| = 1 adds ``scale * v_max``).
        planner: keyword arguments of :class:`~agents.planner.MPCPlanner` (defaults: its own).
    """

    def __init__(self, env: gym.Env, scale: float = 0.5,
                 planner: Mapping[str, Any] | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, scale=scale, planner=planner)
        super().__init__(env)
        kind = env.unwrapped.config.get("action_type", "holonomic")
        if kind != "holonomic":
            raise ValueError(f"residual needs action_type 'holonomic', got '{kind}'")
        if not 0.0 < float(scale) <= 2.0:
            raise ValueError(f"residual.scale must be in (0, 2], got {scale!r}")
        self.scale = float(scale)
        self.planner = MPCPlanner(**dict(planner or {}))
        sp = dict(env.observation_space.spaces)
        sp["planner_velocity"] = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = spaces.Dict(sp)
        self._v_plan = np.zeros(2)

    @property
    def planned_velocity(self) -> np.ndarray:
        """The planner's velocity [m/s] for the latest observation, (2,)."""
        return self._v_plan.copy()

    def _with_plan(self, obs: dict[str, Any]) -> dict[str, Any]:
        u = self.env.unwrapped
        self._v_plan = self.planner.plan(obs, np.asarray(u.scene().robot_pos, float))
        return dict(obs, planner_velocity=np.clip(self._v_plan / u.v_max, -1, 1)
                    .astype(np.float32))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Reset the env and the planner; the observation carries the planner's velocity."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.planner.reset(self.env)
        return self._with_plan(obs), info

    def step(self, action: Any):
        """Apply planner velocity + correction; the next observation carries the next plan."""
        a = np.asarray(action, np.float64).reshape(2)
        if not np.all(np.isfinite(a)):
            raise ValueError("action has NaN or inf")
        u = self.env.unwrapped
        v = self._v_plan + self.scale * u.v_max * np.clip(a, -1.0, 1.0)
        speed = float(np.hypot(*v))
        if speed > u.v_max:
            v = v / speed * u.v_max
        self.planner.prev = v.copy()  # the planner's smoothness term sees the applied velocity
        obs, reward, terminated, truncated, info = self.env.step(u.velocity_to_action(v))
        return self._with_plan(obs), reward, terminated, truncated, info
