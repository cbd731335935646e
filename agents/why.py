"""Why a row loses: the pedestrian behind every collision and near miss, and the forecast error.

:class:`WhyProbe` wraps a forum env during a benchmark cell and, at the end of each episode,
turns what it saw into *events*: one per collision (the pedestrian touched) and one per
near miss (every other pedestrian whose surface gap to the robot fell below
:data:`NEAR_MISS_GAP`, at its closest approach). Each event holds

- the pedestrian's behaviour over the :data:`WINDOW_S` before the event, from its recorded
  positions (the track before the episode started, the episode's crowd after):
  :func:`classify_behaviour`;
- the error of the forecast the policy observed for that pedestrian at 1, 2 and 4 s ahead
  (the most probable trajectory against where the pedestrian then was), averaged over the
  last :data:`LAST_DECISIONS` decisions before the event that had a forecast of it. With
  observation ``none`` the "forecast" is the held current position, which is what the
  planner assumes. Replayed pedestrians move on after a collision ends the episode, so the
  truth 4 s ahead exists for every decision.

The probe reads the env's state (its episode crowd, robot path and the forecast frame of
the last observation) and changes nothing, so a cell's episodes are the same with it.
:func:`why_table` tabulates events per row and behaviour.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

#: surface gap [m] below which a pedestrian counts as a near miss
NEAR_MISS_GAP = 0.2
#: seconds of a pedestrian's past that :func:`classify_behaviour` looks at
WINDOW_S = 4.0
#: heading change [deg] between the first and the last second of the window that is a turn
TURN_DEG = 30.0
#: [m/s] below: still; at or above MOVING_SPEED: walking (stopping / starting needs both ends)
STILL_SPEED, MOVING_SPEED = 0.2, 0.5
#: [m/s] change of speed between the first and last second that counts as a speed change
SPEED_CHANGE = 0.3
#: decisions before the event whose forecast errors are averaged
LAST_DECISIONS = 5
#: forecast lead times [s] of the error columns
LEADS_S: tuple[float, ...] = (1.0, 2.0, 4.0)
#: behaviour classes, in table order
BEHAVIOURS: tuple[str, ...] = ("straight", "turning", "stopping/starting", "speed change",
                               "standing", "appeared")


def classify_behaviour(path: np.ndarray, dt: float) -> dict[str, Any]:
    """A pedestrian's behaviour from its positions over the window, (T, 2) [m], NaN absent.

    The first and the last second give a start and an end velocity. Classes, in this order:
    ``appeared`` (under 1 s observed), ``standing`` (both under :data:`STILL_SPEED`),
    ``stopping/starting`` (one end still, the other at least :data:`MOVING_SPEED`),
    ``turning`` (heading change over :data:`TURN_DEG`, both ends moving), ``speed change``
    (speeds differ by more than :data:`SPEED_CHANGE`), else ``straight``.

    Returns:
        ``{"behaviour", "heading_change_deg", "speed_start", "speed_end", "observed_s"}``.
    """
    p = path[np.isfinite(path).all(axis=1)]
    k = int(round(1.0 / dt))
    out = {"behaviour": "appeared", "heading_change_deg": math.nan, "speed_start": math.nan,
           "speed_end": math.nan, "observed_s": max(len(p) - 1, 0) * dt}
    if len(p) <= k:
        return out
    v0, v1 = (p[k] - p[0]) / (k * dt), (p[-1] - p[-1 - k]) / (k * dt)
    s0, s1 = float(np.hypot(*v0)), float(np.hypot(*v1))
    turn = math.nan
    if min(s0, s1) >= STILL_SPEED:
        turn = abs(math.degrees((math.atan2(v1[1], v1[0]) - math.atan2(v0[1], v0[0])
                                 + math.pi) % (2 * math.pi) - math.pi))
    out.update(heading_change_deg=turn, speed_start=s0, speed_end=s1)
    if max(s0, s1) < STILL_SPEED:
        out["behaviour"] = "standing"
    elif min(s0, s1) < STILL_SPEED <= MOVING_SPEED <= max(s0, s1):
        out["behaviour"] = "stopping/starting"
    elif turn > TURN_DEG:
        out["behaviour"] = "turning"
    elif abs(s1 - s0) > SPEED_CHANGE:
        out["behaviour"] = "speed change"
    else:
        out["behaviour"] = "straight"
    return out


def probe_supported(env: gym.Env) -> bool:
    """Whether :class:`WhyProbe` can read ``env`` (the forum env; not the test stand-in)."""
    from crowdnav_mif.envs.crowdnav_env import CrowdNavForumEnv

    return isinstance(env.unwrapped, CrowdNavForumEnv)


class WhyProbe(gym.Wrapper):
    """Records a forum env's episodes for :mod:`agents.why`; ``events`` per finished episode.

    Attributes:
        events: every event of every finished episode (dicts, see the module docstring).
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.events: list[dict[str, Any]] = []
        self._seed: int | None = None
        self._decisions: list[tuple[int, np.ndarray, np.ndarray]] = []

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the env and start a new record."""
        obs, info = self.env.reset(**kwargs)
        self._seed = kwargs.get("seed")
        self._decisions = []
        self._note_decision()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the env; at the episode's end, append its events."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated or truncated:
            self.events += self._finish(info)
        else:
            self._note_decision()
        return obs, reward, terminated, truncated, info

    def _note_decision(self) -> None:
        """The forecast the next action sees: (step, pedestrian ids, top-1 trajectories)."""
        u = self.env.unwrapped
        t_obs = int(u.t - u.t % u.frame_skip)
        near = np.asarray(getattr(u, "_last_near", np.zeros(0, np.int64)), np.int64).copy()
        frame = getattr(u, "_last_forecast", None)
        if frame is None:  # observation "none": pedestrians held where they are
            top = np.repeat(u._episode.pos[t_obs, near][:, None], len(u.spec_f.sub), axis=1)
        else:
            best = np.argmax(frame.prob, axis=1)
            top = np.asarray(frame.traj[np.arange(len(near)), best], np.float64)
            top[frame.prob.max(axis=1) <= 0] = np.nan  # no forecast of this pedestrian
        self._decisions.append((t_obs, near, top))

    def _finish(self, info: Mapping[str, Any]) -> list[dict[str, Any]]:
        """The episode's events (see the module docstring)."""
        u = self.env.unwrapped
        ep = u._episode
        robot = np.asarray(u.stats.path, np.float64)  # physics step t -> robot position
        t_end = len(robot) - 1
        gaps = np.linalg.norm(ep.pos[: t_end + 1] - robot[:, None], axis=2) - u.r_robot - u.r_ped
        gaps = np.where(ep.present[: t_end + 1], gaps, np.inf)
        events = []
        hit = -1
        if info.get("collision"):
            hit = int(np.argmin(gaps[t_end]))
            events.append(self._event("collision", hit, t_end, float(gaps[t_end, hit]),
                                      bool(info.get("at_fault", False))))
        for i in np.flatnonzero(gaps.min(axis=0) < NEAR_MISS_GAP).tolist():
            if i != hit:
                t = int(np.argmin(gaps[:, i]))
                events.append(self._event("near miss", i, t, float(gaps[t, i]), False))
        return events

    def _event(self, kind: str, ped: int, t: int, gap: float, at_fault: bool) -> dict[str, Any]:
        u = self.env.unwrapped
        dt = float(u.dt)
        win = int(round(WINDOW_S / dt))
        ev = {"seed": self._seed, "kind": kind, "ped": ped, "time_s": round(t * dt, 3),
              "gap": round(gap, 4), "at_fault": at_fault,
              **classify_behaviour(_ped_path(u._episode, ped, t - win, t), dt)}
        ev.update(self._errors(ped, t))
        return ev

    def _errors(self, ped: int, t_event: int) -> dict[str, Any]:
        """Mean error of the observed forecast of ``ped`` at each lead, last decisions."""
        u = self.env.unwrapped
        sub, dt, ep = np.asarray(u.spec_f.sub), float(u.dt), u._episode
        cols = {lead: int(np.flatnonzero(np.isclose((sub + 1) * dt, lead))[0])
                if np.isclose((sub + 1) * dt, lead).any() else None for lead in LEADS_S}
        errs: dict[float, list[float]] = {lead: [] for lead in LEADS_S}
        used = 0
        for t_obs, near, top in reversed(self._decisions):
            if used == LAST_DECISIONS:
                break
            row = np.flatnonzero(near == ped)
            if t_obs >= t_event or not len(row) or not np.isfinite(top[row[0]]).all():
                continue
            used += 1
            for lead, c in cols.items():
                step = t_obs + 1 + int(sub[c]) if c is not None else len(ep.pos)
                if step < len(ep.pos) and ep.present[step, ped]:
                    errs[lead].append(float(np.linalg.norm(top[row[0], c] - ep.pos[step, ped])))
        out: dict[str, Any] = {"decisions": used}
        for lead, e in errs.items():
            out[f"err_{lead:g}s"] = round(float(np.mean(e)), 4) if e else math.nan
        return out


def _ped_path(ep: Any, i: int, t0: int, t1: int) -> np.ndarray:
    """Positions of episode pedestrian ``i`` at episode steps t0..t1, (t1 - t0 + 1, 2).

    Steps before the episode come from the recorded track, the others from the episode's
    crowd (the positions the robot met); NaN where the pedestrian was absent.
    """
    out = np.full((t1 - t0 + 1, 2), np.nan)
    xy, off = ep.track(i).xy, int(ep.start_rel[i])
    for t in range(t0, min(t1, -1) + 1):
        if 0 <= t - off < len(xy):
            out[t - t0] = xy[t - off]
    lo = max(t0, 0)
    if lo <= t1:
        seg = ep.pos[lo: t1 + 1, i]
        out[lo - t0: lo - t0 + len(seg)] = np.where(ep.present[lo: t1 + 1, i, None], seg, np.nan)
    return out


def why_table(events: Iterable[Mapping[str, Any]],
              episodes: Mapping[tuple[str, int], int] | None = None) -> list[dict[str, Any]]:
    """Events per (row, density, behaviour): counts and mean forecast errors.

    Args:
        events: events with ``policy`` and ``density`` (as in ``why.csv.gz``).
        episodes: episodes per (row, density), for the per-100-episodes rate (optional).

    Returns:
        One dict per (row, density, behaviour) with events: ``collisions``, ``at fault``,
        ``near misses``, ``share of events %``, ``err 1/2/4 s [m]`` (mean over events with a
        forecast; NaN-free means, ``n/a`` where none).
    """
    groups: dict[tuple[str, int], list[Mapping[str, Any]]] = {}
    for e in events:
        groups.setdefault((str(e["policy"]), int(e["density"])), []).append(e)
    rows = []
    for (policy, density), evs in groups.items():
        for b in BEHAVIOURS:
            sub = [e for e in evs if e["behaviour"] == b]
            if sub:
                rows.append(_why_row(policy, density, b, sub, len(evs), episodes))
    return rows


def _why_row(policy: str, density: int, behaviour: str, sub: Sequence[Mapping[str, Any]],
             total: int, episodes: Mapping[tuple[str, int], int] | None) -> dict[str, Any]:
    coll = [e for e in sub if e["kind"] == "collision"]
    row: dict[str, Any] = {
        "policy": policy, "density": f"x{density}", "behaviour": behaviour,
        "collisions": len(coll), "at fault": sum(_true(e["at_fault"]) for e in coll),
        "near misses": len(sub) - len(coll), "share of events %": round(100 * len(sub) / total, 1),
    }
    if episodes:
        n = episodes.get((policy, density), 0)
        row["per 100 episodes"] = round(100 * len(sub) / n, 1) if n else "n/a"
    for lead in LEADS_S:
        vals = [float(e[f"err_{lead:g}s"]) for e in sub if _finite(e[f"err_{lead:g}s"])]
        row[f"err {lead:g} s [m]"] = round(float(np.mean(vals)), 2) if vals else "n/a"
    return row


def _true(v: Any) -> bool:
    return v is True or str(v) in ("True", "true", "1")


def _finite(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False
