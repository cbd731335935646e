"""Forecast summaries: what a forecast observation holds and how a prediction is reduced to it.

:class:`ForecastSpec` fixes the horizon, the kept horizon points, the number of intention
trajectories and the forecast stride; :func:`summarise` turns a :class:`Prediction` into a
:class:`ForecastFrame` (top-N intention trajectories, their probabilities and labels, the
belief). Used by every forecast source (:mod:`envs.forecast_cache`) and by the on-disk cache
(:mod:`envs.cache_store`, :mod:`envs.cache_build`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crowdnav_mif.forum import N_INTENTIONS
from crowdnav_mif.predictors import Prediction, Predictor, PredictorError


@dataclass(frozen=True)
class ForecastSpec:
    """What a forecast observation holds.

    Attributes:
        horizon: predicted steps at the data dt (e.g. 40 = 4 s).
        n_points: sub-sampled horizon points H (evenly spaced, last = horizon).
        top_n: intention trajectories kept per pedestrian.
        stride: episode steps between forecasts (the env's frame_skip).
        seed: rng seed of the cached predictor run.
    """

    horizon: int = 40
    n_points: int = 8
    top_n: int = 3
    stride: int = 2
    seed: int = 0

    @property
    def sub(self) -> np.ndarray:
        """Indices into the horizon axis of the kept points, shape (n_points,)."""
        k = np.arange(1, self.n_points + 1) * self.horizon / self.n_points
        return np.maximum(np.rint(k).astype(np.int64) - 1, 0)


@dataclass
class ForecastFrame:
    """Forecast summaries for a set of pedestrians (float32, absolute world positions).

    Attributes:
        traj: positions [m], shape (n, top_n, n_points, 2).
        prob: probability of each trajectory, shape (n, top_n); 0 marks padding.
        label: intention of each trajectory, shape (n, top_n), -1 none.
        belief: shape (n, 34).
    """

    traj: np.ndarray
    prob: np.ndarray
    label: np.ndarray
    belief: np.ndarray

    @staticmethod
    def zeros(n: int, spec: ForecastSpec) -> ForecastFrame:
        """An all-zero frame (padding)."""
        return ForecastFrame(
            traj=np.zeros((n, spec.top_n, spec.n_points, 2), np.float32),
            prob=np.zeros((n, spec.top_n), np.float32),
            label=np.full((n, spec.top_n), -1, np.int16),
            belief=np.zeros((n, N_INTENTIONS), np.float32),
        )


def summarise(pred: Prediction, spec: ForecastSpec) -> ForecastFrame:
    """Top-N intention trajectories of a prediction.

    Samples with an intention label are grouped by it (probability = summed weight,
    trajectory = weighted mean); unlabelled samples are groups of their own. The ``top_n``
    most probable groups are kept, best first, padded with probability 0.
    """
    n, s = pred.weights.shape
    out = ForecastFrame.zeros(n, spec)
    if n == 0:
        return out
    pos = pred.positions[:, :, spec.sub]  # (n, S, H, 2)
    if not (pred.intention >= 0).any():  # no labels: every sample is its own group
        top = np.argsort(-pred.weights, axis=1, kind="stable")[:, : spec.top_n]
        k, rows = top.shape[1], np.arange(n)[:, None]
        prob = pred.weights[rows, top]
        out.traj[:, :k] = np.where((prob > 0)[..., None, None], pos[rows, top], 0.0)
        out.prob[:, :k] = prob
        out.belief[:] = pred.belief
        return out
    key = np.where(pred.intention >= 0, pred.intention, N_INTENTIONS + np.arange(s))
    rows = np.repeat(np.arange(n), s)
    gw = np.zeros((n, N_INTENTIONS + s))
    np.add.at(gw, (rows, key.ravel()), pred.weights.ravel())
    gpos = np.zeros((n, N_INTENTIONS + s) + pos.shape[2:])
    weighted = (pred.weights[..., None, None] * pos).reshape(-1, *pos.shape[2:])
    np.add.at(gpos, (rows, key.ravel()), weighted)
    top = np.argsort(-gw, axis=1, kind="stable")[:, : spec.top_n]
    k = top.shape[1]
    prob = np.take_along_axis(gw, top, axis=1)
    traj = gpos[np.arange(n)[:, None], top] / np.maximum(prob, 1e-12)[..., None, None]
    valid = prob > 0
    out.traj[:, :k] = np.where(valid[..., None, None], traj, 0.0)
    out.prob[:, :k] = prob
    out.label[:, :k] = np.where(valid & (top < N_INTENTIONS), top, -1)
    out.belief[:] = pred.belief
    return out


def forecast_frame(predictor: Predictor, ids: np.ndarray, spec: ForecastSpec) -> ForecastFrame:
    """``summarise(run_predictor(predictor, ids, spec.horizon), spec)``, fast where it can.

    A predictor with ``predict_summary(horizon, sub, top_n)`` (the MIF) gives the same summary
    to float rounding without materialising its (n, M, horizon, 2) samples; it answers None
    when it already predicted this step.
    """
    fast = getattr(predictor, "predict_summary", None)
    if fast is None:
        return summarise(run_predictor(predictor, ids, spec.horizon), spec)
    if not np.array_equal(getattr(predictor, "_ids", ids), ids):
        raise PredictorError(f"predictor '{predictor.name}' answered for other pedestrians")
    try:
        out = fast(spec.horizon, spec.sub, spec.top_n)
    except PredictorError:
        raise
    except Exception as exc:
        raise PredictorError(f"predictor '{predictor.name}' failed: {exc}") from exc
    if out is None:  # the predictor already predicted this step: summarise that
        return summarise(run_predictor(predictor, ids, spec.horizon), spec)
    traj, prob, label, belief = out
    if not (np.all(np.isfinite(traj)) and np.all(np.isfinite(prob))
            and np.all(np.isfinite(belief))):
        raise PredictorError(f"predictor '{predictor.name}' summary is not finite")
    return ForecastFrame(traj=traj.astype(np.float32), prob=prob.astype(np.float32),
                         label=label.astype(np.int16), belief=belief.astype(np.float32))


def run_predictor(predictor: Predictor, ids: np.ndarray, horizon: int) -> Prediction:
    """``predictor.predict`` with a check that it answered for exactly ``ids``."""
    try:
        pred = predictor.predict(horizon)
    except PredictorError:
        raise
    except Exception as exc:
        raise PredictorError(f"predictor '{predictor.name}' failed: {exc}") from exc
    if not np.array_equal(pred.ids, ids):
        raise PredictorError(f"predictor '{predictor.name}' answered for other pedestrians")
    return pred


FRAME_FIELDS = ("traj", "prob", "label", "belief")


def concat_frames(parts: list[ForecastFrame], spec: ForecastSpec) -> ForecastFrame:
    """Rows of several frames, in order."""
    if not parts:
        return ForecastFrame.zeros(0, spec)
    return ForecastFrame(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in FRAME_FIELDS)
    )
