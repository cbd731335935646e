"""Named reward terms (HighwayEnv style): raw values times config weights.

``info["rewards"]`` holds each weighted term; the step reward is their sum. Raw terms:

- ``success``: 1 on reaching the goal (weight +10).
- ``collision``: 1 on a robot-pedestrian contact (weight -20).
- ``discomfort``: sum over physics steps of ``max(0, d_c - gap) * dt`` [m s], gap = the
  surface distance to the nearest pedestrian, d_c = 0.25 m (weight -10).
- ``progress``: potential-based shaping ``gamma * phi(s') - phi(s)`` with
  ``phi = -distance to goal`` [m] (weight 1; gamma 1 by default, so it is the metres gained).
- ``forecast_intrusion``: the robot's constant-velocity path inside forecast pedestrian
  positions, ``sum_n,h p_n * decay^h * max(0, r_r + r_p - |x_r(h) - x_n(h)|)`` [m]
  (weight 0 by default: optional).
- ``prediction_intrusion``: CrowdNav++'s prediction-aware penalty (Liu et al. 2023): the
  robot's *current* position inside a pedestrian's *forecast* footprint at horizon point k
  (1-based) costs ``2^-(k+1)``, times the trajectory's probability; the worst intrusion of
  the step counts (:func:`prediction_intrusion`). Weight 0 by default; CrowdNav++ uses the
  collision penalty (-20).
- ``wall``: 1 when the robot touched a wall during the step (weight -0.1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from crowdnav_mif.schema import defaults

from .schema import RewardConfig


@dataclass
class StepOutcome:
    """What happened during one action step (inputs of the reward terms).

    Attributes:
        success, collision, wall: events of the step.
        discomfort: summed intrusion times dt [m s].
        dist_before, dist_after: robot-goal distance at the start and end [m].
        forecast_intrusion: the raw forecast-intrusion value [m] (0 when not computed).
    """

    success: bool
    collision: bool
    wall: bool
    discomfort: float
    dist_before: float
    dist_after: float
    forecast_intrusion: float = 0.0
    prediction_intrusion: float = 0.0


def default_reward_config() -> dict[str, Any]:
    """Default weights and parameters (:class:`envs.schema.RewardConfig`)."""
    return defaults(RewardConfig)


REWARD_TERMS: dict[str, Callable[[StepOutcome, dict[str, Any]], float]] = {
    "success": lambda o, c: float(o.success),
    "collision": lambda o, c: float(o.collision),
    "discomfort": lambda o, c: o.discomfort,
    "progress": lambda o, c: o.dist_before - c["progress_gamma"] * o.dist_after,
    "forecast_intrusion": lambda o, c: o.forecast_intrusion,
    "prediction_intrusion": lambda o, c: o.prediction_intrusion,
    "wall": lambda o, c: float(o.wall),
}


def compute_rewards(outcome: StepOutcome, config: dict[str, Any]) -> dict[str, float]:
    """Weighted terms, name -> value; the reward is their sum."""
    # "+ 0.0" turns the -0.0 of a negative weight times a zero term into 0.0
    return {name: float(config[name]) * f(outcome, config) + 0.0
            for name, f in REWARD_TERMS.items()}


def forecast_intrusion(
    robot_pos: np.ndarray,
    robot_vel: np.ndarray,
    traj: np.ndarray,
    prob: np.ndarray,
    times: np.ndarray,
    contact: float,
    decay: float,
) -> float:
    """Overlap of the robot's constant-velocity path with forecast pedestrian positions.

    Args:
        robot_pos: [m], (2,).
        robot_vel: [m/s], (2,).
        traj: forecast positions [m], (k, N, H, 2).
        prob: trajectory probabilities, (k, N).
        times: time of each horizon point [s], (H,).
        contact: robot radius + pedestrian radius [m].
        decay: weight factor per horizon point (later points count less).

    Returns:
        The probability- and decay-weighted overlap [m].
    """
    if traj.size == 0:
        return 0.0
    future = robot_pos + times[:, None] * robot_vel  # (H, 2)
    d = np.linalg.norm(traj - future, axis=-1)  # (k, N, H)
    overlap = np.maximum(contact - d, 0.0) * decay ** np.arange(len(times))
    return float((overlap.sum(-1) * prob).sum())


def prediction_intrusion(
    robot_pos: np.ndarray, traj: np.ndarray, prob: np.ndarray, contact: float
) -> float:
    """The worst probability-weighted intrusion of the robot into forecast footprints.

    CrowdNav++'s form: horizon point k = 1..H (1-based) of trajectory n of pedestrian i is
    intruded when ``|x_robot(t) - x^_{i,n}(t + k)| < contact``; its value is
    ``p_{i,n} * 2^-(k+1)``, so an intrusion one point ahead (0.25 at p = 1) outweighs a later
    one; the step's value is the maximum over i, n, k (0 without intrusion).

    Args:
        robot_pos: the robot's current position [m], (2,).
        traj: forecast positions [m], (k, N, H, 2) (padding has probability 0).
        prob: trajectory probabilities, (k, N).
        contact: robot radius + pedestrian radius [m].

    Returns:
        The value in [0, 0.25].
    """
    if traj.size == 0:
        return 0.0
    d = np.linalg.norm(traj - np.asarray(robot_pos, np.float64), axis=-1)  # (k, N, H)
    scale = 0.5 ** (np.arange(d.shape[-1]) + 2.0)  # 2^-(k+1) for k = 1..H
    val = (d < contact) * scale * np.asarray(prob, np.float64)[..., None]
    return float(val.max())
