"""The predictor plug-in point: an abstract base, a typed result and a name registry.

Online use (environment observation modules): ``reset(rng)``, then once per time step
``update(ids, positions)`` with the pedestrians present at that step (pedestrians appear and
leave; one not in ``ids`` is forgotten), then ``predict(horizon)``. Offline use (benchmarks):
``predict_offline(histories, horizon, rng)`` on whole observed histories, which by default
replays them through the online path, so both give the same numbers.

The constant-velocity predictor needs no torch and is the test double. torch is imported only
by the modules whose models need it, and built-in predictors are imported lazily by name.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from crowdnav_mif.config import merge_config
from crowdnav_mif.data.types import DT
from crowdnav_mif.forum import N_INTENTIONS


class PredictorError(RuntimeError):
    """A predictor failed; callers must raise, never substitute zeros."""


@dataclass(frozen=True)
class Prediction:
    """Forecasts for the pedestrians present at the last update.

    Attributes:
        ids: pedestrian ids, shape (n_peds,), int64, in the order given to the last update.
        positions: future positions [m] at t+dt ... t+horizon*dt,
            shape (n_peds, n_samples, horizon, 2), float64.
        weights: sample weights, shape (n_peds, n_samples); each row sums to 1.
        intention: intention label of each sample in [0, 34), or -1 for predictors without
            intentions; shape (n_peds, n_samples), int64.
        belief: belief over the 34 intentions, shape (n_peds, 34); rows sum to 1 (uniform for
            predictors without intentions).
    """

    ids: np.ndarray
    positions: np.ndarray
    weights: np.ndarray
    intention: np.ndarray
    belief: np.ndarray

    @property
    def n_peds(self) -> int:
        """Number of pedestrians."""
        return int(self.ids.shape[0])

    @property
    def horizon(self) -> int:
        """Number of future steps."""
        return int(self.positions.shape[2])

    def validate(self) -> Prediction:
        """Check shapes, finiteness and normalisation; raise :class:`PredictorError` if off."""
        n, s, h = self.positions.shape[:3]
        if self.positions.shape != (n, s, h, 2) or self.ids.shape != (n,):
            raise PredictorError(f"bad prediction shapes: positions {self.positions.shape}")
        if self.weights.shape != (n, s) or self.intention.shape != (n, s):
            raise PredictorError(
                f"weights {self.weights.shape} / intention {self.intention.shape} != {(n, s)}"
            )
        if self.belief.shape != (n, N_INTENTIONS):
            raise PredictorError(f"belief shape {self.belief.shape} != {(n, N_INTENTIONS)}")
        for name in ("positions", "weights", "belief"):
            if not np.isfinite(getattr(self, name)).all():
                raise PredictorError(f"prediction {name} has NaN or inf")
        if n and (
            np.abs(self.weights.sum(1) - 1.0).max() > 1e-6
            or np.abs(self.belief.sum(1) - 1.0).max() > 1e-6
        ):
            raise PredictorError("prediction weights or belief do not sum to 1")
        return self

    def top_intentions(self, k: int) -> np.ndarray:
        """The ``k`` most probable intentions per pedestrian, shape (n_peds, k), best first."""
        return np.argsort(-self.belief, axis=1, kind="stable")[:, :k]

    @staticmethod
    def empty(horizon: int, n_samples: int = 1) -> Prediction:
        """A prediction for zero pedestrians."""
        return Prediction(
            ids=np.zeros(0, np.int64),
            positions=np.zeros((0, n_samples, horizon, 2)),
            weights=np.zeros((0, n_samples)),
            intention=np.zeros((0, n_samples), np.int64),
            belief=np.zeros((0, N_INTENTIONS)),
        )


def check_horizon(horizon: Any) -> int:
    """``horizon`` as an int >= 1 [steps]; a clear ``ValueError`` otherwise."""
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1 [steps], got {horizon!r}")
    return int(horizon)


def uniform_belief(n_peds: int) -> np.ndarray:
    """Uniform belief over the 34 intentions, shape (n_peds, 34)."""
    return np.full((n_peds, N_INTENTIONS), 1.0 / N_INTENTIONS)


def single_sample_prediction(ids: np.ndarray, positions: np.ndarray) -> Prediction:
    """A deterministic forecast: one sample per pedestrian, no intentions, uniform belief.

    Args:
        ids: pedestrian ids, shape (n,).
        positions: future positions [m], shape (n, horizon, 2).
    """
    n = len(ids)
    return Prediction(
        ids=np.asarray(ids, np.int64).copy(),
        positions=positions[:, None],
        weights=np.ones((n, 1)),
        intention=np.full((n, 1), -1, np.int64),
        belief=uniform_belief(n),
    )


class _History:
    """A pedestrian's observed positions in a growing buffer (amortised O(1) append).

    ``view()`` returns a read-only (T, 2) view; later appends never change what an earlier
    view shows (they write past its end, or into a new buffer after a grow).
    """

    __slots__ = ("data", "n")

    def __init__(self) -> None:
        self.data = np.empty((64, 2))
        self.n = 0

    def append(self, p: np.ndarray) -> None:
        if self.n == len(self.data):
            grown = np.empty((2 * len(self.data), 2))
            grown[: self.n] = self.data
            self.data = grown
        self.data[self.n] = p
        self.n += 1

    def __len__(self) -> int:
        return self.n

    def view(self) -> np.ndarray:
        v = self.data[: self.n]
        v.flags.writeable = False
        return v


class Predictor(ABC):
    """Base class of all predictors. Subclasses implement :meth:`_predict`.

    The base keeps each present pedestrian's observed positions (one row per ``dt``) and
    forgets pedestrians that leave. Subclasses with filter state (MIF) also override
    :meth:`_on_update` and :meth:`_on_forget`.
    """

    name: ClassVar[str] = ""
    #: whether samples carry intention labels and the belief is informative
    uses_intentions: ClassVar[bool] = False

    def __init__(self, **config: Any) -> None:
        self.config: dict[str, Any] = merge_config(
            self.default_config(), config, where=f"predictor '{self.name}' config"
        )
        self.dt: float = float(self.config.get("dt", DT))
        self.rng: np.random.Generator = np.random.default_rng(0)
        self._hist: dict[int, _History] = {}
        self._ids: np.ndarray = np.zeros(0, np.int64)

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Default config (plain dict, units in comments)."""
        return {"dt": DT}  # [s] time step of updates

    def cache_key(self) -> dict[str, Any]:
        """Everything that determines the outputs (name, config, weights digests)."""
        return {"name": self.name, "config": self.config}

    def reset(self, rng: np.random.Generator) -> None:
        """Forget all pedestrians; take ``rng`` for all further randomness."""
        self.rng = rng
        self._hist.clear()
        self._ids = np.zeros(0, np.int64)
        self._on_reset()

    def update(self, ids: Sequence[int] | np.ndarray, positions: np.ndarray) -> None:
        """Observe one time step.

        Args:
            ids: ids of the pedestrians present, shape (n,).
            positions: their positions [m], shape (n, 2).
        """
        ids = np.asarray(ids, dtype=np.int64).reshape(-1)
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        if pos.shape[0] != ids.shape[0]:
            raise ValueError(f"{ids.shape[0]} ids but {pos.shape[0]} positions")
        if not np.all(np.isfinite(pos)):
            bad = ids[~np.isfinite(pos).all(axis=1)]
            raise ValueError(f"update() positions contain NaN or inf (ids {bad.tolist()})")
        present = set(ids.tolist())
        if len(present) != len(ids):  # the set is needed anyway: no extra work per step
            uniq, counts = np.unique(ids, return_counts=True)
            raise ValueError(f"update() got duplicate ids {uniq[counts > 1].tolist()}")
        for gone in [k for k in self._hist if k not in present]:
            del self._hist[gone]
            self._on_forget(gone)
        for k, p in zip(ids.tolist(), pos, strict=True):
            buf = self._hist.get(k)
            if buf is None:
                buf = self._hist[k] = _History()
            buf.append(p)
        self._ids = ids
        self._on_update(ids)

    def history(self, pid: int) -> np.ndarray:
        """Observed positions of pedestrian ``pid`` [m], shape (T, 2)."""
        return self._hist[int(pid)].view()

    def predict(self, horizon: int) -> Prediction:
        """Forecast ``horizon`` steps (int >= 1) for the pedestrians of the last update."""
        horizon = check_horizon(horizon)
        if len(self._ids) == 0:
            return Prediction.empty(horizon, self.n_samples)
        hists = [self.history(k) for k in self._ids.tolist()]
        return self._predict(self._ids, hists, int(horizon)).validate()

    def predict_offline(
        self, histories: Sequence[np.ndarray], horizon: int, rng: np.random.Generator
    ) -> Prediction:
        """Forecast from whole observed histories (pedestrian i gets id i).

        Histories are right-aligned in time (all end at the current step) and replayed through
        :meth:`update`, so offline and online use give identical results for the same rng.
        """
        self.reset(rng)
        lengths = [len(h) for h in histories]
        t_max = max(lengths, default=0)
        for t in range(t_max):
            ids = [i for i, n in enumerate(lengths) if t >= t_max - n]
            pos = [histories[i][t - (t_max - lengths[i])] for i in ids]
            self.update(np.asarray(ids, np.int64), np.asarray(pos).reshape(-1, 2))
        return self.predict(horizon)

    @property
    def n_samples(self) -> int:
        """Samples per pedestrian in each prediction."""
        return int(self.config.get("n_samples", 1))

    @abstractmethod
    def _predict(self, ids: np.ndarray, histories: list[np.ndarray], horizon: int) -> Prediction:
        """Forecast for ``ids`` given their histories (each (T_i, 2), T_i >= 1)."""

    def _on_reset(self) -> None:
        """Hook: clear subclass state."""

    def _on_update(self, ids: np.ndarray) -> None:
        """Hook: called after each update with the present ids."""

    def _on_forget(self, pid: int) -> None:
        """Hook: pedestrian ``pid`` left the scene."""


# --- registry ---------------------------------------------------------------------------

_BUILTIN: dict[str, str] = {
    "cv": "crowdnav_mif.predictors.linear:ConstantVelocity",
    "lm": "crowdnav_mif.predictors.linear:LinearRegressionPredictor",
    "ilm": "crowdnav_mif.predictors.ilm_predictor:ILMPredictor",
    "lstm": "crowdnav_mif.predictors.lstm:LSTMPredictor",
    "ilstm": "crowdnav_mif.predictors.lstm:ILSTMPredictor",
    "wlstm": "crowdnav_mif.predictors.wlstm:WLSTMPredictor",
    "mif-ilm": "crowdnav_mif.predictors.mif:MIFPredictor",
    "mif-wlstm": "crowdnav_mif.predictors.mif:MIFPredictor",
}
_REGISTRY: dict[str, type[Predictor]] = {}
_PRESETS: dict[str, dict[str, Any]] = {
    "mif-ilm": {"motion_model": "ilm"},
    # the tuned algorithm (docs/mif.md, "Tuned MIF"); algorithm="paper" = Algorithm 2 as published
    "mif-wlstm": {"motion_model": "wlstm", "algorithm": "tuned"},
}


def register_predictor(name: str) -> Callable[[type[Predictor]], type[Predictor]]:
    """Class decorator: make a predictor available to :func:`make_predictor` by ``name``."""

    def deco(cls: type[Predictor]) -> type[Predictor]:
        if not (isinstance(cls, type) and issubclass(cls, Predictor)):
            raise TypeError(f"{cls!r} is not a Predictor subclass")
        _REGISTRY[name] = cls
        return cls

    return deco


def available_predictors() -> list[str]:
    """Names accepted by :func:`make_predictor`."""
    return sorted(set(_BUILTIN) | set(_REGISTRY))


def predictor_class(name: str) -> type[Predictor]:
    """The class registered under ``name`` (built-ins are imported on first use)."""
    if name in _REGISTRY:
        return _REGISTRY[name]
    if name not in _BUILTIN:
        avail = ", ".join(available_predictors())
        raise KeyError(f"unknown predictor '{name}' (available: {avail})")
    module, cls_name = _BUILTIN[name].split(":")
    cls = getattr(importlib.import_module(module), cls_name)
    _REGISTRY.setdefault(name, cls)
    return cls


def predictor_defaults(name: str) -> dict[str, Any]:
    """The config ``make_predictor(name)`` starts from: class defaults and the name's preset."""
    return {**predictor_class(name).default_config(), **_PRESETS.get(name, {})}


def make_predictor(name: str, **config: Any) -> Predictor:
    """Build the predictor registered as ``name`` with config overrides."""
    cls = predictor_class(name)
    return cls(**{**_PRESETS.get(name, {}), **config})
