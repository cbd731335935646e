"""Env plumbing: config checks, crowd and forecast-source factories, episode statistics."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from crowdnav_mif.config import ConfigError
from crowdnav_mif.data.types import Track

from .crowd import ReplayCrowd, SplitSpec
from .forecast_cache import CachedSource, ForecastSpec, OnlineSource, OracleSource
from .rewards import default_reward_config

_CHOICES = {
    "split": ("train", "test", "all"),
    "split_mode": ("by-time", "by-day"),
    "action_type": ("holonomic", "unicycle"),
}
_FORECAST_MODES = ("auto", "cached", "online")
_DATA_MEMO: dict[tuple[str, tuple[str, ...] | None], list[Track]] = {}
_SYNTH_MEMO: dict[str, list[Track]] = {}

#: real-valued keys: (low, high, low is allowed, why the high bound). Dotted keys are nested.
_REALS: dict[str, tuple[float, float, bool, str]] = {
    "dt": (0.0, 1.0, False, "[s]; the data's step is 0.1 s"),
    "v_max": (0.0, 10.0, False, "[m/s]"),
    "w_max": (0.0, 20.0, False, "[rad/s]"),
    "robot_radius": (0.0, 2.0, False, "[m]; the forum is 15.8 m x 11.9 m"),
    "ped_radius": (0.0, 2.0, False, "[m]"),
    "goal_tolerance": (0.0, 5.0, False, "[m]"),
    "min_goal_distance": (0.0, 19.0, True, "[m]; the floor's diagonal is 19.8 m"),
    "spawn_clearance": (0.0, 10.0, True, "[m]"),
    "time_limit_factor": (0.0, 100.0, False, "x straight-line time"),
    "min_time_limit": (0.0, 3600.0, True, "[s]"),
    "split_block_s": (0.0, 86400.0, False, "[s]; one day"),
    "synthetic.duration_s": (0.0, 86400.0, False, "[s]; one day"),
    "observation.horizon_s": (0.0, 60.0, False, "[s]"),
    "rewards.discomfort_distance": (0.0, 5.0, True, "[m]"),
    "rewards.progress_gamma": (0.0, 1.0, True, "a discount factor"),
    "rewards.forecast_decay": (0.0, 1.0, True, "a factor per horizon point"),
}
#: reward weights: any finite value up to this magnitude
_MAX_WEIGHT = 1.0e6
#: integer keys: (low, high, why the high bound)
_INTS: dict[str, tuple[int, int, str]] = {
    "density": (1, 50, "overlaid windows"),
    "min_peds": (0, 1000, "pedestrians"),
    "frame_skip": (1, 100, "physics steps per action"),
    "split_test_every": (1, 1000, "blocks"),
    "synthetic.seed": (0, 2**63 - 1, "a seed"),
    "observation.k_nearest": (1, 100, "pedestrian slots"),
    "observation.n_points": (1, 100, "horizon points"),
    "observation.top_n": (1, 34, "there are 34 intentions"),
    "observation.forecast_seed": (0, 2**63 - 1, "a seed"),
}
#: the longest episode accepted [physics steps]: arrays of (steps, pedestrians) are allocated
MAX_EPISODE_STEPS = 100_000
_FLOOR_DIAGONAL_M = 19.8


def _get(c: dict[str, Any], key: str) -> Any:
    node: Any = c
    for part in key.split("."):
        node = node[part]
    return node


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def check_real(key: str, v: Any, lo: float, hi: float, lo_ok: bool = False,
               why: str = "", where: str = "env config") -> float:
    """``v`` as a float if it is a finite number in range; else ConfigError naming ``key``."""
    if not _is_number(v):
        raise ConfigError(f"{where} '{key}' must be a number, got {v!r} ({type(v).__name__})")
    x = float(v)
    if not math.isfinite(x):
        raise ConfigError(f"{where} '{key}' must be finite, got {x!r}")
    if x < lo or (x == lo and not lo_ok):
        raise ConfigError(f"{where} '{key}' must be {'>=' if lo_ok else '>'} {lo:g}, got {x!r}")
    if x > hi:
        raise ConfigError(f"{where} '{key}' must be <= {hi:g} ({why}), got {x!r}")
    return x


def check_int(key: str, v: Any, lo: int, hi: int, why: str = "",
              where: str = "env config") -> int:
    """``v`` if it is an integer in ``[lo, hi]``; else ConfigError naming ``key``."""
    if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
        raise ConfigError(f"{where} '{key}' must be an integer >= {lo}, got {v!r}")
    if v < lo:
        raise ConfigError(f"{where} '{key}' must be an integer >= {lo}, got {v!r}")
    if v > hi:
        raise ConfigError(f"{where} '{key}' must be an integer <= {hi} ({why}), got {v!r}")
    return int(v)


def _check_labels(key: str, v: Any) -> None:
    """None or a list of day labels; a bare string would be read letter by letter."""
    if v is None:
        return
    if isinstance(v, str):
        raise ConfigError(f"env config '{key}' must be a list of day labels such as "
                          f"[{v!r}], not the string {v!r}")
    if not isinstance(v, (list, tuple)) or not v or not all(
            isinstance(d, str) and d.strip() for d in v):
        raise ConfigError(f"env config '{key}' must be a non-empty list of day labels, "
                          f"got {v!r}")


def validate_config(c: dict[str, Any]) -> None:
    """Check values (keys are checked by ``merge_config``); errors name the key.

    Every numeric key must be a finite number in its range (:data:`_REALS`, :data:`_INTS`,
    reward weights up to :data:`_MAX_WEIGHT` in magnitude), and the episode the time limit
    implies must fit :data:`MAX_EPISODE_STEPS`: all before anything is allocated.
    """
    for key, allowed in _CHOICES.items():
        if c[key] not in allowed:
            raise ConfigError(f"env config '{key}' must be one of {allowed}, got {c[key]!r}")
    for key, (lo, hi, lo_ok, why) in _REALS.items():
        check_real(key, _get(c, key), lo, hi, lo_ok, why)
    for key, (lo, hi, why) in _INTS.items():
        check_int(key, _get(c, key), lo, hi, why)
    numeric = {k for k, v in default_reward_config().items() if _is_number(v)}
    for key, w in c["rewards"].items():  # other reward keys (names) are the rewards' own
        if key in numeric and f"rewards.{key}" not in _REALS:
            check_real(f"rewards.{key}", w, -_MAX_WEIGHT, _MAX_WEIGHT, True, "a weight")
    if c["data"] is not None and not isinstance(c["data"], (str, os.PathLike)):
        raise ConfigError(f"env config 'data' must be a directory path, got {c['data']!r}")
    _check_labels("days", c["days"])
    _check_labels("test_days", c["test_days"])
    for key in ("synthetic.config", "observation.predictor_config"):
        if not isinstance(_get(c, key), dict):
            raise ConfigError(f"env config '{key}' must be a mapping, got {_get(c, key)!r}")
    _check_episode_length(c)
    o = c["observation"]
    if o["forecast_mode"] not in _FORECAST_MODES:
        raise ConfigError(
            f"env config 'observation.forecast_mode' must be one of {_FORECAST_MODES}, "
            f"got {o['forecast_mode']!r}"
        )
    if not isinstance(o["distinct_intentions"], bool):
        raise ConfigError("env config 'observation.distinct_intentions' must be true or false, "
                          f"got {o['distinct_intentions']!r}")
    if not isinstance(o["predictor"], str):
        raise ConfigError("env config 'observation.predictor' must be a predictor name")
    if not (isinstance(o["modules"], (list, tuple))
            and all(isinstance(m, str) for m in o["modules"])):
        raise ConfigError(f"env config 'observation.modules' must be a list of module names, "
                          f"got {o['modules']!r}")


def _check_episode_length(c: dict[str, Any]) -> None:
    """The longest time limit (floor diagonal at v_max) in physics steps must be bounded."""
    dt_action = float(c["dt"]) * int(c["frame_skip"])
    limit = max(float(c["min_time_limit"]),
                float(c["time_limit_factor"]) * _FLOOR_DIAGONAL_M / float(c["v_max"]))
    steps = math.ceil(limit / dt_action) * int(c["frame_skip"])
    if steps > MAX_EPISODE_STEPS:
        raise ConfigError(
            f"env config: a time limit of {limit:g} s at dt {float(c['dt']):g} s is {steps} "
            f"physics steps, more than {MAX_EPISODE_STEPS}; lower 'time_limit_factor' or "
            "'min_time_limit', or raise 'v_max' or 'dt'"
        )


def make_crowd(c: dict[str, Any], kind: str) -> ReplayCrowd:
    """The crowd of ``kind`` ("replay" or "synthetic").

    "replay" replays the real Edinburgh days when a data directory is asked for (``data``
    or ``$CROWDNAV_MIF_DATA``; missing track files there are an error naming it) or found at
    the per-user default; with none of these it is the synthetic crowd. The result's
    ``source`` says which.
    """
    from crowdnav_mif.paths import data_configured, data_requested

    spec = SplitSpec(
        mode=c["split_mode"], block_s=float(c["split_block_s"]),
        test_every=int(c["split_test_every"]),
        test_days=tuple(c["test_days"]) if c["test_days"] else None,
    )
    if kind == "replay" and (data_requested(c["data"]) or data_configured(c["data"])):
        tracks = _real_tracks(c["data"], c["days"])
        return ReplayCrowd(tracks, split=c["split"], spec=spec, dt=c["dt"], source="edinburgh")
    if kind not in ("replay", "synthetic"):
        raise ValueError(f"crowd must be 'replay', 'synthetic' or a ReplayCrowd, got {kind!r}")
    tracks = _synthetic_tracks(c["synthetic"])
    return ReplayCrowd(tracks, split=c["split"], spec=spec, dt=c["dt"], source="synthetic")


def _real_tracks(data: Any, days: Any) -> list[Track]:
    from crowdnav_mif.data import load_dataset
    from crowdnav_mif.paths import DATA_ENV, DataNotFoundError, resolve_data_dir

    key = (os.fspath(resolve_data_dir(data)), tuple(days) if days else None)
    if key not in _DATA_MEMO:
        try:
            _DATA_MEMO[key] = load_dataset(data, days=list(days) if days else None).tracks
        except DataNotFoundError as exc:
            asked = "env config 'data'" if data else f"${DATA_ENV}"
            raise DataNotFoundError(f"{asked} asks for real data: {exc}") from None
    return _DATA_MEMO[key]


def _synthetic_tracks(s: dict[str, Any]) -> list[Track]:
    from crowdnav_mif.data.synthetic import generate_day
    from crowdnav_mif.io import stable_hash

    key = stable_hash(s)
    if key not in _SYNTH_MEMO:
        ds = generate_day(seed=int(s["seed"]), duration_s=float(s["duration_s"]),
                          config=s["config"] or None)
        _SYNTH_MEMO[key] = ds.tracks
    return _SYNTH_MEMO[key]


def forecast_predictor_config(o: dict[str, Any], top_n: int) -> dict[str, Any]:
    """The ``make_predictor`` config of the forecast module's predictor.

    With ``observation.distinct_intentions`` (the default) a predictor that has an ``nti``
    option (the MIF: how many top intentions it forecasts) is asked for at least ``top_n``,
    so the N forecast slots hold N distinct intentions; with ``nti`` 1 the slots after the
    first would be zero-probability padding once the filter has run. False keeps the
    predictor's own ``nti`` (the observations of agents trained before this option).

    Raises:
        KeyError: unknown predictor name.
    """
    from crowdnav_mif.predictors import predictor_class
    from crowdnav_mif.predictors.base import predictor_defaults

    config = dict(o["predictor_config"])
    name = o["predictor"]
    if not o["distinct_intentions"] or "nti" not in predictor_class(name).default_config():
        return config
    nti = int(config.get("nti", predictor_defaults(name)["nti"]))
    return {**config, "nti": max(nti, int(top_n))}


def make_forecast_source(
    o: dict[str, Any], spec: ForecastSpec, crowd: ReplayCrowd
) -> CachedSource | OnlineSource | OracleSource | None:
    """The forecast source for ``observation.predictor`` (None for "none")."""
    name = o["predictor"]
    if name == "none":
        return None
    if name == "oracle":
        return OracleSource(spec)
    from crowdnav_mif.predictors import make_predictor

    try:
        predictor = make_predictor(name, **forecast_predictor_config(o, spec.top_n))
    except KeyError as exc:
        raise ConfigError(f"env config 'observation.predictor': {exc.args[0]}") from exc
    mode = o["forecast_mode"]
    if mode == "auto":
        mode = "online" if crowd.source == "synthetic" else "cached"
    if mode == "cached":
        return CachedSource(predictor, spec, crowd.split_members(), crowd.split)
    return OnlineSource(predictor, spec)


class EpisodeStats:
    """Accumulates the episode-end metrics of docs/env.md."""

    def __init__(self, start: np.ndarray) -> None:
        self.path: list[tuple[float, float]] = [(float(start[0]), float(start[1]))]
        self.path_length = 0.0
        self.min_gap = math.inf
        self.n_action, self.n_intruded = 0, 0
        self.vel: list[np.ndarray] = [np.zeros(2)]
        self.dt_action = 0.0

    def add_position(self, x: float, y: float) -> None:
        """A robot position after a physics step [m]."""
        last = self.path[-1]
        self.path_length += math.hypot(x - last[0], y - last[1])
        self.path.append((x, y))

    def add_gap(
        self, gap: float, action_step: bool = False, discomfort_distance: float = 0.25
    ) -> None:
        """The smallest surface gap of a step [m]; action steps count for the intrusion ratio."""
        self.min_gap = min(self.min_gap, gap)
        if action_step:
            self.n_action += 1
            self.n_intruded += gap < discomfort_distance

    def add_velocity(self, v: np.ndarray, dt_action: float) -> None:
        """The robot velocity at the end of an action step [m/s]."""
        self.vel.append(np.asarray(v, np.float64).copy())
        self.dt_action = dt_action

    def mean_jerk(self) -> float:
        """Mean |d^3 x / dt^3| over the action steps [m/s^3] (0 with fewer than 3 steps)."""
        if len(self.vel) < 3:
            return 0.0
        acc = np.diff(np.asarray(self.vel), axis=0) / self.dt_action
        jerk = np.diff(acc, axis=0) / self.dt_action
        return float(np.linalg.norm(jerk, axis=1).mean())

    def summary(self, success: bool, collision: bool, timeout: bool, time: float) -> dict[str, Any]:
        """The episode-end info keys."""
        return {
            "success": bool(success),
            "collision": bool(collision),
            "timeout": bool(timeout),
            "time_to_goal": float(time) if success else math.nan,
            "path_length": self.path_length,
            "min_distance": self.min_gap if math.isfinite(self.min_gap) else math.nan,
            "intrusion_ratio": self.n_intruded / max(self.n_action, 1),
            "mean_jerk": self.mean_jerk(),
        }
