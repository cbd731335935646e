"""Intention-aware linear model (ILM, paper §III-B) and the motion-model protocol.

ILM draws a straight line from the last observed position ``x_t`` to a goal ``g`` and walks
it in ``T_g`` equal steps, so ``x~_{t+k} = x_t + (g - x_t) k / T_g`` for k = 1..T_g: the
first forecast point is one step ahead of ``x_t`` and the last is ``g`` itself. (The public
reference code shifts this forecast by one step; we do not.)

The time-to-go heuristic (Algorithm 2) divides the distance from ``x_t`` to the target by the
mean displacement magnitude over the whole observed history. The MIF measures it to the goal
*region's centre* (the reference code used the region's corner, a known bug).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

#: fallback speed when a history has a single point [m/s]
DEFAULT_SPEED: float = 1.2
#: time-to-go bounds [steps]
MIN_T_GO: int = 1
MAX_T_GO: int = 600


def mean_step(history: np.ndarray, dt: float = 0.1) -> float:
    """Mean displacement magnitude per step over ``history`` (T, 2) [m/step], > 0."""
    if len(history) < 2:
        return DEFAULT_SPEED * dt
    steps = np.linalg.norm(np.diff(history, axis=0), axis=1)
    return max(float(steps.mean()), 1e-3)


def time_to_go(history: np.ndarray, targets: np.ndarray, dt: float = 0.1) -> np.ndarray:
    """Heuristic remaining steps from ``history[-1]`` to each target (Algorithm 2).

    Args:
        history: observed positions [m], shape (T, 2).
        targets: target positions [m], shape (n, 2) (region centres in the MIF).
        dt: time step [s] (only used for the single-point fallback speed).

    Returns:
        int64 array (n,), clipped to [MIN_T_GO, MAX_T_GO].
    """
    with np.errstate(over="ignore", invalid="ignore"):
        dist = np.linalg.norm(np.asarray(targets, np.float64) - history[-1], axis=-1)
        ratio = dist / mean_step(history, dt)
    if not np.all(np.isfinite(ratio)):  # e.g. coordinates of 1e200 m: inf / inf
        from crowdnav_mif.predictors.base import PredictorError

        raise PredictorError(
            "time-to-go is not finite (observed positions too large: "
            f"last point {history[-1].tolist()} m)"
        )
    return np.clip(np.rint(ratio), MIN_T_GO, MAX_T_GO).astype(np.int64)


def ilm_future(
    last: np.ndarray, goals: np.ndarray, t_go: np.ndarray, max_steps: int | None = None
) -> np.ndarray:
    """ILM nominal future, padded.

    Args:
        last: last observed position(s) [m], shape (2,) or (B, 2).
        goals: goal positions [m], shape (B, 2).
        t_go: steps to reach each goal, shape (B,), >= 1.
        max_steps: length L of the output (default ``max(t_go)``).

    Returns:
        (B, L, 2) positions at t+1..t+L [m]; after step ``t_go[b]`` the row stays at the goal.
    """
    goals = np.asarray(goals, np.float64)
    t_go = np.maximum(np.asarray(t_go, np.int64), 1)
    length = int(max_steps if max_steps is not None else t_go.max(initial=1))
    last = np.broadcast_to(np.asarray(last, np.float64), goals.shape)
    k = np.arange(1, length + 1, dtype=np.float64)[None, :]  # (1, L)
    frac = np.minimum(k / t_go[:, None], 1.0)[..., None]  # (B, L, 1)
    return last[:, None, :] + frac * (goals - last)[:, None, :]


class MotionModel(Protocol):
    """Intention-aware motion model ``f(x_{1:t}, g, T_g)`` used by the MIF (Algorithm 2)."""

    name: str

    def predict_future(
        self,
        observed: Sequence[np.ndarray],
        goals: np.ndarray,
        t_go: np.ndarray,
        max_steps: int | None = None,
    ) -> np.ndarray:
        """Future positions for each (history, goal, time-to-go) row.

        Args:
            observed: B histories [m], each (T_b, 2), T_b >= 1.
            goals: (B, 2) goal positions [m].
            t_go: (B,) steps to the goal, >= 1.
            max_steps: output length L (default ``max(t_go)``); longer nominal trajectories
                are still computed in full when the model needs them (the bidirectional WLSTM).

        Returns:
            (B, L, 2) positions at t+1..t+L [m], rows past ``t_go[b]`` held at the last point.
        """
        ...


class ILMModel:
    """The ILM as a :class:`MotionModel` (no learning, no torch)."""

    name = "ilm"

    def predict_future(
        self,
        observed: Sequence[np.ndarray],
        goals: np.ndarray,
        t_go: np.ndarray,
        max_steps: int | None = None,
    ) -> np.ndarray:
        """See :meth:`MotionModel.predict_future`."""
        last = np.stack([np.asarray(h, np.float64)[-1] for h in observed])
        return ilm_future(last, goals, t_go, max_steps)


def goal_conditioned_prediction(
    ids: np.ndarray,
    histories: list[np.ndarray],
    horizon: int,
    model: MotionModel,
    dt: float = 0.1,
):  # -> Prediction (imported lazily to keep this module free of the base's imports)
    """One sample per intention: the model's forecast toward each region centre.

    Used by the stand-alone goal-conditioned predictors (``ilm``, ``ilstm``, ``wlstm``):
    without a filter they know nothing of the intention, so the 34 samples are equally
    weighted and the belief is uniform. Shapes as in :class:`~.base.Prediction` with S = 34.
    """
    from crowdnav_mif.forum import N_INTENTIONS, REGION_CENTRES
    from crowdnav_mif.predictors.base import Prediction, uniform_belief

    n = len(ids)
    obs, goals, tgo = [], [], []
    for h in histories:
        obs += [h] * N_INTENTIONS
        goals.append(REGION_CENTRES)
        tgo.append(time_to_go(h, REGION_CENTRES, dt))
    fut = model.predict_future(obs, np.concatenate(goals), np.concatenate(tgo), horizon)
    return Prediction(
        ids=np.asarray(ids, np.int64).copy(),
        positions=fut.reshape(n, N_INTENTIONS, horizon, 2),
        weights=np.full((n, N_INTENTIONS), 1.0 / N_INTENTIONS),
        intention=np.tile(np.arange(N_INTENTIONS, dtype=np.int64), (n, 1)),
        belief=uniform_belief(n),
    )
