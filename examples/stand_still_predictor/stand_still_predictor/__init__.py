"""An example predictor plug-in: every pedestrian stays where it was last seen.

The contract (docs/agents.md, "Plugging in a predictor"): subclass
:class:`crowdnav_mif.predictors.Predictor`, set ``name``, implement ``_predict`` for a batch
of pedestrians, and return a :class:`~crowdnav_mif.predictors.Prediction` whose shapes,
finite values and normalised weights and belief the base class checks. Published through
the entry-point group ``crowdnav_mif.predictors`` in this package's pyproject.toml.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crowdnav_mif.predictors import Prediction, Predictor, uniform_belief

__all__ = ["StandStill"]


class StandStill(Predictor):
    """One deterministic sample per pedestrian: its last observed position, held."""

    name = "stand-still"

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The base config (``dt`` [s]); no options of its own."""
        return super().default_config()

    def _predict(self, ids: np.ndarray, histories: list[np.ndarray], horizon: int) -> Prediction:
        """Vectorised over the batch: the cache builder asks for up to 64 at once."""
        n = len(ids)
        last = np.stack([h[-1] for h in histories])  # (n, 2) [m]
        pos = np.broadcast_to(last[:, None, None, :], (n, 1, horizon, 2)).copy()
        return Prediction(ids=ids.copy(), positions=pos, weights=np.ones((n, 1)),
                          intention=np.full((n, 1), -1, np.int64), belief=uniform_belief(n))
