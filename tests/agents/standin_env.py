"""A tiny stand-in for the forum env with the same contract (docs/env.md).

Robot on a 12 m x 8 m floor from the left to a goal on the right; pedestrians walk straight
across at constant velocity. Dict observation, Box(-1, 1) holonomic action, ``scene()``,
``velocity_to_action()``, the episode-end info keys. Importing the module registers
``StandIn-v0``, so ``gym.make("standin_env:StandIn-v0")`` works in worker processes that
have this folder on ``PYTHONPATH``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

#: this folder (put on PYTHONPATH for spawned workers) and the stand-in env id
HERE = Path(__file__).resolve().parent
STANDIN = "standin_env:StandIn-v0"


@dataclass
class Scene:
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


class StandInEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, config: dict[str, Any] | None = None, render_mode: str | None = None):
        cfg = {"split": "train", "density": 1, "action_type": "holonomic",
               "observation": {"predictor": "none"}, "max_steps": 40}
        for k, v in (config or {}).items():
            if k not in cfg:
                raise ValueError(f"unknown key '{k}'")
            cfg[k] = v
        self.cfg = cfg
        self.render_mode = render_mode
        self.k = 3
        self.dt, self.v_max, self.r = 0.5, 1.2, 0.3
        obs = {"robot": spaces.Box(-20, 20, (4,), np.float32),
               "pedestrians": spaces.Box(-20, 20, (self.k * 4,), np.float32),
               "pedestrians_mask": spaces.Box(0, 1, (self.k,), np.float32)}
        if cfg["observation"].get("predictor", "none") != "none":
            obs["forecast"] = spaces.Box(-50, 50, (self.k * 2,), np.float32)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)

    def scene(self) -> Scene:
        return Scene(self.pos.copy(), self.vel.copy(), 0.0, self.goal.copy(), self.r,
                     self.v_max, self.dt, self.ped_pos.copy(), self.ped_vel.copy(), self.r,
                     (0.0, 12.0, 0.0, 8.0))

    def set_density(self, density: int) -> None:
        self.cfg["density"] = int(density)

    def velocity_to_action(self, v: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(v, float) / self.v_max, -1, 1).astype(np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        rel = self.ped_pos - self.pos
        order = np.argsort(np.linalg.norm(rel, axis=1))[: self.k]
        peds = np.concatenate([rel[order], self.ped_vel[order]], axis=1).ravel()
        out = {"robot": np.concatenate([self.goal - self.pos, self.vel]).astype(np.float32),
               "pedestrians": np.clip(peds, -20, 20).astype(np.float32),
               "pedestrians_mask": np.ones(self.k, np.float32)}
        if "forecast" in self.observation_space.spaces:
            out["forecast"] = np.clip(rel[order] + 2 * self.ped_vel[order], -50, 50).astype(
                np.float32).ravel()
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        rng = self.np_random
        self.pos = np.array([1.0, rng.uniform(2, 6)])
        self.vel = np.zeros(2)
        self.goal = np.array([11.0, rng.uniform(2, 6)])
        n = 3 * int(self.cfg["density"]) + (1 if self.cfg["split"] == "test" else 0)
        self.ped_pos = np.stack([rng.uniform(3, 9, n), rng.choice([-1.0, 9.0], n)], axis=1)
        self.ped_vel = np.stack([np.zeros(n), np.where(self.ped_pos[:, 1] < 0, 1.0, -1.0)], 1)
        self.t, self.path, self.min_d, self.intr = 0, 0.0, math.inf, 0
        return self._obs(), {}

    def step(self, action):
        a = np.asarray(action, float)
        if not np.all(np.isfinite(a)):
            raise ValueError("action has NaN or inf")
        self.vel = np.clip(a, -1, 1) * self.v_max
        old = self.pos.copy()
        self.pos = np.clip(self.pos + self.vel * self.dt, 0, [12, 8])
        self.ped_pos = self.ped_pos + self.ped_vel * self.dt
        self.path += float(np.linalg.norm(self.pos - old))
        self.t += 1
        gaps = np.linalg.norm(self.ped_pos - self.pos, axis=1) - 2 * self.r
        gap = float(gaps.min()) if gaps.size else math.inf
        self.min_d = min(self.min_d, gap)
        self.intr += int(gap < 0.25)
        dist = float(np.linalg.norm(self.goal - self.pos))
        success, collision = dist < 0.5, gap < 0.0
        progress = float(np.linalg.norm(self.goal - old)) - dist
        rewards = {"success": 10.0 * success, "collision": -20.0 * collision,
                   "progress": progress}
        terminated = success or collision
        truncated = (not terminated) and self.t >= int(self.cfg["max_steps"])
        info: dict[str, Any] = {"rewards": rewards}
        if terminated or truncated:
            info.update(success=success, collision=collision, timeout=truncated,
                        time_to_goal=self.t * self.dt if success else math.nan,
                        path_length=self.path, min_distance=self.min_d,
                        intrusion_ratio=self.intr / self.t, mean_jerk=0.0)
        return self._obs(), float(sum(rewards.values())), terminated, truncated, info

    def render(self):
        img = np.full((80, 120, 3), 255, np.uint8)
        x, y = (self.pos * 10).astype(int)
        img[max(0, 79 - y - 2): 80 - y + 2, max(0, x - 2): x + 3] = (0, 0, 255)
        return img


if "StandIn-v0" not in gym.registry:
    gym.register(id="StandIn-v0", entry_point=StandInEnv)


def for_standin(cfg: dict[str, Any]) -> dict[str, Any]:
    """A shipped forum agent config made to fit the stand-in, in place (and returned).

    The stand-in has no reward config, forecast probabilities or belief: the forum-only
    agent-side options (forecast subset and features, dropped entries, goal frame, residual)
    and ``env.rewards`` go; the policy is SB3's flat extractor, as CI-sized runs need.
    """
    cfg.update(forecast_subset={}, drop_observations=[], goal_frame=False,
               forecast_features=False, residual={}, features={"type": "flat", "kwargs": {}})
    cfg["env"].pop("rewards", None)
    return cfg
