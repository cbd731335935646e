"""Reactive replay: recorded pedestrians that yield to the robot, then return to their path.

With ``pedestrians: "reactive"`` every replayed pedestrian still follows its recorded track,
time-aligned: at each physics step t -> t + 1 its preferred velocity points at where its
recording is at t + 1, ``(rec[t + 1] - pos[t]) / dt``, capped at
``max(max_speed, recorded speed)``. A pedestrian whose centre is within ``neighbor_dist`` of
the robot replaces that velocity by ORCA's (van den Berg et al., "Reciprocal n-body collision
avoidance", ISRR 2011; the ``pyrvo`` binding of RVO2) with the robot as its only neighbour:
pedestrians ignore each other (their mutual spacing is the recording's), and the robot is
seen with its realised velocity of the last physics step and an extra ``safety_margin``.

A pedestrian is on its path while its position equals the recording bit for bit. It leaves
the path only when ORCA changes its velocity (or the cap bounds its catching up); a step that
keeps the uncapped preferred velocity lands exactly on ``rec[t + 1]``, so it is on its path
again. Pedestrians never near the robot therefore replay their recording exactly, and the
mode reduces to plain replay when the robot stays away. Entries and exits stay as recorded
(a pedestrian still off its path when its recording ends leaves from where it is).

The observed crowd is a copy of the episode's arrays whose row t + 1 is overwritten as the
episode reaches it, so every reader (observation, collision checks, ``scene()``, online
forecasts) sees the deviated positions; ``pos_hold`` (the oracle's future) stays the
recording's.

Forecasts (:func:`reactive_forecasts`): the day cache holds forecasts of recorded histories,
which are still right for a pedestrian whose observed history equals its recording;
:class:`ReactiveForecasts` serves those from the cache and runs the predictor online, one
instance per pedestrian, for each pedestrian from the step it first leaves its path
(warmed up on its history since it entered). ``forecast_mode="online"`` runs the predictor
online on everyone's observed positions instead.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from typing import Any

import numpy as np

from crowdnav_mif.predictors import Predictor
from crowdnav_mif.schema import defaults

from .crowd import EpisodeCrowd
from .forecast_cache import CachedSource, ForecastFrame, ForecastSpec, run_predictor, summarise
from .schema import ReactiveConfig
from .world import PedMotion

_SAME_VELOCITY = 1e-4  # [m/s] ORCA output this close to the preferred velocity = unchanged
_MAX_NEIGHBORS = 1  # the robot is each pedestrian's only neighbour


def default_reactive_config() -> dict[str, float]:
    """Parameters of the reactive pedestrians (:class:`envs.schema.ReactiveConfig`)."""
    return defaults(ReactiveConfig)


class ReactivePedestrians:
    """Moves an episode's pedestrians along their recordings, yielding to the robot.

    Args:
        config: :func:`default_reactive_config` keys.
        robot_radius: [m].
        ped_radius: [m].
        dt: physics step [s].

    Attributes:
        max_deviation: per pedestrian, the largest distance from its recorded position so far
            [m], shape (n,).
    """

    def __init__(
        self, config: dict[str, float], robot_radius: float, ped_radius: float, dt: float
    ) -> None:
        import pyrvo

        self.dt, self.ped_radius = float(dt), float(ped_radius)
        self.neighbor_dist = float(config["neighbor_dist"])
        self.max_speed = float(config["max_speed"])
        tau = float(config["time_horizon"])
        self.pass_angle = math.radians(float(config["pass_angle"]))
        # one two-agent simulator, reused: agent 0 the pedestrian, agent 1 the robot
        self._sim = pyrvo.RVOSimulator()
        self._sim.set_time_step(self.dt)
        args = (self.neighbor_dist, _MAX_NEIGHBORS, tau, tau)
        self._sim.add_agent((0.0, 0.0), *args, self.ped_radius, self.max_speed, (0.0, 0.0))
        r_robot = float(robot_radius) + float(config["safety_margin"])
        self._sim.add_agent((0.0, 0.0), *args, r_robot, 10.0, (0.0, 0.0))
        self.max_deviation = np.zeros(0)

    def reset(
        self, recorded: EpisodeCrowd, far: float
    ) -> tuple[EpisodeCrowd, np.ndarray, PedMotion]:
        """Start an episode.

        Args:
            recorded: the episode's replayed crowd (left unchanged).
            far: stand-in position of absent pedestrians in distance arrays [m].

        Returns:
            The observed crowd (a copy whose rows are rewritten as the episode runs), its
            distance array (positions, ``far`` where absent; (T, n, 2)) and the pedestrian
            motion the world moves the bodies by; all three are updated by :meth:`step`.
        """
        self._rec = recorded.pos
        self.crowd = dataclasses.replace(recorded, pos=recorded.pos.copy(),
                                         vel=recorded.vel.copy())
        self.pos_far = np.where(recorded.present[..., None], recorded.pos, far)
        self.motion = PedMotion.from_positions(recorded.pos, self.dt)
        self._deviated = np.zeros(recorded.n, bool)
        self.max_deviation = np.zeros(recorded.n)
        return self.crowd, self.pos_far, self.motion

    def step(self, t: int, robot_xy: tuple[float, float], robot_vel: np.ndarray) -> None:
        """Decide the pedestrians' positions at t + 1 (before the world steps t -> t + 1)."""
        present = self.crowd.present
        if t + 1 >= present.shape[0]:
            return
        pos = self.crowd.pos
        d = pos[t] - robot_xy
        near = np.sqrt((d * d).sum(1)) < self.neighbor_dist
        moving = present[t] & present[t + 1]
        for i in np.flatnonzero(moving & (near | self._deviated)).tolist():
            new = self._next_position(i, t, bool(near[i]), robot_xy, robot_vel)
            self._write(i, t, new)

    def _next_position(
        self, i: int, t: int, near: bool, robot_xy: tuple[float, float], robot_vel: np.ndarray
    ) -> np.ndarray:
        """Pedestrian i's position at t + 1 [m], (2,)."""
        cur, target = self.crowd.pos[t, i], self._rec[t + 1, i]
        pref = (target - cur) / self.dt
        rec_speed = float(np.hypot(*(target - self._rec[t, i]))) / self.dt
        cap = max(self.max_speed, rec_speed)
        speed = float(np.hypot(*pref))
        capped = speed > cap
        if capped:
            pref = pref * (cap / speed)
        if near:
            v = self._orca(cur, self.crowd.vel[t, i], pref, cap, robot_xy, robot_vel)
            if float(np.hypot(*(v - pref))) > _SAME_VELOCITY:
                turned = self._turn_away(pref, np.subtract(robot_xy, cur))
                v = self._orca(cur, self.crowd.vel[t, i], turned, cap, robot_xy, robot_vel)
                return cur + v * self.dt
        return cur + pref * self.dt if capped else target.copy()

    def _turn_away(self, pref: np.ndarray, to_robot: np.ndarray) -> np.ndarray:
        """``pref`` turned by ``pass_angle`` away from the robot (to the right on a tie).

        ORCA alone answers an exactly head-on robot by slowing down along the line of centres
        and never passing (a symmetric deadlock); the turn picks a side once avoidance is on.
        """
        cross = pref[0] * to_robot[1] - pref[1] * to_robot[0]  # > 0: robot to the left
        a = -self.pass_angle if cross >= 0 else self.pass_angle
        c, s = math.cos(a), math.sin(a)
        return np.array((c * pref[0] - s * pref[1], s * pref[0] + c * pref[1]))

    def _orca(
        self, p: np.ndarray, v: np.ndarray, pref: np.ndarray, cap: float,
        robot_xy: tuple[float, float], robot_vel: np.ndarray,
    ) -> np.ndarray:
        """ORCA velocity [m/s] of a pedestrian at p with the robot as its neighbour."""
        sim = self._sim
        sim.set_agent_position(0, (float(p[0]), float(p[1])))
        sim.set_agent_velocity(0, (float(v[0]), float(v[1])))
        sim.set_agent_pref_velocity(0, (float(pref[0]), float(pref[1])))
        sim.set_agent_max_speed(0, cap)
        rv = (float(robot_vel[0]), float(robot_vel[1]))
        sim.set_agent_position(1, (float(robot_xy[0]), float(robot_xy[1])))
        sim.set_agent_velocity(1, rv)
        sim.set_agent_pref_velocity(1, rv)
        sim.do_step()
        out = sim.get_agent_velocity(0)
        return np.array((out.x, out.y))

    def _write(self, i: int, t: int, new: np.ndarray) -> None:
        """Store pedestrian i's position at t + 1 in every array that readers index."""
        cur, rec = self.crowd.pos[t, i], self._rec[t + 1, i]
        was_off = bool(self._deviated[i])
        off = bool((new != rec).any())
        self._deviated[i] = off
        if not (off or was_off):  # on its path at both ends: the recorded rows stand
            return
        step = new - cur
        self.crowd.pos[t + 1, i] = new
        self.crowd.vel[t + 1, i] = step / self.dt
        self.pos_far[t + 1, i] = new
        self.motion.start[t, i] = cur
        self.motion.disp[t, i] = math.sqrt(float((step * step).sum()))
        self.motion.vel[t, i] = step / self.dt
        self.max_deviation[i] = max(self.max_deviation[i], float(np.hypot(*(new - rec))))


def reactive_forecasts(source: Any, peds: ReactivePedestrians) -> Any:
    """The forecast source of reactive mode for the replay-mode ``source``.

    A :class:`~envs.forecast_cache.CachedSource` becomes a :class:`ReactiveForecasts`;
    online, oracle (the recorded future) and no forecasts stay as they are.
    """
    if isinstance(source, CachedSource):
        out = ReactiveForecasts(source.predictor, source.spec, peds)
        out.members, out.split = source.members, source.split  # the split's cache folders
        return out
    return source


class ReactiveForecasts(CachedSource):
    """Cached forecasts for pedestrians on their recorded path, online ones for the others.

    The predictors of the project forecast each pedestrian from its own history (the MIF
    shares only its random generator), so a pedestrian whose observed history equals its
    recording has exactly the forecast the cache stores (CV, LM, ILM), or a draw of the same
    filter (MIF). A pedestrian that has left its path gets a predictor instance of its own (a
    copy of ``predictor``, reset with a generator drawn from the episode's), fed its history
    since it entered and then its observed position every step; it keeps it until it leaves.

    Args:
        predictor: the predictor (its cache is built on first use of a day).
        spec: what a forecast holds.
        peds: the episode's reactive pedestrians (who has deviated).
    """

    def __init__(self, predictor: Predictor, spec: ForecastSpec, peds: ReactivePedestrians
                 ) -> None:
        super().__init__(predictor, spec)
        self.peds = peds
        self._pool: list[Predictor] = []

    def reset(self, crowd: EpisodeCrowd, rng: np.random.Generator) -> None:
        """Cached rows of the episode; no pedestrian has deviated yet."""
        super().reset(crowd, rng)
        self.crowd, self._rng = crowd, rng
        self._own: dict[int, Predictor] = {}
        self._frames: dict[int, ForecastFrame] = {}

    def observe(self, t: int) -> None:
        """Feed the deviated pedestrians' positions at step ``t``; predict on forecast steps."""
        present = self.crowd.present[t] if t < len(self.crowd.present) else None
        for i in [i for i in self._own if present is None or not present[i]]:
            self._pool.append(self._own.pop(i))
            self._frames.pop(i, None)
        if present is None:
            return
        ids = np.array([0], np.int64)
        for i in np.flatnonzero((self.peds.max_deviation > 0) & present).tolist():
            ids[0] = i
            p = self._own.get(i)
            if p is None:
                p = self._start(i, t)
            p.update(ids, self.crowd.pos[t, i][None])
            if t % self.spec.stride == 0:
                pred = run_predictor(p, ids, self.spec.horizon)
                self._frames[i] = summarise(pred, self.spec)

    def get(self, t: int, ids: np.ndarray) -> ForecastFrame:
        """The cached rows, with the online forecasts of deviated pedestrians in place."""
        out = super().get(t, ids)
        for r, i in enumerate(ids.tolist()):
            f = self._frames.get(i)
            if f is not None:
                out.traj[r], out.prob[r], out.label[r], out.belief[r] = (
                    f.traj[0], f.prob[0], f.label[0], f.belief[0])
        return out

    def _start(self, i: int, t: int) -> Predictor:
        """A fresh predictor for pedestrian i, warmed up on its history before step t."""
        p = self._pool.pop() if self._pool else copy.deepcopy(self.predictor)
        p.reset(np.random.default_rng(self._rng.integers(2**63)))
        rel = int(self.crowd.start_rel[i])
        before = self.crowd.track(i).xy[: max(0, -rel)]  # recorded, before the episode
        hist = np.concatenate([before, self.crowd.pos[max(rel, 0) : t, i]])
        ids = np.array([i], np.int64)
        for q in hist:
            p.update(ids, q[None])
        self._own[i] = p
        return p
