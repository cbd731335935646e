"""The env config schema: every key of ``gym.make("CrowdNavForum-v0", config={...})``.

One default, unit and range per key (:mod:`crowdnav_mif.schema`); ``default_config()`` of
the env, :func:`envs.rewards.default_reward_config` and
:func:`envs.reactive.default_reactive_config` are these models' defaults, and docs/env.md's
key table is generated from them (:func:`env_key_table`). ``observation.predictor_config``
stays an open mapping: its keys are the predictor's, checked by the predictor.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, model_validator

from crowdnav_mif.data.splits import BLOCK_S, TEST_EVERY
from crowdnav_mif.data.types import DT
from crowdnav_mif.schema import Bool, Int, Real, Section, key, key_table

#: the longest episode accepted [physics steps]: arrays of (steps, pedestrians) are allocated
MAX_EPISODE_STEPS = 100_000
_FLOOR_DIAGONAL_M = 19.8
_SEED_MAX = 2**63 - 1
#: reward weights: any finite value up to this magnitude
MAX_WEIGHT = 1.0e6

Split = Literal["train", "test", "all"]
SplitMode = Literal["by-time", "by-day"]
ActionType = Literal["holonomic", "unicycle"]
ForecastMode = Literal["auto", "cached", "online"]
PedestrianMode = Literal["replay", "reactive"]
PredictionSource = Literal["observation", "oracle"]


def _labels(v: Any) -> Any:
    """None or a non-empty list of day labels; a bare string would be read letter by letter."""
    if v is None:
        return None
    if isinstance(v, str):
        raise ValueError(f"must be a list of day labels such as [{v!r}], not the string {v!r}")
    if not isinstance(v, (list, tuple)) or not v or not all(
            isinstance(d, str) and d.strip() for d in v):
        raise ValueError(f"must be a non-empty list of day labels, got {v!r}")
    return list(v)


def _path(v: Any) -> Any:
    if v is not None and not isinstance(v, (str, os.PathLike)):
        raise ValueError(f"must be a directory path, got {v!r}")
    return None if v is None else os.fspath(v)


def _mapping(v: Any) -> Any:
    if not isinstance(v, Mapping):
        raise ValueError(f"must be a mapping, got {v!r}")
    return dict(v)


def _names(v: Any) -> Any:
    if not (isinstance(v, (list, tuple)) and all(isinstance(m, str) for m in v)):
        raise ValueError(f"must be a list of module names, got {v!r}")
    return list(v)


def _name(v: Any) -> Any:
    if not isinstance(v, str):
        raise ValueError("must be a predictor name")
    return v


DayLabels = Annotated[list[str] | None, BeforeValidator(_labels)]
DataPath = Annotated[str | None, BeforeValidator(_path)]
OpenMapping = Annotated[dict[str, Any], BeforeValidator(_mapping)]


def _weight(default: float, doc: str) -> Any:
    return key(default, doc, note="a weight", ge=-MAX_WEIGHT, le=MAX_WEIGHT)


class SyntheticCrowdConfig(Section):
    """The synthetic crowd, calibrated to the 13 real days (docs/synthetic.md, "Calibration").

    Arrivals 0.07/s (the library default 0.6/s gives ~6 present, the real days ~0.8) and
    preferred speeds N(1.45, 0.4) in [0.5, 2.1] m/s (real per-track medians 0.78-1.78 m/s),
    from scripts/experiments/calibrate_synthetic.py.
    """

    arrival_rate: Real = key(0.07, "Poisson arrivals", "1/s", ge=0.0, le=100.0)
    speed_mean: Real = key(1.45, "mean preferred speed", "m/s", gt=0.0, le=5.0)
    speed_std: Real = key(0.4, "std of the preferred speed", "m/s", gt=0.0, le=5.0)
    speed_range: list[Real] = key([0.5, 2.1], "preferred speeds are truncated to this",
                                  "m/s", min_length=2, max_length=2)


class SyntheticConfig(Section):
    """The synthetic day replayed when no real data is asked for (``generate_day`` args)."""

    seed: Int = key(0, "seed of the generated day", note="a seed", ge=0, le=_SEED_MAX)
    duration_s: Real = key(3600.0, "length of the generated day", "s", note="one day",
                           gt=0.0, le=86400.0)
    config: SyntheticCrowdConfig = key(SyntheticCrowdConfig(), "the crowd's parameters")


class ObservationConfig(Section):
    """What the robot observes (:mod:`envs.observations`)."""

    modules: Annotated[list[str], BeforeValidator(_names)] = key(
        ["robot", "pedestrians", "forecast"], "observation modules, composed into a Dict")
    k_nearest: Int = key(6, "pedestrian slots K", note="pedestrian slots", ge=1, le=100)
    predictor: Annotated[str, BeforeValidator(_name)] = key(
        "cv", 'forecast predictor: "none" (no forecast) | "cv" | "oracle" | "mif-ilm" | '
        '"mif-wlstm" | a registered name or "module:Class"')
    predictor_config: OpenMapping = key({}, "keyword arguments of make_predictor "
                                            "(checked by the predictor)")
    horizon_s: Real = key(4.0, "forecast horizon", "s", gt=0.0, le=60.0)
    n_points: Int = key(8, "horizon points H", note="horizon points", ge=1, le=100)
    top_n: Int = key(3, "intention trajectories N per pedestrian",
                     note="there are 34 intentions", ge=1, le=34)
    distinct_intentions: Bool = key(
        True, "ask an intention predictor (MIF: nti) for at least top_n intentions, so the "
              "N slots are N distinct intentions; false: the predictor's own nti")
    forecast_mode: ForecastMode = key("auto", '"auto" (cached on replay, online on the '
                                              'synthetic crowd) | "cached" | "online"')
    forecast_seed: Int = key(0, "rng seed of the cached predictor run", note="a seed",
                             ge=0, le=_SEED_MAX)


class RewardConfig(Section):
    """Reward weights and parameters (:mod:`envs.rewards`)."""

    success: Real = _weight(10.0, "weight of reaching the goal")
    collision: Real = _weight(-20.0, "weight of a robot-pedestrian contact")
    discomfort: Real = _weight(-10.0, "weight per m s of intrusion below discomfort_distance")
    progress: Real = _weight(1.0, "weight per m toward the goal (potential-based)")
    forecast_intrusion: Real = _weight(0.0, "weight per m of forecast overlap (0: off)")
    prediction_intrusion: Real = _weight(
        0.0, "weight of the worst 2^-(k+1) forecast intrusion, CrowdNav++'s term (0: off)")
    wall: Real = _weight(-0.1, "weight of a wall contact")
    discomfort_distance: Real = key(0.25, "gap below which a pedestrian is intruded", "m",
                                    ge=0.0, le=5.0)
    progress_gamma: Real = key(1.0, "gamma of the potential-based progress term",
                               note="a discount factor", ge=0.0, le=1.0)
    forecast_decay: Real = key(0.8, "weight factor of each later forecast point",
                               note="a factor per horizon point", ge=0.0, le=1.0)
    prediction_source: PredictionSource = key(
        "observation", 'forecasts of prediction_intrusion: "observation" (the configured '
                       'predictor\'s) | "oracle" (the replay\'s true future)')


class ReactiveConfig(Section):
    """Avoidance of the reactive pedestrians (:mod:`envs.reactive`, ORCA)."""

    time_horizon: Real = key(2.0, "ORCA: how far ahead a pedestrian avoids the robot", "s",
                             gt=0.0, le=60.0)
    neighbor_dist: Real = key(4.0, "centre distance within which a pedestrian reacts", "m",
                              gt=0.0, le=50.0)
    max_speed: Real = key(1.8, "speed cap while avoiding or catching up (>= recorded speed)",
                          "m/s", gt=0.0, le=10.0)
    safety_margin: Real = key(0.1, "added to the robot's radius in the pedestrians' ORCA",
                              "m", ge=0.0, le=5.0)
    pass_angle: Real = key(20.0, "turn of the preferred velocity away from the robot",
                           "deg", ge=0.0, le=90.0)


class EnvConfig(Section):
    """The whole env config (``CrowdNavForumEnv.default_config()``)."""

    data: DataPath = key(None, "Edinburgh data directory (null: $CROWDNAV_MIF_DATA)")
    days: DayLabels = key(None, 'day labels to replay, e.g. ["24Aug"] (null: all found)')
    split: Split = key("train", "disjoint pedestrians: train | test | all")
    split_mode: SplitMode = key("by-time", '"by-time" (blocks of each day) | "by-day"')
    split_block_s: Real = key(BLOCK_S, "block length of the by-time split", "s",
                              note="one day", gt=0.0, le=86400.0)
    split_test_every: Int = key(TEST_EVERY, "every n-th block is test (by-time)",
                                note="blocks", ge=1, le=1000)
    test_days: DayLabels = key(None, "by-day: the test days (null: every 5th day)")
    density: Int = key(1, "overlaid time windows (x1, x2, x3, ...)", note="overlaid windows",
                       ge=1, le=50)
    min_peds: Int = key(1, "pedestrians present at the start of each window",
                        note="pedestrians", ge=0, le=1000)
    synthetic: SyntheticConfig = key(SyntheticConfig(), "the synthetic crowd")
    dt: Real = key(DT, "physics step (the data's)", "s", note="the data's step is 0.1 s",
                   gt=0.0, le=1.0)
    frame_skip: Int = key(2, "physics steps per action", note="physics steps per action",
                          ge=1, le=100)
    action_type: ActionType = key("holonomic", '"holonomic" (vx, vy) | "unicycle" (v, w)')
    v_max: Real = key(1.2, "robot speed limit", "m/s", gt=0.0, le=10.0)
    w_max: Real = key(2.0, "unicycle turn-rate limit", "rad/s", gt=0.0, le=20.0)
    robot_radius: Real = key(0.3, "robot radius", "m", note="the forum is 15.8 m x 11.9 m",
                             gt=0.0, le=2.0)
    ped_radius: Real = key(0.3, "pedestrian radius", "m", gt=0.0, le=2.0)
    goal_tolerance: Real = key(0.3, "success radius around the goal", "m", gt=0.0, le=5.0)
    min_goal_distance: Real = key(8.0, "start-goal distance", "m",
                                  note="the floor's diagonal is 19.8 m", ge=0.0, le=19.0)
    spawn_clearance: Real = key(1.0, "surface gap to pedestrians at start and goal", "m",
                                ge=0.0, le=10.0)
    time_limit_factor: Real = key(2.0, "time limit: x straight-line time at v_max",
                                  note="x straight-line time", gt=0.0, le=100.0)
    min_time_limit: Real = key(30.0, "shortest time limit", "s", ge=0.0, le=3600.0)
    observation: ObservationConfig = key(ObservationConfig(), "what the robot observes")
    rewards: RewardConfig = key(RewardConfig(), "reward weights and parameters")
    pedestrians: PedestrianMode = key("replay", '"replay" (as recorded) | "reactive" '
                                                "(yield to the robot)")
    reactive: ReactiveConfig = key(ReactiveConfig(), "avoidance parameters")

    @model_validator(mode="after")
    def _episode_fits(self) -> EnvConfig:
        """The longest time limit (floor diagonal at v_max) in physics steps is bounded."""
        limit = max(self.min_time_limit,
                    self.time_limit_factor * _FLOOR_DIAGONAL_M / self.v_max)
        steps = math.ceil(limit / (self.dt * self.frame_skip)) * self.frame_skip
        if steps > MAX_EPISODE_STEPS:
            raise ValueError(
                f"a time limit of {limit:g} s at dt {self.dt:g} s is {steps} physics steps, "
                f"more than {MAX_EPISODE_STEPS}; lower 'time_limit_factor' or "
                "'min_time_limit', or raise 'v_max' or 'dt'")
        return self


def env_key_table() -> str:
    """The Markdown key table of docs/env.md, generated from :class:`EnvConfig`."""
    head = ["| key | default | range | meaning [unit] |", "|---|---|---|---|"]
    return "\n".join(head + key_table(EnvConfig)) + "\n"


#: the markers around the generated key table in docs/env.md
DOC_BEGIN = "<!-- env config keys: generated from crowdnav_mif.envs.schema.EnvConfig -->"
DOC_END = "<!-- end of env config keys -->"


def with_key_table(doc: str) -> str:
    """``doc`` (docs/env.md's text) with its key table between the markers regenerated.

    Raises:
        ValueError: the markers are missing.
    """
    head, sep, rest = doc.partition(DOC_BEGIN)
    _, sep2, tail = rest.partition(DOC_END)
    if not (sep and sep2):
        raise ValueError(f"no '{DOC_BEGIN}' ... '{DOC_END}' block to regenerate")
    return f"{head}{DOC_BEGIN}\n{env_key_table()}{DOC_END}{tail}"
