"""The pymunk world: floor walls, the robot and replayed pedestrians; contacts via handlers.

The robot is a dynamic circle driven by velocity commands; pedestrians are kinematic sensor
circles moved along their recorded paths (they do not react, so they never get pushed).
Contacts come from pymunk collision handlers (robot-pedestrian, robot-wall), not from
distance loops.

Speed: a kinematic body costs a Python attribute write per physics step, so only the
pedestrians that could reach the robot within the step are synchronised into the space (a
vectorised broad phase: centre distance minus both displacements below the contact
distance); the rest stay parked far away. The contact itself is still pymunk's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pymunk

ROBOT, PED, WALL = 1, 2, 3
_PARK = (-1.0e4, -1.0e4)  # [m] where unused pedestrian bodies wait
_WALL_RADIUS = 0.5  # [m] thick walls so that a fast robot cannot tunnel through


@dataclass(frozen=True)
class PedMotion:
    """Per-episode pedestrian motion, precomputed for every physics step t -> t + 1.

    Attributes:
        start: position at the start of the step [m], (T, n, 2); an entering pedestrian
            starts at its entry point; NaN if absent at t + 1.
        disp: displacement length over the step [m], (T, n); NaN if absent at t + 1.
        vel: kinematic velocity over the step [m/s], (T, n, 2).
    """

    start: np.ndarray
    disp: np.ndarray
    vel: np.ndarray

    @staticmethod
    def from_positions(pos: np.ndarray, dt: float) -> PedMotion:
        """From positions (T + 1, n, 2) with NaN where absent."""
        now, nxt = pos[:-1], pos[1:]
        start = np.where(np.isnan(now), nxt, now)
        start = np.where(np.isnan(nxt), np.nan, start)
        step = nxt - start
        return PedMotion(start=start, disp=np.sqrt((step * step).sum(-1)),
                         vel=np.nan_to_num(step / dt))


@dataclass
class Contacts:
    """Contacts reported by pymunk's handlers during one physics step."""

    peds: set[int] = field(default_factory=set)  # episode indices of touched pedestrians
    wall: bool = False


class World:
    """A pymunk Space with the floor bounds as static walls.

    Args:
        bounds: floor (x_min, y_min, x_max, y_max) [m].
        robot_radius: [m].
        ped_radius: [m].
        dt: physics step [s].
    """

    def __init__(
        self,
        bounds: tuple[float, float, float, float],
        robot_radius: float,
        ped_radius: float,
        dt: float,
    ) -> None:
        self.bounds, self.dt = bounds, dt
        self.robot_radius, self.ped_radius = robot_radius, ped_radius
        self.robot: pymunk.Body | None = None
        self._build(robot_pos=(0.5 * (bounds[0] + bounds[2]), 0.5 * (bounds[1] + bounds[3])))
        self._lo = (bounds[0] + robot_radius, bounds[1] + robot_radius)
        self._hi = (bounds[2] - robot_radius, bounds[3] - robot_radius)

    def _add_walls(self) -> None:
        x0, y0, x1, y1 = self.bounds
        r = _WALL_RADIUS
        corners = [(x0 - r, y0 - r), (x1 + r, y0 - r), (x1 + r, y1 + r), (x0 - r, y1 + r)]
        body = self.space.static_body
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            seg = pymunk.Segment(body, a, b, r)
            seg.collision_type = WALL
            self.space.add(seg)

    def _on_ped(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        for s in arbiter.shapes:
            slot = self._shape_slot.get(s)
            if slot is not None and self._pool_ped[slot] >= 0:
                self.contacts.peds.add(int(self._pool_ped[slot]))
        arbiter.process_collision = False

    def _on_wall(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.contacts.wall = True

    def _grow_pool(self, n: int) -> None:
        while len(self._pool) < n:
            body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
            body.position = _PARK
            shape = pymunk.Circle(body, self.ped_radius)
            shape.collision_type = PED
            shape.sensor = True
            self._shape_slot[shape] = len(self._pool)
            self.space.add(body, shape)
            self._pool.append(body)
        marks = getattr(self, "_pool_ped", np.zeros(0, np.int64))[: len(self._pool)]
        self._pool_ped = np.concatenate([marks, np.full(len(self._pool) - len(marks), -1)])

    def _build(self, robot_pos: tuple[float, float], pool: int = 16) -> None:
        """A Space with the walls, the robot and ``pool`` parked pedestrian bodies."""
        self.space = pymunk.Space()
        self.space.iterations = 5
        self._add_walls()
        self._add_robot(robot_pos)
        self._pool: list[pymunk.Body] = []
        self._pool_ped = np.zeros(0, np.int64)  # episode pedestrian in each pool body, -1 none
        self._shape_slot: dict[pymunk.Shape, int] = {}
        self._grow_pool(pool)
        self.contacts = Contacts()
        self.space.on_collision(ROBOT, PED, begin=self._on_ped, pre_solve=self._on_ped)
        self.space.on_collision(ROBOT, WALL, begin=self._on_wall, pre_solve=self._on_wall)

    def _add_robot(self, pos: tuple[float, float]) -> None:
        """A new robot body at rest at ``pos`` (replacing the old one).

        A body keeps solver state between steps (its bias velocity, the cached impulses of its
        contacts), which would leak from one episode into the next and break ``reset(seed)``
        determinism; a new body and shape start clean (pedestrians are kinematic sensors and
        the walls static, so they carry none).
        """
        if getattr(self, "robot", None) is not None:
            self.space.remove(self.robot, *self.robot.shapes)
        self.robot = pymunk.Body(mass=80.0, moment=float("inf"))
        self.robot.position = pos
        self._xy = (float(self.robot.position.x), float(self.robot.position.y))
        shape = pymunk.Circle(self.robot, self.robot_radius)
        shape.collision_type = ROBOT
        self.space.add(self.robot, shape)

    def reset(self, robot_pos: np.ndarray, max_synced: int = 16) -> None:
        """A new robot at rest at ``robot_pos``; every pedestrian body parked."""
        self._grow_pool(max_synced)
        for slot in np.flatnonzero(self._pool_ped >= 0).tolist():
            self._pool[slot].position = _PARK
            self._pool[slot].velocity = (0.0, 0.0)
        self._pool_ped[:] = -1
        self._add_robot((float(robot_pos[0]), float(robot_pos[1])))
        self.contacts = Contacts()

    @property
    def robot_pos(self) -> np.ndarray:
        """Robot position [m], shape (2,)."""
        return np.array(self._xy)

    @property
    def robot_xy(self) -> tuple[float, float]:
        """Robot position [m] as floats.

        Read from pymunk once per physics step and kept: the env reads it several times a
        step, and each read of ``Body.position`` builds a Vec2d through the C binding.
        """
        return self._xy

    def step(self, robot_vel: tuple[float, float], peds: PedMotion, t: int) -> Contacts:
        """Advance one physics step.

        Args:
            robot_vel: commanded robot velocity [m/s].
            peds: the episode's precomputed pedestrian motion.
            t: the step's index into ``peds`` (from t to t + 1).

        Returns:
            The contacts pymunk reported at the end of the step.
        """
        self.contacts = Contacts()
        self._sync_peds(robot_vel, peds, t)
        self.robot.velocity = robot_vel
        self.space.step(self.dt)
        p = self.robot.position
        self._xy = (p.x, p.y)
        self._keep_on_floor()
        return self.contacts

    def _sync_peds(self, robot_vel: tuple[float, float], peds: PedMotion, t: int) -> None:
        """Move the pedestrians that can touch the robot this step into pool bodies."""
        start, vel = peds.start[t], peds.vel[t]
        dx, dy = start[:, 0] - self._xy[0], start[:, 1] - self._xy[1]  # x and y apart: faster
        reach = self.robot_radius + self.ped_radius + 0.05
        reach += math.hypot(robot_vel[0], robot_vel[1]) * self.dt
        near = np.flatnonzero(np.sqrt(dx * dx + dy * dy) - peds.disp[t] < reach).tolist()
        if len(near) > len(self._pool):
            self._grow_pool(len(near))
        for slot, body in enumerate(self._pool):
            if slot < len(near):
                i = near[slot]
                body.position = (start[i, 0], start[i, 1])
                body.velocity = (vel[i, 0], vel[i, 1])
                self._pool_ped[slot] = i
            elif self._pool_ped[slot] >= 0:
                body.position = _PARK
                body.velocity = (0.0, 0.0)
                self._pool_ped[slot] = -1
            else:
                break

    def _keep_on_floor(self) -> None:
        """Project the robot back inside the floor after a wall contact.

        The robot's velocity is set from the command every step, which would override the
        solver's push-back, so the wall constraint is enforced on the position here.
        """
        if not self.contacts.wall:
            return
        px, py = self._xy
        x = min(max(px, self._lo[0]), self._hi[0])
        y = min(max(py, self._lo[1]), self._hi[1])
        if (x, y) == (px, py):
            return
        self.robot.position = (x, y)
        self._xy = (x, y)
        self.space.reindex_shapes_for_body(self.robot)
