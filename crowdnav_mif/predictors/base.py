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
from crowdnav_mif.predictors.identity import (
    describe_predictor,
    predictor_identity,
)
from crowdnav_mif.predictors.identity import target_of as _target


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

    def validate(self, where: str = "prediction", horizon: int | None = None) -> Prediction:
        """Check shapes, dtypes, finiteness and normalisation; raise :class:`PredictorError`.

        Args:
            where: who made it, for the message (e.g. ``predictor 'stand-still' (pkg:Cls)``).
            horizon: the horizon asked for [steps] (None: not checked).

        Every message names ``where`` and the offending field, e.g.
        ``predictor 'x' (pkg:X): Prediction.weights rows must sum to 1 (row 2 sums to 0.5)``.
        """
        def bad(field: str, what: str) -> PredictorError:
            return PredictorError(f"{where}: Prediction.{field} {what}")

        for field in ("ids", "positions", "weights", "intention", "belief"):
            if not isinstance(getattr(self, field), np.ndarray):
                raise bad(field, f"must be a numpy array, got {type(getattr(self, field))}")
        pos = self.positions
        if pos.ndim != 4 or pos.shape[3] != 2:
            raise bad("positions", f"must have shape (n_peds, n_samples, horizon, 2), "
                      f"got {pos.shape}")
        n, s, h = pos.shape[:3]
        if horizon is not None and h != horizon:
            raise bad("positions", f"has horizon {h}, {horizon} steps were asked for")
        for field, shape in (("ids", (n,)), ("weights", (n, s)), ("intention", (n, s)),
                             ("belief", (n, N_INTENTIONS))):
            if getattr(self, field).shape != shape:
                raise bad(field, f"must have shape {shape}, got {getattr(self, field).shape}")
        for field in ("ids", "intention"):
            if not np.issubdtype(getattr(self, field).dtype, np.integer):
                raise bad(field, f"must be integer, got dtype {getattr(self, field).dtype}")
        for field in ("positions", "weights", "belief"):
            if not np.isfinite(getattr(self, field)).all():
                raise bad(field, "has NaN or inf")
        for field in ("weights", "belief"):
            arr = getattr(self, field)
            if n and (arr.min() < 0 or np.abs(arr.sum(1) - 1.0).max() > 1e-6):
                row = int(np.argmax(np.abs(arr.sum(1) - 1.0) + (arr.min(1) < 0)))
                raise bad(field, f"rows must be >= 0 and sum to 1 (row {row} sums to "
                          f"{float(arr[row].sum()):.6g})")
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
        """Everything that determines the outputs (name, config, weights digests).

        A plug-in (a class from outside this package) also carries its identity
        (:func:`predictor_identity`: distribution version and a digest of its source), so
        editing it never reuses stale forecasts. Caches read :func:`predictor_cache_key`,
        which adds the identity even when a subclass overrides this method.
        """
        key: dict[str, Any] = {"name": self.name, "config": self.config}
        ident = predictor_identity(type(self))
        if ident is not None:
            key["identity"] = ident
        return key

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
        """Forecast ``horizon`` steps (int >= 1) for the pedestrians of the last update.

        The result is validated (:meth:`Prediction.validate`): an error names the predictor
        (name and ``module:Class``) and the field.
        """
        horizon = check_horizon(horizon)
        if len(self._ids) == 0:
            return Prediction.empty(horizon, self.n_samples)
        hists = [self.history(k) for k in self._ids.tolist()]
        pred = self._predict(self._ids, hists, int(horizon))
        where = describe_predictor(type(self))
        if not isinstance(pred, Prediction):
            raise PredictorError(f"{where}: _predict returned {type(pred).__name__}, "
                                 "not a Prediction")
        pred.validate(where, horizon)
        if not np.array_equal(pred.ids, self._ids):
            raise PredictorError(f"{where}: Prediction.ids {pred.ids.tolist()[:8]} are not "
                                 f"the pedestrians of the last update {self._ids.tolist()[:8]}")
        return pred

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
#
# A name resolves, in this order, to: a class registered in this process
# (:func:`register_predictor`), a built-in, one of the env's forecast sources ("none",
# "oracle": entries without a class), a plug-in of an installed distribution (entry-point
# group :data:`ENTRY_POINT_GROUP`), or a ``package.module:Class`` reference. Every form but
# the first resolves the same way in a fresh process (a spawn worker, a Ray task), which is
# why the benchmark sends those forms to its workers (:func:`portable_name`).

#: the packaging entry-point group of predictor plug-ins (``name = "package.module:Class"``)
ENTRY_POINT_GROUP = "crowdnav_mif.predictors"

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


@dataclass(frozen=True)
class PredictorEntry:
    """What a predictor name stands for.

    Attributes:
        name: the name as given.
        target: ``"package.module:Class"`` of its class; None for the env's sources.
        origin: ``"builtin"``, ``"env"`` (a forecast source of the env without a class),
            ``"entry point"``, ``"reference"`` (a ``module:Class`` name) or ``"registered"``
            (by :func:`register_predictor` in this process only).
        forecasts: whether the observation carries forecasts (False for ``none``: the
            pedestrians are held at their current positions).
        ground_truth: whether the forecasts are the replay's true future (``oracle``).
        distribution: the installed distribution providing an entry point (else None).
    """

    name: str
    target: str | None
    origin: str
    forecasts: bool = True
    ground_truth: bool = False
    distribution: str | None = None

    @property
    def portable(self) -> bool:
        """Whether a fresh process (spawn worker, Ray task) resolves the name the same way."""
        return self.origin != "registered"

    @property
    def has_class(self) -> bool:
        """Whether a :class:`Predictor` class stands behind the name."""
        return self.target is not None


#: the env's forecast sources that are not predictor classes (envs.episode)
ENV_SOURCES: dict[str, PredictorEntry] = {
    "none": PredictorEntry("none", None, "env", forecasts=False),
    "oracle": PredictorEntry("oracle", None, "env", ground_truth=True),
}


def register_predictor(name: str) -> Callable[[type[Predictor]], type[Predictor]]:
    """Class decorator: make a predictor available to :func:`make_predictor` by ``name``.

    The name holds in this process only. For the CLI, spawn workers and Ray tasks, publish
    the class through the entry-point group :data:`ENTRY_POINT_GROUP` or name it as
    ``package.module:Class`` (docs/agents.md, "Plugging in a predictor").
    """

    def deco(cls: type[Predictor]) -> type[Predictor]:
        if not (isinstance(cls, type) and issubclass(cls, Predictor)):
            raise TypeError(f"{cls!r} is not a Predictor subclass")
        if name in ENV_SOURCES or ":" in name:
            raise ValueError(f"'{name}' cannot name a predictor (reserved or a reference)")
        _REGISTRY[name] = cls
        return cls

    return deco


def _entry_points() -> dict[str, list[Any]]:
    """Entry points of :data:`ENTRY_POINT_GROUP` by name (installed distributions)."""
    from importlib.metadata import entry_points

    out: dict[str, list[Any]] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if all(e.value != ep.value for e in out.get(ep.name, [])):  # one dist found twice
            out.setdefault(ep.name, []).append(ep)
    return out


def available_predictors() -> list[str]:
    """Names accepted by :func:`make_predictor` (``module:Class`` references besides)."""
    return sorted(set(_BUILTIN) | set(_REGISTRY) | set(_entry_points()))


def env_predictor_names() -> list[str]:
    """Names the env's ``observation.predictor`` accepts (``module:Class`` besides)."""
    bare = [n for n, e in ENV_SOURCES.items() if not e.forecasts]  # "none"
    truth = [n for n, e in ENV_SOURCES.items() if e.ground_truth]  # "oracle"
    return [*bare, *available_predictors(), *truth]


def gives_forecasts(name: str) -> bool:
    """Whether ``observation.predictor`` ``name`` puts forecasts in the observation."""
    entry = ENV_SOURCES.get(name)
    return entry is None or entry.forecasts


def is_ground_truth(name: str) -> bool:
    """Whether ``name``'s forecasts are the replay's true future (the oracle source)."""
    entry = ENV_SOURCES.get(name)
    return entry is not None and entry.ground_truth


def predictor_entry(name: str) -> PredictorEntry:
    """What ``name`` stands for (imports nothing but an entry point's metadata).

    Raises:
        KeyError: an unknown name (the message lists the known ones), or an entry-point
            name that two distributions provide.
    """
    if name in _REGISTRY:
        cls = _REGISTRY[name]
        builtin = _BUILTIN.get(name) == _target(cls)
        return PredictorEntry(name, _target(cls), "builtin" if builtin else "registered")
    if name in _BUILTIN:
        return PredictorEntry(name, _BUILTIN[name], "builtin")
    if name in ENV_SOURCES:
        return ENV_SOURCES[name]
    eps = _entry_points().get(name, [])
    if len(eps) > 1:
        raise KeyError(f"predictor '{name}' is provided by several entry points of group "
                       f"{ENTRY_POINT_GROUP}: {', '.join(e.value for e in eps)}")
    if eps:
        dist = getattr(eps[0], "dist", None)
        return PredictorEntry(name, eps[0].value, "entry point",
                              distribution=dist.metadata["Name"] if dist else None)
    if ":" in name:
        return PredictorEntry(name, name, "reference")
    raise KeyError(f"unknown predictor '{name}' (known: {', '.join(env_predictor_names())}; "
                   f"or a package.module:Class, or an entry point of group {ENTRY_POINT_GROUP})")


def _import_target(name: str, target: str) -> type[Predictor]:
    """The class of a ``module:Class`` target, checked to be a :class:`Predictor`."""
    module, sep, qual = target.partition(":")
    if not (sep and module and qual):
        raise KeyError(f"predictor '{name}': '{target}' is not package.module:Class")
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as exc:
        raise KeyError(f"predictor '{name}': cannot import module '{module}': {exc}") from None
    for part in qual.split("."):
        if not hasattr(obj, part):
            raise KeyError(f"predictor '{name}': module '{module}' has no '{qual}'")
        obj = getattr(obj, part)
    if not (isinstance(obj, type) and issubclass(obj, Predictor)):
        raise KeyError(f"predictor '{name}': {target} is not a Predictor subclass")
    return obj


def predictor_class(name: str) -> type[Predictor]:
    """The class behind ``name`` (imported on first use; see :func:`predictor_entry`).

    Raises:
        KeyError: unknown or unimportable name, or an env source without a class ("none",
            "oracle").
    """
    entry = predictor_entry(name)
    if entry.target is None:
        raise KeyError(f"'{name}' is a forecast source of the env, not a predictor class")
    if name in _REGISTRY:
        return _REGISTRY[name]
    cls = _import_target(name, entry.target)
    if entry.origin == "builtin":
        _REGISTRY.setdefault(name, cls)
    return cls


def predictor_defaults(name: str) -> dict[str, Any]:
    """The config ``make_predictor(name)`` starts from: class defaults and the name's preset."""
    return {**predictor_class(name).default_config(), **_PRESETS.get(name, {})}


def make_predictor(name: str, **config: Any) -> Predictor:
    """Build the predictor ``name`` stands for, with config overrides."""
    cls = predictor_class(name)
    return cls(**{**_PRESETS.get(name, {}), **config})


def portable_name(name: str) -> str:
    """A name that resolves to the same class in a fresh process (spawn worker, Ray task).

    Built-in, env, entry-point and ``module:Class`` names are returned as they are; a name
    registered only in this process becomes its class's ``module:Class`` when that module
    is importable.

    Raises:
        PredictorError: a class registered here from ``__main__`` or from inside a function,
            which no other process can import (the message says what to do instead).
    """
    entry = predictor_entry(name)
    if entry.portable:
        return name
    cls = _REGISTRY[name]
    if cls.__module__ == "__main__" or "<locals>" in cls.__qualname__:
        raise PredictorError(
            f"predictor '{name}' ({_target(cls)}) is registered in this process only, and "
            "worker processes cannot import it: move the class into an importable module and "
            f"name it as module:Class, or publish it in the entry-point group "
            f"{ENTRY_POINT_GROUP}, or run with one worker")
    return _target(cls)


# --- plug-in identity (crowdnav_mif.predictors.identity) ------------------------------


def predictor_cache_key(predictor: Predictor) -> dict[str, Any]:
    """The cache key of a predictor instance: its :meth:`~Predictor.cache_key` and identity.

    What forecast caches must hash: a plug-in that overrides ``cache_key`` without calling
    ``super()`` still carries its identity.
    """
    key = dict(predictor.cache_key())
    ident = predictor_identity(type(predictor))
    if ident is not None:
        key["identity"] = ident
    return key


def name_identity(name: str) -> dict[str, Any] | None:
    """:func:`predictor_identity` of the class behind a name (None: built-in or env source)."""
    entry = predictor_entry(name)
    if entry.origin in ("builtin", "env"):
        return None
    return predictor_identity(predictor_class(name))
