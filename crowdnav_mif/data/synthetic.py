"""Synthetic Edinburgh-Forum crowd: the embedded default dataset (paper §IV, §IV-E).

People arrive as a Poisson process. Each enters inside one of the 34 goal regions of
:mod:`crowdnav_mif.forum` and walks to a target point inside another region, at a preferred
speed drawn from a truncated normal in 0.8-1.6 m/s, steered by pysocialforce's social force
model (:mod:`crowdnav_mif.data.synthetic_forces`). Paths curve through an optional off-chord
via point (large-scale curvature) and a correlated random acceleration (sway); recorded
positions carry a small tracker jitter. A configurable share changes its mind mid-way (paper
§IV-E): the row of the change and the original goal are labelled on the :class:`Track`.
People leave the scene when they reach their target, inside the goal region.

Example::

    from crowdnav_mif.data.synthetic import generate_day
    ds = generate_day(seed=0, duration_s=600.0)       # ~300 people, dt = 0.1 s
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crowdnav_mif import forum
from crowdnav_mif.config import ConfigError, merge_config
from crowdnav_mif.data.synthetic_forces import ARRIVAL_RADIUS, SocialForceStepper
from crowdnav_mif.data.types import DT, Dataset, DayReport, Track

_N = forum.N_INTENTIONS
_FLOOR_LO = np.array(forum.FLOOR[:2])
_FLOOR_HI = np.array(forum.FLOOR[2:])


def default_config() -> dict[str, Any]:
    """The synthetic crowd's parameters (units in comments); override any subset.

    Returns:
        A new dict; pass a partial copy to :func:`generate_day` as ``config``.
    """
    return {
        "arrival_rate": 0.6,  # [1/s] Poisson arrivals (0.6/s -> ~5 present, ~360 per 10 min)
        "n_people": None,  # int: exactly this many arrivals (times still uniform), not Poisson
        "speed_mean": 1.4,  # [m/s] preferred speed: normal, truncated to speed_range
        "speed_std": 0.2,  # [m/s]
        "speed_range": [0.8, 1.6],  # [m/s]
        "min_goal_ring_distance": 3,  # [regions] entry to goal, counted around the ring
        "change_share": 0.1,  # share of people who change intention mid-way (§IV-E)
        "change_progress": [0.3, 0.6],  # change after this fraction of the expected walk time
        "min_change_ring_distance": 4,  # [regions] first goal to new goal, around the ring
        "min_change_distance": 3.0,  # [m] new goal centre from the position at the change
        "via_share": 0.8,  # share walking through one off-chord via point (curvature)
        "via_offset_std": 0.25,  # [fraction of chord] lateral via offset, clipped to ±0.4
        "via_radius": 1.0,  # [m] head for the goal once this close to the via point
        "noise_std": 0.5,  # [m/s^2] stationary std of the correlated (OU) acceleration
        "noise_tau": 2.0,  # [s] correlation time of that acceleration
        "sway_amplitude": 0.03,  # [m] lateral gait sway of recorded positions
        "sway_frequency": 0.9,  # [Hz] its mean frequency (±15 % per person)
        "position_noise": 0.02,  # [m] iid tracker jitter on recorded positions
        "target_margin": 0.6,  # [m] target points lie this far inside their region's edges
        "spawn_clearance": 0.6,  # [m] entry waits until nobody is this close to the entry
        "max_entry_wait_s": 5.0,  # [s] arrivals blocked longer than this are dropped
        "max_track_s": 90.0,  # [s] people still walking after this leave unlabelled
        "finish_tracks": True,  # after duration_s, keep stepping until everyone has left
        "relaxation_time": 0.5,  # [s] pysocialforce desired-force relaxation time
        "social_force": {  # pysocialforce [social_force] (Moussaïd et al. 2009)
            "factor": 5.1,
            "lambda_importance": 2.0,
            "gamma": 0.35,
            "n": 2,
            "n_prime": 3,
        },
    }


def _resolve(config: dict[str, Any] | None) -> dict[str, Any]:
    """Merge ``config`` onto the defaults and check the values (errors name the key)."""
    cfg = merge_config(default_config(), config, where="synthetic config")
    checks = {
        "arrival_rate": cfg["arrival_rate"] >= 0.0,
        "speed_range": 0.0 < cfg["speed_range"][0] < cfg["speed_range"][1],
        "speed_std": cfg["speed_std"] > 0.0,
        "min_goal_ring_distance": 1 <= cfg["min_goal_ring_distance"] <= _N // 2,
        "change_share": 0.0 <= cfg["change_share"] <= 1.0,
        "change_progress": 0.0 < cfg["change_progress"][0] <= cfg["change_progress"][1] < 1.0,
        "min_change_ring_distance": 1 <= cfg["min_change_ring_distance"] <= _N // 2,
        "via_share": 0.0 <= cfg["via_share"] <= 1.0,
        "noise_tau": cfg["noise_tau"] > 0.0,
        "target_margin": ARRIVAL_RADIUS <= cfg["target_margin"] <= forum.REGION_SIZE / 2,
        "max_track_s": cfg["max_track_s"] > 0.0,
        "n_people": cfg["n_people"] is None or int(cfg["n_people"]) >= 0,
    }
    for key, ok in checks.items():
        if not ok:
            raise ConfigError(f"invalid value for '{key}' in synthetic config: {cfg[key]!r}")
    return cfg


@dataclass
class _People:
    """Per-person plans drawn before the simulation (arrays of length n_people)."""

    arrival: np.ndarray  # (n,) int, grid step of arrival
    entry: np.ndarray  # (n,) int, entry region
    goal: np.ndarray  # (n,) int, first goal region
    speed: np.ndarray  # (n,) [m/s]
    start: np.ndarray  # (n, 2) [m]
    target: np.ndarray  # (n, 2) [m]
    via: np.ndarray  # (n, 2) [m]; NaN where no via point
    change_after: np.ndarray  # (n,) int, steps after entry; -1 no change
    change_u: np.ndarray  # (n, 3) uniforms: new-goal choice, target offset (x, y)

    @property
    def n(self) -> int:
        """Number of people."""
        return int(self.arrival.size)


def ring_distance(a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
    """Distance between intentions counted around the ring of 34 regions (0..17)."""
    d = np.abs(np.asarray(a) - np.asarray(b)) % _N
    return np.minimum(d, _N - d)


def _truncated_normal(
    rng: np.random.Generator, mean: float, std: float, lo: float, hi: float, n: int
) -> np.ndarray:
    """Normal draws redrawn until inside [lo, hi] (rejection; exact truncated normal)."""
    out = rng.normal(mean, std, n)
    bad = (out < lo) | (out > hi)
    while bad.any():
        out[bad] = rng.normal(mean, std, int(bad.sum()))
        bad = (out < lo) | (out > hi)
    return out


def _entry_points(regions: np.ndarray, u: np.ndarray, margin: float = 0.15) -> np.ndarray:
    """Points in region ∩ floor, both shrunk by ``margin`` [m], from uniforms ``u`` (n, 2)."""
    corner = forum.REGION_CORNERS[regions]
    lo = np.maximum(corner, _FLOOR_LO) + margin
    hi = np.minimum(corner + forum.REGION_SIZE, _FLOOR_HI) - margin
    return lo + u * (hi - lo)


def _targets(regions: np.ndarray, u: np.ndarray, margin: float) -> np.ndarray:
    """Target points inside the regions, ``margin`` [m] from their edges, from uniforms u."""
    return forum.REGION_CORNERS[regions] + margin + u * (forum.REGION_SIZE - 2.0 * margin)


def _via_points(
    rng: np.random.Generator, start: np.ndarray, target: np.ndarray, cfg: dict[str, Any]
) -> np.ndarray:
    """Off-chord via points (NaN for people without one), kept 1 m inside the floor."""
    n = start.shape[0]
    chord = target - start
    length = np.linalg.norm(chord, axis=1, keepdims=True)
    normal = np.stack([-chord[:, 1], chord[:, 0]], axis=1) / np.maximum(length, 1e-9)
    frac = rng.uniform(0.3, 0.7, (n, 1))
    offset = np.clip(rng.normal(0.0, cfg["via_offset_std"], (n, 1)), -0.4, 0.4) * length
    via = np.clip(start + frac * chord + offset * normal, _FLOOR_LO + 1.0, _FLOOR_HI - 1.0)
    via[rng.uniform(size=n) >= cfg["via_share"]] = np.nan
    return via


def _draw_people(
    rng: np.random.Generator, n: int, arrival: np.ndarray, cfg: dict[str, Any]
) -> _People:
    """Draw ``n`` people's plans (entry, goal, speed, points, via, change) from ``rng``."""
    d_min = int(cfg["min_goal_ring_distance"])
    entry = rng.integers(0, _N, n)
    goal = (entry + rng.integers(d_min, _N - d_min + 1, n)) % _N
    lo, hi = cfg["speed_range"]
    speed = _truncated_normal(rng, cfg["speed_mean"], cfg["speed_std"], lo, hi, n)
    start = _entry_points(entry, rng.uniform(size=(n, 2)))
    target = _targets(goal, rng.uniform(size=(n, 2)), cfg["target_margin"])
    via = _via_points(rng, start, target, cfg)
    has_via = ~np.isnan(via[:, 0])
    path = np.where(
        has_via,
        np.linalg.norm(np.nan_to_num(via) - start, axis=1)
        + np.linalg.norm(target - np.nan_to_num(via), axis=1),
        np.linalg.norm(target - start, axis=1),
    )
    p_lo, p_hi = cfg["change_progress"]
    change_after = np.rint(rng.uniform(p_lo, p_hi, n) * path / speed / DT).astype(np.int64)
    change_after[rng.uniform(size=n) >= cfg["change_share"]] = -1
    return _People(
        arrival=np.asarray(arrival, dtype=np.int64), entry=entry, goal=goal, speed=speed,
        start=start, target=target, via=via, change_after=change_after,
        change_u=rng.uniform(size=(n, 3)),
    )


def _new_goal(first: int, pos: np.ndarray, u: float, cfg: dict[str, Any]) -> int:
    """A new goal far from the first one (ring) and from the current position (metres)."""
    ids = np.arange(_N)
    far_ring = ring_distance(ids, first) >= int(cfg["min_change_ring_distance"])
    far = np.linalg.norm(forum.REGION_CENTRES - pos, axis=1) >= cfg["min_change_distance"]
    cand = ids[far_ring & far] if (far_ring & far).any() else ids[far_ring]
    return int(cand[min(int(u * cand.size), cand.size - 1)])


@dataclass
class _Outcome:
    """What the simulation produced for each person (arrays of length n_people)."""

    length: np.ndarray  # (n,) int, rows recorded; 0 = never entered
    start_step: np.ndarray  # (n,) int, grid step of the first row
    goal: np.ndarray  # (n,) int, goal at the end (the new one after a change)
    change_row: np.ndarray  # (n,) int, row of the change; -1 none
    status: np.ndarray  # (n,) int, one of the _ST_* codes
    log_ids: list[np.ndarray] = field(default_factory=list)  # per record: person indices
    log_xy: list[np.ndarray] = field(default_factory=list)  # per record: positions [m]

    def record(self, idx: np.ndarray, xy: np.ndarray) -> None:
        """Append one row (positions ``xy`` (k, 2) [m]) for each of the people ``idx``."""
        self.log_ids.append(idx)
        self.log_xy.append(xy)
        self.length[idx] += 1

    def rows(self) -> list[np.ndarray]:
        """Every person's recorded positions in time order, (length[i], 2) [m] each."""
        if not self.log_ids:
            return [np.zeros((0, 2)) for _ in self.length]
        ids, xy = np.concatenate(self.log_ids), np.concatenate(self.log_xy)
        xy = xy[np.argsort(ids, kind="stable")]  # stable: time order within each person
        return np.split(xy, np.cumsum(self.length)[:-1])


_ST_PENDING, _ST_ACTIVE, _ST_ARRIVED, _ST_TIMEOUT, _ST_TRUNCATED, _ST_BLOCKED = range(6)


class _Simulation:
    """Steps a crowd of planned people on the 0.1 s grid (one social-force stepper)."""

    def __init__(
        self, people: _People, cfg: dict[str, Any], rng: np.random.Generator, social: bool
    ) -> None:
        self.p, self.cfg, self.rng, self.social = people, cfg, rng, social
        self.stepper = SocialForceStepper(
            DT, social=social, social_params=cfg["social_force"],
            relaxation_time=cfg["relaxation_time"],
        )
        n, self.max_rows = people.n, int(round(cfg["max_track_s"] / DT)) + 1
        self.out = _Outcome(
            length=np.zeros(n, np.int64),
            start_step=np.full(n, -1, np.int64), goal=people.goal.copy(),
            change_row=np.full(n, -1, np.int64), status=np.zeros(n, np.int64),
        )
        self.pos, self.vel = people.start.copy(), np.zeros((n, 2))
        self.target = people.target.copy()
        self.via_pending = ~np.isnan(people.via[:, 0])
        self.noise = np.zeros((n, 2))
        self.decay = float(np.exp(-DT / cfg["noise_tau"]))
        self.queue = [int(i) for i in np.argsort(people.arrival, kind="stable")]

    def waypoints(self, idx: np.ndarray) -> np.ndarray:
        """Current waypoint of the people ``idx``: the via point while pending, else target."""
        return np.where(self.via_pending[idx, None], self.p.via[idx], self.target[idx])

    def spawn_due(self, t: int) -> None:
        """Let in everyone due by step ``t`` whose entry point is clear; drop long waits."""
        active = np.flatnonzero(self.out.status == _ST_ACTIVE)
        wait_max = int(round(self.cfg["max_entry_wait_s"] / DT))
        n_due = int(np.searchsorted(self.p.arrival[self.queue], t, side="right"))
        waiting = []
        for i in self.queue[:n_due]:
            others = self.pos[active]
            if self.social and others.size and np.min(
                np.linalg.norm(others - self.pos[i], axis=1)
            ) < self.cfg["spawn_clearance"]:
                if t - self.p.arrival[i] >= wait_max:
                    self.out.status[i] = _ST_BLOCKED
                else:
                    waiting.append(i)
                continue
            self._enter(i, t)
            active = np.append(active, i)
        self.queue = waiting + self.queue[n_due:]

    def _enter(self, i: int, t: int) -> None:
        """Person ``i`` appears at its start point, walking towards its first waypoint."""
        head = self.waypoints(np.array([i]))[0] - self.pos[i]
        self.vel[i] = self.p.speed[i] * head / max(float(np.linalg.norm(head)), 1e-9)
        self.noise[i] = self.rng.normal(0.0, self.cfg["noise_std"], 2)
        self.out.status[i], self.out.start_step[i] = _ST_ACTIVE, t
        self.out.record(np.array([i]), self.pos[i][None].copy())

    def step(self) -> None:
        """One social-force step of everyone present, then arrivals, via points, changes."""
        idx = np.flatnonzero(self.out.status == _ST_ACTIVE)
        if idx.size == 0:
            return
        b = self.cfg["noise_std"] * np.sqrt(1.0 - self.decay**2)
        self.noise[idx] = self.decay * self.noise[idx] + b * self.rng.normal(size=(idx.size, 2))
        pos, vel = self.stepper.step(
            self.pos[idx], self.vel[idx], self.waypoints(idx), self.p.speed[idx], self.noise[idx]
        )
        clipped = np.clip(pos, _FLOOR_LO, _FLOOR_HI)  # the camera image: nobody walks out
        vel[clipped != pos] = 0.0
        self.pos[idx], self.vel[idx] = clipped, vel
        self.out.record(idx, clipped)
        self._update_plans(idx)

    def _update_plans(self, idx: np.ndarray) -> None:
        """Via-point switches, intention changes, arrivals and timeouts of the people idx."""
        p, out = self.p, self.out
        near_via = np.linalg.norm(self.pos[idx] - p.via[idx], axis=1) < self.cfg["via_radius"]
        self.via_pending[idx[near_via]] = False
        for i in idx[(p.change_after[idx] >= 0) & (out.length[idx] - 1 == p.change_after[idx])]:
            self._change(int(i))
        dist = np.linalg.norm(self.pos[idx] - self.target[idx], axis=1)
        arrived = (dist < ARRIVAL_RADIUS) & ~self.via_pending[idx]
        out.status[idx[arrived]] = _ST_ARRIVED
        out.status[idx[~arrived & (out.length[idx] >= self.max_rows)]] = _ST_TIMEOUT

    def _change(self, i: int) -> None:
        """Person ``i`` changes intention now (§IV-E): new goal, new target, no via point."""
        u = self.p.change_u[i]
        new = _new_goal(int(self.p.goal[i]), self.pos[i], float(u[0]), self.cfg)
        self.target[i] = _targets(np.array([new]), u[None, 1:], self.cfg["target_margin"])[0]
        self.out.goal[i], self.out.change_row[i] = new, self.out.length[i] - 1
        self.via_pending[i] = False

    def run(self, n_arrival_steps: int, finish: bool) -> _Outcome:
        """Step until arrivals stop and (if ``finish``) everyone has left."""
        t, t_end = 0, n_arrival_steps + (self.max_rows if finish else 0)
        while t < t_end:
            if t < n_arrival_steps:
                self.spawn_due(t)
            elif self.queue:
                self.out.status[self.queue] = _ST_BLOCKED
                self.queue = []
            if t + 1 >= t_end or (
                t >= n_arrival_steps and not (self.out.status == _ST_ACTIVE).any()
            ):
                break  # the next row would be past the end, or nobody is left
            self.step()
            t += 1
        self.out.status[self.out.status == _ST_ACTIVE] = _ST_TRUNCATED
        return self.out


def _tracks(
    out: _Outcome, people: _People, rng: np.random.Generator, cfg: dict[str, Any], prefix: str,
    day: str,
) -> list[Track]:
    """Track objects of everyone who entered, with tracker jitter and intention labels."""
    tracks, rows = [], out.rows()
    for i in np.flatnonzero(out.length > 0):
        xy = _observed(rows[i], rng, cfg)
        xy.setflags(write=False)
        final = int(forum.region_of(xy[-1]))
        changed = out.change_row[i] >= 0
        tracks.append(
            Track(
                track_id=f"{prefix}:{i}", day=day, start_step=int(out.start_step[i]), xy=xy,
                intention=final, change_step=int(out.change_row[i]),
                first_intention=int(people.goal[i]) if changed else final,
            )
        )
    return tracks


def _observed(xy: np.ndarray, rng: np.random.Generator, cfg: dict[str, Any]) -> np.ndarray:
    """Recorded positions (T, 2) [m]: simulated ones plus lateral gait sway and jitter."""
    heading = np.gradient(xy, axis=0) if xy.shape[0] > 1 else np.zeros_like(xy)
    normal = np.stack([-heading[:, 1], heading[:, 0]], axis=1)
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-9)
    freq = cfg["sway_frequency"] * rng.uniform(0.85, 1.15)
    phase = 2.0 * np.pi * (freq * DT * np.arange(xy.shape[0]) + rng.uniform())
    sway = cfg["sway_amplitude"] * np.sin(phase)[:, None] * normal
    return xy + sway + rng.normal(0.0, cfg["position_noise"], xy.shape)


def _seeded_streams(seed: int) -> tuple[np.random.Generator, ...]:
    """Independent generators for plans, dynamics noise and tracker jitter."""
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3))


def generate_day(
    seed: int = 0, duration_s: float = 600.0, config: dict[str, Any] | None = None
) -> Dataset:
    """Simulate one synthetic forum day.

    Args:
        seed: seed of all randomness (same seed and config -> bit-identical tracks).
        duration_s: arrival window [s]; with ``finish_tracks`` the people present at the end
            walk on until they leave, so the last tracks end up to ``max_track_s`` later.
        config: overrides of :func:`default_config` (deep-merged; unknown keys raise
            :class:`crowdnav_mif.config.ConfigError` naming the key).

    Returns:
        A :class:`Dataset` (``source="synthetic"``, ``dt=0.1``) of tracks on one shared grid,
        ``track_id=f"syn{seed}:{k}"`` (k = arrival index), ``day="synthetic"``, with one
        :class:`DayReport`: raw = arrivals, kept = tracks, dropped = arrivals that could not
        enter (``"blocked_entry"``), labelled = tracks ending in a goal region.
    """
    cfg = _resolve(config)
    plan_rng, dyn_rng, jitter_rng = _seeded_streams(seed)
    n_steps = int(round(duration_s / DT))
    n = cfg["n_people"]
    n = int(plan_rng.poisson(cfg["arrival_rate"] * duration_s)) if n is None else int(n)
    # A homogeneous Poisson process: given the count, arrival times are iid uniform.
    arrival = np.sort(plan_rng.integers(0, max(n_steps, 1), n))
    people = _draw_people(plan_rng, n, arrival, cfg)
    out = _Simulation(people, cfg, dyn_rng, social=True).run(n_steps, cfg["finish_tracks"])
    tracks = _tracks(out, people, jitter_rng, cfg, f"syn{seed}", "synthetic")
    report = DayReport(day="synthetic", raw=n, kept=len(tracks))
    blocked = int((out.status == _ST_BLOCKED).sum())
    if blocked:
        report.drop("blocked_entry", blocked)
    report.labelled = sum(t.labelled for t in tracks)
    return Dataset(tracks=tracks, dt=DT, reports=[report], source="synthetic")


def intention_change_tracks(
    n: int, seed: int = 0, config: dict[str, Any] | None = None, max_tries: int = 5
) -> list[Track]:
    """Single-person tracks that each change intention once, mid-way (paper §IV-E).

    Everyone walks alone (no social force), all from step 0; each changes goal after
    ``change_progress`` of the expected walk (default 30-60 %), to a goal at least
    ``min_change_ring_distance`` regions from the first one. Only tracks whose change
    happened and that end inside the new goal region are returned.

    Args:
        n: number of tracks wanted.
        seed: seed (same seed and config -> bit-identical tracks).
        config: overrides of :func:`default_config` (``change_share`` is forced to 1).
        max_tries: batches to draw before giving up on reaching ``n``.

    Returns:
        ``n`` tracks (``day="synthetic-change"``, ``track_id=f"synchange{seed}:{k}"``,
        ``start_step=0``) with ``change_step`` in ``[1, T-1)`` and
        ``first_intention != intention``.

    Raises:
        RuntimeError: fewer than ``n`` valid tracks after ``max_tries`` batches.
    """
    cfg = _resolve(config)
    cfg["change_share"] = 1.0
    plan_rng, dyn_rng, jitter_rng = _seeded_streams(seed)
    found: list[Track] = []
    for _ in range(max_tries):
        m = int(np.ceil((n - len(found)) * 1.2)) + 1
        people = _draw_people(plan_rng, m, np.zeros(m, np.int64), cfg)
        out = _Simulation(people, cfg, dyn_rng, social=False).run(1, finish=True)
        for tr in _tracks(out, people, jitter_rng, cfg, "tmp", "synthetic-change"):
            ok = 0 < tr.change_step < tr.n - 1 and tr.intention >= 0
            if ok and tr.first_intention != tr.intention and len(found) < n:
                found.append(_renamed(tr, f"synchange{seed}:{len(found)}"))
        if len(found) == n:
            return found
    raise RuntimeError(f"only {len(found)} of {n} intention-change tracks after {max_tries} tries")


def _renamed(track: Track, track_id: str) -> Track:
    """A copy of ``track`` under another id."""
    return Track(
        track_id=track_id, day=track.day, start_step=track.start_step, xy=track.xy,
        intention=track.intention, change_step=track.change_step,
        first_intention=track.first_intention,
    )


def crowd_stats(dataset: Dataset, window: tuple[float, float] | None = None) -> dict[str, Any]:
    """Summary figures of a (synthetic or real) day, for tests, docs and the benchmark.

    Args:
        dataset: one day's tracks on a shared grid.
        window: time window [s] for the concurrency figures; default the whole day.

    Returns:
        dict with ``n_tracks``; ``speed_mean``, ``speed_std``, ``speed_p05``, ``speed_p95``
        (per-track mean speed = path length / duration) [m/s]; ``share_in_region`` and
        ``share_changed`` (fractions of tracks); ``present_min``, ``present_median``,
        ``present_p95``, ``present_max`` (people present per 0.1 s step within the window).
    """
    tracks = dataset.tracks
    if not tracks:
        raise ValueError("crowd_stats: the dataset has no tracks")
    speeds = np.array([_mean_speed(t.xy, dataset.dt) for t in tracks if t.n > 1])
    starts = np.array([t.start_step for t in tracks])
    ends = np.array([t.end_step for t in tracks])
    lo, hi = (0, int(ends.max())) if window is None else (
        int(round(window[0] / dataset.dt)), int(round(window[1] / dataset.dt))
    )
    grid = np.zeros(max(int(ends.max()), hi) + 1, np.int64)
    np.add.at(grid, starts, 1)
    np.add.at(grid, ends, -1)
    present = np.cumsum(grid)[lo:hi]
    return {
        "n_tracks": len(tracks),
        "speed_mean": float(speeds.mean()),
        "speed_std": float(speeds.std()),
        "speed_p05": float(np.percentile(speeds, 5)),
        "speed_p95": float(np.percentile(speeds, 95)),
        "share_in_region": float(np.mean([t.labelled for t in tracks])),
        "share_changed": float(np.mean([t.change_step >= 0 for t in tracks])),
        "present_min": int(present.min()),
        "present_median": float(np.median(present)),
        "present_p95": float(np.percentile(present, 95)),
        "present_max": int(present.max()),
    }


def _mean_speed(xy: np.ndarray, dt: float) -> float:
    """Path length over duration [m/s] of positions (T, 2) sampled every dt [s]."""
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() / ((xy.shape[0] - 1) * dt))
