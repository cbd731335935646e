"""Observation modules: the plug-in point for what the robot sees.

A module has ``space()`` (a dict of named float32 Boxes) and ``observe(ctx)`` (a dict of
arrays); the env composes the chosen modules into one ``gymnasium.spaces.Dict``. Modules are
looked up by name in :data:`OBSERVATION_MODULES`; :func:`register_observation` adds one.
Everything is relative to the robot in the world frame (axes not rotated), in metres and
metres per second; absent pedestrian slots are zeros with mask 0. Modules declare structured
shapes (e.g. (K, N, H, 2)); the composed space holds each entry flattened row-major (SB3's
policies take 1-D vectors), and :attr:`ObservationBuilder.shapes` gives the structure back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from crowdnav_mif.forum import N_INTENTIONS
from crowdnav_mif.predictors import gives_forecasts

from .forecast_cache import ForecastFrame

POS_LIMIT = 30.0  # [m] bound of relative positions (floor diagonal ~20 m, plus forecasts)
VEL_LIMIT = 10.0  # [m/s] bound of relative velocities (tracker jumps are clipped)


@dataclass
class ObsContext:
    """What modules observe at one action step (computed once, shared by all modules).

    Attributes:
        robot_pos: [m], (2,). robot_vel: [m/s], (2,). heading: [rad]. goal: [m], (2,).
        v_max: robot speed limit [m/s].
        near_ids: episode indices of the K nearest present pedestrians, nearest first, (k,).
        near_pos: their positions [m], (k, 2). near_vel: their velocities [m/s], (k, 2).
        forecast: their forecasts (absolute positions), or None without a predictor.
    """

    robot_pos: np.ndarray
    robot_vel: np.ndarray
    heading: float
    goal: np.ndarray
    v_max: float
    near_ids: np.ndarray
    near_pos: np.ndarray
    near_vel: np.ndarray
    forecast: ForecastFrame | None = None


class ObservationModule:
    """Base class: a named group of observation arrays."""

    name: ClassVar[str] = ""

    def __init__(self, config: dict[str, Any]) -> None:
        self.config = config
        self.k = int(config["k_nearest"])

    def space(self) -> dict[str, spaces.Box]:
        """The module's entries of the Dict observation space."""
        raise NotImplementedError

    def observe(self, ctx: ObsContext) -> dict[str, np.ndarray]:
        """The module's entries of the observation (float32, inside :meth:`space`)."""
        raise NotImplementedError


def _clip(x: np.ndarray, limit: float, out: np.ndarray) -> np.ndarray:
    """``x`` clipped to [-limit, limit] into ``out`` (ufuncs: cheaper than np.clip)."""
    np.minimum(x, limit, out=out, casting="unsafe")
    return np.maximum(out, -limit, out=out)


def _box(low: float, high: float, shape: tuple[int, ...]) -> spaces.Box:
    return spaces.Box(low=low, high=high, shape=shape, dtype=np.float32)


OBSERVATION_MODULES: dict[str, type[ObservationModule]] = {}


def register_observation(name: str) -> Callable[[type[ObservationModule]], type[ObservationModule]]:
    """Class decorator: make an observation module available by ``name``."""

    def deco(cls: type[ObservationModule]) -> type[ObservationModule]:
        cls.name = name
        OBSERVATION_MODULES[name] = cls
        return cls

    return deco


@register_observation("robot")
class RobotState(ObservationModule):
    """``robot`` (7,): goal dx, dy [m], goal distance [m], vx, vy [m/s], cos, sin heading."""

    def space(self) -> dict[str, spaces.Box]:
        """One Box of 7."""
        return {"robot": _box(-POS_LIMIT, POS_LIMIT, (7,))}

    def observe(self, ctx: ObsContext) -> dict[str, np.ndarray]:
        """Goal relative to the robot, velocity and heading."""
        g = ctx.goal - ctx.robot_pos
        v = np.array(
            [g[0], g[1], np.hypot(g[0], g[1]), ctx.robot_vel[0], ctx.robot_vel[1],
             np.cos(ctx.heading), np.sin(ctx.heading)],
            np.float32,
        )
        return {"robot": _clip(v, POS_LIMIT, v)}


@register_observation("pedestrians")
class NearestPedestrians(ObservationModule):
    """``pedestrians`` (K, 4): relative x, y [m] and vx, vy [m/s]; ``pedestrians_mask`` (K,).

    Sorted by distance, nearest first; absent slots are zeros with mask 0.
    """

    def space(self) -> dict[str, spaces.Box]:
        """Positions/velocities and the presence mask."""
        return {
            "pedestrians": _box(-POS_LIMIT, POS_LIMIT, (self.k, 4)),
            "pedestrians_mask": _box(0.0, 1.0, (self.k,)),
        }

    def observe(self, ctx: ObsContext) -> dict[str, np.ndarray]:
        """Relative states of the K nearest pedestrians."""
        n = len(ctx.near_ids)
        peds = np.zeros((self.k, 4), np.float32)
        mask = np.zeros(self.k, np.float32)
        if n:
            _clip(ctx.near_pos - ctx.robot_pos, POS_LIMIT, peds[:n, :2])
            _clip(ctx.near_vel - ctx.robot_vel, VEL_LIMIT, peds[:n, 2:])
            mask[:n] = 1.0
        return {"pedestrians": peds, "pedestrians_mask": mask}


@register_observation("forecast")
class Forecast(ObservationModule):
    """Forecasts for the K nearest pedestrians from the configured predictor.

    ``forecast`` (K, N, H, 2): future positions relative to the robot's current position [m]
    for the top-N intentions; ``forecast_prob`` (K, N): their probabilities (0 = padding);
    ``belief`` (K, 34): the belief over the forum's intentions (zeros for absent slots).
    """

    def __init__(self, config: dict[str, Any]) -> None:
        super().__init__(config)
        self.top_n, self.h = int(config["top_n"]), int(config["n_points"])

    def space(self) -> dict[str, spaces.Box]:
        """Trajectories, probabilities and beliefs."""
        return {
            "forecast": _box(-POS_LIMIT, POS_LIMIT, (self.k, self.top_n, self.h, 2)),
            "forecast_prob": _box(0.0, 1.0, (self.k, self.top_n)),
            "belief": _box(0.0, 1.0, (self.k, N_INTENTIONS)),
        }

    def observe(self, ctx: ObsContext) -> dict[str, np.ndarray]:
        """Forecast slots of the nearest pedestrians, relative to the robot."""
        traj = np.zeros((self.k, self.top_n, self.h, 2), np.float32)
        prob = np.zeros((self.k, self.top_n), np.float32)
        belief = np.zeros((self.k, N_INTENTIONS), np.float32)
        f, n = ctx.forecast, len(ctx.near_ids)
        if f is not None and n:
            rel = f.traj - ctx.robot_pos.astype(np.float32)
            rel *= (f.prob > 0)[..., None, None]
            # finite and inside the space whatever the source holds (NaN -> 0; clip keeps NaN)
            _clip(np.nan_to_num(rel, copy=False), POS_LIMIT, traj[:n])
            np.clip(np.nan_to_num(f.prob), 0.0, 1.0, out=prob[:n])
            np.clip(np.nan_to_num(f.belief), 0.0, 1.0, out=belief[:n])
        return {"forecast": traj, "forecast_prob": prob, "belief": belief}


class ObservationBuilder:
    """The configured modules composed into one Dict space."""

    def __init__(self, config: dict[str, Any]) -> None:
        names = list(config["modules"])
        if not gives_forecasts(config["predictor"]):
            names = [m for m in names if m != "forecast"]
        unknown = [m for m in names if m not in OBSERVATION_MODULES]
        if unknown:
            known = ", ".join(sorted(OBSERVATION_MODULES))
            raise ValueError(f"unknown observation module '{unknown[0]}' (known: {known})")
        self.modules = [OBSERVATION_MODULES[m](config) for m in names]
        entries: dict[str, spaces.Box] = {}
        for m in self.modules:
            entries.update(m.space())
        #: structured shape of each entry; the space holds them flattened (row-major), since
        #: SB3 takes 1-D vectors: ``obs["forecast"].reshape(shapes["forecast"])``
        self.shapes = {k: b.shape for k, b in entries.items()}
        self.space = spaces.Dict(
            {k: _box(float(b.low.min()), float(b.high.max()), (b.low.size,))
             for k, b in entries.items()}
        )

    @property
    def uses_forecast(self) -> bool:
        """Whether any module reads forecasts."""
        return any(isinstance(m, Forecast) for m in self.modules)

    def observe(self, ctx: ObsContext) -> dict[str, np.ndarray]:
        """All modules' entries in the space's key order."""
        out: dict[str, np.ndarray] = {}
        for m in self.modules:
            out.update(m.observe(ctx))
        return {k: out[k].reshape(-1) for k in self.space.spaces}
