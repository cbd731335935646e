"""Calibrated forecast samples: a learned spread about each intention group's mean.

The tuned MIF's forecasts are blended from one reference forecast (the LSTM) into the
intention-driven ones over the first ``anchor_steps`` (:meth:`MIFPredictor._anchor`), so the
samples of one pedestrian start on one point and the sample set is far narrower than the
forecast error (docs/mif.md, "Calibrated samples"). The calibration widens each *intention
group* (the samples of one pedestrian that share an intention) about its weighted mean
``m_k`` at every future step ``k`` (1-based, [steps]):

- ``"scale"``: ``x'_k = m_k + s_k (x_k - m_k)``, a factor ``s_k >= 1`` per step;
- ``"residual"``: ``x'_k = m_k + sqrt(1 + r_k^2 / v_k) (x_k - m_k)``, ``v_k`` the group's
  weighted per-axis variance [m^2]: the group's variance becomes ``v_k + r_k^2``, a learned
  residual spread ``r_k`` [m] added to the samples' own (groups of one distinct sample,
  ``v_k = 0``, are left as they are: there is nothing to scale);
- ``"distance"``: the same with ``r_k = rho_k L_k``, ``L_k`` [m] the path length of the
  group mean from the last observed position to step ``k`` and ``rho_k`` [-] learned: the
  added spread grows with the distance the pedestrian is forecast to walk (a standing
  pedestrian gets none, a fast one the most).

Both keep the weights, the intentions and every group's weighted mean (so the env's
forecast cache, which stores per-intention weighted means, is unchanged) and the order of
the samples; exact duplicates stay duplicates. Steps beyond the fitted ones use the last
fitted value. The values are fitted on the train split by maximum likelihood (the KDE NLL
of :mod:`crowdnav_mif.metrics`, per step, on a grid: ``scripts/experiments/fit_spread.py``)
and shipped as ``crowdnav_mif/weights/spread.json``: plain JSON with a SHA-256 of its
payload, checked on load (no code runs on load).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crowdnav_mif.predictors.base import PredictorError

#: methods of the ``spread`` config key ("none" = the samples as the filter made them)
SPREAD_METHODS: tuple[str, ...] = ("none", "scale", "residual", "distance")
#: the methods that need fitted values
FITTED_METHODS: tuple[str, ...] = ("scale", "residual", "distance")
FORMAT = "crowdnav-mif-spread/1"
SHIPPED = Path(__file__).resolve().parent.parent / "weights" / "spread.json"


@dataclass(frozen=True)
class SpreadParams:
    """Fitted per-step values of the calibration methods.

    Attributes:
        values: method -> per-step values, step ``k`` (1-based) at index ``k - 1``:
            ``"scale"`` factors ``s_k`` [-], ``"residual"`` spreads ``r_k`` [m],
            ``"distance"`` spreads per metre walked ``rho_k`` [-].
        card: how they were fitted (split, tracks, windows, grid, git revision, date).
        path: the file they came from (for messages), if any.
    """

    values: dict[str, np.ndarray]
    card: dict[str, Any] = field(default_factory=dict)
    path: str = ""

    def payload(self) -> dict[str, Any]:
        """The digested part of the file: the values as lists."""
        return {"values": {k: [float(x) for x in v] for k, v in sorted(self.values.items())}}

    def digest(self) -> str:
        """SHA-256 of :meth:`payload` (part of the MIF's cache key)."""
        return _digest(self.payload())

    def per_step(self, method: str, horizon: int) -> np.ndarray:
        """The values of ``method`` for steps 1..``horizon``, shape (horizon,)."""
        v = self.values.get(method)
        if v is None:
            raise PredictorError(f"spread parameters {self.path or '(in memory)'}: no values "
                                 f"for spread method {method!r} (have {sorted(self.values)})")
        idx = np.minimum(np.arange(horizon), len(v) - 1)
        return v[idx]

    def save(self, path: str | Path) -> None:
        """Write the JSON file atomically (temp file + ``os.replace``)."""
        path = Path(path)
        payload = self.payload()
        doc = {"format": FORMAT, "sha256": _digest(payload), "card": self.card, **payload}
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: str | Path | None = None) -> SpreadParams:
        """Load and verify a parameter file (default: the shipped one).

        Raises:
            PredictorError: naming the file, when it cannot be read, is not this format,
                does not match its SHA-256, or holds values that are not finite, positive
                (``scale`` >= 1, ``residual`` >= 0) per-step lists.
        """
        path = Path(path) if path is not None else SHIPPED
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
            payload = {"values": doc["values"]}
            ok_format = doc.get("format") == FORMAT
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise PredictorError(f"spread parameters {path}: cannot load ({exc})") from exc
        if not ok_format:
            raise PredictorError(f"spread parameters {path}: format is not {FORMAT!r}")
        if doc.get("sha256") != _digest_safe(payload):
            raise PredictorError(f"spread parameters {path}: SHA-256 does not match its payload")
        values = {}
        for method, v in payload["values"].items() if isinstance(payload["values"], dict) else ():
            arr = _as_values(v)
            low = 1.0 if method == "scale" else 0.0
            if method not in FITTED_METHODS or arr is None or not np.all(arr >= low):
                raise PredictorError(f"spread parameters {path}: bad values for {method!r} "
                                     f"(want a non-empty list of finite numbers >= {low})")
            values[method] = arr
        if not values:
            raise PredictorError(f"spread parameters {path}: no values")
        return cls(values=values, card=dict(doc.get("card") or {}), path=str(path))


def _as_values(v: Any) -> np.ndarray | None:
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float)) for x in v):
        return None
    arr = np.asarray(v, np.float64)
    return arr if np.all(np.isfinite(arr)) else None


def _digest(payload: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def _digest_safe(payload: dict[str, Any]) -> str | None:
    try:  # NaN / odd types in a corrupt file: no digest, so the check fails cleanly
        return _digest(payload) if _finite_json(payload) else None
    except (TypeError, ValueError):
        return None


def _finite_json(x: Any) -> bool:
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, dict):
        return all(_finite_json(v) for v in x.values())
    if isinstance(x, list):
        return all(_finite_json(v) for v in x)
    return True


def group_factors(
    var: np.ndarray, method: str, values: np.ndarray,
    mean: np.ndarray | None = None, origin: np.ndarray | None = None,
) -> np.ndarray:
    """Per-step factors (H,) of one group from its per-axis variance ``var`` (H,) [m^2].

    ``values`` (H,) are the method's per-step values (``scale``: the factors themselves;
    ``residual``: ``r_k`` [m]; ``distance``: ``rho_k``, with the group mean ``mean`` (H, 2)
    and the last observed position ``origin`` (2,) [m]).
    """
    if method == "scale":
        return values
    r = values
    if method == "distance":
        path = np.concatenate([origin[None], mean])
        r = r * np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    out = np.ones_like(var)
    pos = var > 1e-18
    out[pos] = np.sqrt(1.0 + r[pos] ** 2 / var[pos])
    return out


def apply_spread(
    positions: np.ndarray, weights: np.ndarray, intention: np.ndarray, method: str,
    params: SpreadParams | None, origins: np.ndarray | None = None,
) -> np.ndarray:
    """Widen each intention group about its weighted mean, in place; returns ``positions``.

    Args:
        positions: (n, S, H, 2) samples [m]; changed in place.
        weights: (n, S) sample weights (zero = padding: moved with its group, not counted;
            a group without weight is left as it is).
        intention: (n, S) sample intentions (the groups).
        method: one of :data:`SPREAD_METHODS`; ``"none"`` leaves the samples as they are.
        params: the fitted values (needed unless ``method`` is ``"none"``).
        origins: (n, 2) last observed positions [m] (needed by ``"distance"``).
    """
    if method == "none" or positions.size == 0:
        return positions
    if params is None:
        raise PredictorError(f"spread method {method!r} needs fitted parameters")
    if method == "distance" and origins is None:
        raise PredictorError("spread method 'distance' needs the last observed positions")
    values = params.per_step(method, positions.shape[2])
    moved = np.flatnonzero(values != (1.0 if method == "scale" else 0.0))
    if len(moved) == 0:
        return positions
    steps = slice(0, int(moved[-1]) + 1)  # the steps after the last moved one stay as they are
    values = values[steps]
    for i in range(positions.shape[0]):
        w_i, g_i = weights[i], intention[i]
        groups = np.unique(g_i[w_i > 0])
        if len(groups) == 1 and np.all(g_i == groups[0]):  # one group (NTI 1): no copies
            parts: list[Any] = [slice(None)]
        else:
            parts = [np.flatnonzero(g_i == g) for g in groups.tolist()]
        for members in parts:
            w = w_i[members] / w_i[members].sum()
            x = positions[i, members, steps]
            mean = np.tensordot(w, x, axes=1)  # (H, 2)
            dev = x - mean
            var = np.tensordot(w, np.einsum("shd,shd->sh", dev, dev), axes=1) / 2.0
            f = group_factors(var, method, values, mean,
                              None if origins is None else origins[i])
            dev *= f[:, None]
            dev += mean
            positions[i, members, steps] = dev
    return positions
