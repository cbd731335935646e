"""Env plumbing: config checks, crowd and forecast-source factories, episode statistics."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from crowdnav_mif.config import ConfigError
from crowdnav_mif.data.types import Track
from crowdnav_mif.schema import validate

from .crowd import ReplayCrowd, SplitSpec
from .forecast_cache import CachedSource, ForecastSpec, OnlineSource, OracleSource
from .schema import EnvConfig

_DATA_MEMO: dict[tuple[str, tuple[str, ...] | None], list[Track]] = {}
_SYNTH_MEMO: dict[str, list[Track]] = {}

def validate_config(c: dict[str, Any] | EnvConfig | None) -> dict[str, Any]:
    """``c`` (partial or full) validated into :class:`envs.schema.EnvConfig`; the full dict.

    Unknown keys, bad values (each numeric key a finite number in its range) and a time limit
    whose episode exceeds :data:`envs.schema.MAX_EPISODE_STEPS` raise ConfigError naming the
    key, all before anything is allocated.
    """
    return validate(EnvConfig, c, where="env config")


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
    from crowdnav_mif.predictors import gives_forecasts, is_ground_truth, make_predictor

    name = o["predictor"]
    if not gives_forecasts(name):
        return None
    if is_ground_truth(name):
        return OracleSource(spec)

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
