"""Who caused a robot-pedestrian collision: an at-fault rule modelled on nuPlan's metric.

nuPlan's "at-fault collision" metric (Caesar et al., "nuPlan: A closed-loop ML-based planning
benchmark for autonomous vehicles", 2021; ``no_ego_at_fault_collisions`` in nuplan-devkit)
does not count collisions in which the ego vehicle was stopped or was hit from behind, and
counts the ones it drove into. Replayed pedestrians do not react to the robot, so without
such a rule a robot that never moves "collides" whenever a recorded pedestrian walks through
its spot. The rule here, judged at the contact step from the touched pedestrian:

1. ``appeared``: the pedestrian entered the tracked area less than ``APPEARED_S`` (1.0 s)
   before the contact (its track is younger than that): nobody could have seen it coming.
2. ``stopped``: the robot's speed is below ``STOPPED_SPEED`` (0.3 m/s): it was (nearly)
   standing, the pedestrian walked into it.
3. ``not_approaching``: the robot's own velocity component toward the pedestrian,
   ``v_robot . (p_ped - p_robot) / |p_ped - p_robot|``, is below ``APPROACH_SPEED``
   (0.3 m/s): the robot moved away from it or across its path, and the pedestrian reached
   it from behind or from the side (at 1.2 m/s, 0.3 m/s is a heading more than 75 degrees
   off the pedestrian's direction).
4. ``robot_drove_in``: otherwise: the robot moved toward the pedestrian at >= 0.3 m/s.
   At fault.

The rule is a pure function of the stored inputs (:func:`judge`), so benchmark records can be
re-judged offline with other thresholds. With several pedestrians touched in one step the
robot is at fault if it is at fault for any of them (:func:`judge_contacts`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

APPEARED_S = 1.0  # [s] a pedestrian tracked for less than this is "just appeared"
STOPPED_SPEED = 0.3  # [m/s] robot speed below which it counts as standing
APPROACH_SPEED = 0.3  # [m/s] robot velocity toward the pedestrian needed to be at fault

#: verdict reasons, in the order the rule tests them
REASONS: tuple[str, ...] = ("appeared", "stopped", "not_approaching", "robot_drove_in")


@dataclass(frozen=True)
class Attribution:
    """The verdict on one robot-pedestrian contact and its inputs.

    Attributes:
        at_fault: whether the robot caused the collision.
        reason: one of :data:`REASONS`.
        robot_speed: |v_robot| at contact [m/s].
        ped_age: time since the pedestrian's track began [s].
        robot_approach: v_robot . unit(p_ped - p_robot) [m/s]; > 0 toward the pedestrian.
        ped_approach: v_ped . unit(p_robot - p_ped) [m/s]; > 0 toward the robot.
        closing_speed: rate at which the centre distance shrinks, the sum of the two
            approaches [m/s].
        rel_vx, rel_vy: pedestrian velocity minus robot velocity [m/s].
    """

    at_fault: bool
    reason: str
    robot_speed: float
    ped_age: float
    robot_approach: float
    ped_approach: float
    closing_speed: float
    rel_vx: float
    rel_vy: float

    def as_info(self) -> dict[str, float | bool | str]:
        """The episode-end info entries: ``at_fault``, ``fault_reason``, ``contact_*``."""
        d = asdict(self)
        out: dict[str, float | bool | str] = {"at_fault": d.pop("at_fault"),
                                               "fault_reason": d.pop("reason")}
        out.update({f"contact_{k}": float(v) for k, v in d.items()})
        return out


#: info entries of an episode without a collision
NO_CONTACT: dict[str, float | bool | str] = {
    "at_fault": False, "fault_reason": "",
    **{f"contact_{k}": math.nan for k in (
        "robot_speed", "ped_age", "robot_approach", "ped_approach", "closing_speed",
        "rel_vx", "rel_vy")},
}


def judge(
    robot_speed: float, ped_age: float, robot_approach: float,
    appeared_s: float = APPEARED_S, stopped_speed: float = STOPPED_SPEED,
    approach_speed: float = APPROACH_SPEED,
) -> tuple[bool, str]:
    """The at-fault rule on its inputs (see the module docstring).

    Args:
        robot_speed: |v_robot| [m/s].
        ped_age: time since the pedestrian's track began [s].
        robot_approach: robot velocity toward the pedestrian [m/s] (> 0: toward it).
        appeared_s: younger pedestrians "just appeared" [s].
        stopped_speed: slower robots are "stopped" [m/s].
        approach_speed: a robot approaching slower is "not approaching" [m/s].

    Returns:
        (at_fault, reason).
    """
    if ped_age < appeared_s:
        return False, "appeared"
    if robot_speed < stopped_speed:
        return False, "stopped"
    if robot_approach < approach_speed:
        return False, "not_approaching"
    return True, "robot_drove_in"


def attribute(
    robot_pos: np.ndarray, robot_vel: np.ndarray, ped_pos: np.ndarray, ped_vel: np.ndarray,
    ped_age: float,
) -> Attribution:
    """Judge one contact from the robot's and the pedestrian's state at the contact step.

    Args:
        robot_pos: robot position [m], (2,).
        robot_vel: robot velocity [m/s], (2,).
        ped_pos: pedestrian position [m], (2,).
        ped_vel: pedestrian velocity [m/s], (2,).
        ped_age: time since the pedestrian's track began [s].
    """
    rp, rv = np.asarray(robot_pos, float), np.asarray(robot_vel, float)
    pp, pv = np.asarray(ped_pos, float), np.asarray(ped_vel, float)
    d = pp - rp
    dist = float(np.hypot(*d))
    u = d / dist if dist > 1e-9 else np.zeros(2)
    robot_app, ped_app = float(rv @ u), float(-(pv @ u))
    speed = float(np.hypot(*rv))
    at_fault, reason = judge(speed, float(ped_age), robot_app)
    rel = pv - rv
    return Attribution(at_fault, reason, speed, float(ped_age), robot_app, ped_app,
                       robot_app + ped_app, float(rel[0]), float(rel[1]))


def judge_contacts(contacts: Iterable[Attribution]) -> Attribution:
    """One verdict for several pedestrians touched at once: an at-fault one if any.

    Otherwise the one with the largest closing speed (the hardest hit).
    """
    items = list(contacts)
    if not items:
        raise ValueError("judge_contacts needs at least one contact")
    return max(items, key=lambda a: (a.at_fault, a.closing_speed))


def collision_info(
    scene: Any, touched: Iterable[int], track_start: np.ndarray, dt: float
) -> dict[str, float | bool | str]:
    """The episode-end attribution entries of a collision at the scene's step.

    Args:
        scene: the env's :class:`envs.crowdnav_env.Scene` at the contact step (its
            ``ped_ids`` are episode pedestrian indices).
        touched: episode indices of the pedestrians in contact.
        track_start: first step of each episode pedestrian's track relative to the episode
            start (negative: it began before), (n,).
        dt: physics step [s].

    Returns:
        :meth:`Attribution.as_info` of the verdict.
    """
    s = scene
    row = {int(i): r for r, i in enumerate(np.asarray(s.ped_ids).tolist())}
    t_step = round(float(s.time) / dt)
    verdicts = [
        attribute(s.robot_pos, s.robot_vel, s.ped_pos[row[i]], s.ped_vel[row[i]],
                  (t_step - int(track_start[i])) * dt)
        for i in touched if i in row
    ]
    return judge_contacts(verdicts).as_info() if verdicts else dict(NO_CONTACT)
