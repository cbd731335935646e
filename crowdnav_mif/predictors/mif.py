"""The Mutable Intention Filter (MIF, paper §III-A, Algorithms 1-3) as a predictor.

Each pedestrian carries ``M`` particles (default 340 = 34 x 10), each an intention hypothesis
in [0, 34). Initial intentions are stratified (10 per region: an exactly uniform prior). Every
``filter_every`` updates (paper: 2) once a pedestrian has at least ``t_f + warmup`` points, one
filter iteration runs (Algorithm 1):

1. *truncated prediction*: from ``x_{1:t-T_f}`` the motion model forecasts ``T_f`` steps for
   each particle, toward a goal sampled uniformly in its region, with the time-to-go measured
   from ``x_{t-T_f}`` to the region *centre* (Algorithm 2; the reference code used the corner);
2. *weight update*: ``w_i <- w_i exp(-tau * e_i)``, ``e_i`` the mean offset error [m] against
   ``x_{t-T_f+1:t}``, normalised in log space (log-sum-exp), so the weights are never NaN and
   never all zero, for any tau;
3. *resampling* every iteration (systematic, from the Generator), weights back to uniform;
4. *mutation* (Algorithm 3): each particle jumps with probability ``p_mutation`` (paper 0.01;
   0 disables IMM) to an intention drawn uniformly from the 33 *other* ones;
5. *belief* = weight mass per intention (after resampling: the share of particles).

Forecasts (:meth:`predict`) use the whole history ``x_{1:t}`` and the particles of the
``nti`` most probable intentions (1, 3 or 34). The prediction always has ``M`` samples: the
selected particles with equal weights, then zero-weight copies of them as padding (``nti``
= 34 returns every particle). Before a pedestrian's first filter iteration (fewer than
``t_f + warmup`` points) the belief is the prior; ``early_forecast`` says what is forecast
then: ``"all"`` particles whatever ``nti`` (the paper algorithm: a top-k of a uniform
belief would be an arbitrary pick) or ``"kept"``, the particles of the prior's top-``nti``
intentions only (the tuned algorithm, whose empirical prior ranks the regions; the other
particles would get no weight in the prediction, so forecasting them is wasted).

Speed (the MIF runs inside an RL loop): every filter iteration makes *one* motion-model
call for all due pedestrians, and every :meth:`predict` one call for all present ones.
Goals are drawn per (intention, slot), the slot being the particle's position modulo
``goal_slots`` (forecasts: paper 10, tuned 3) or ``filter_goal_slots`` (the filter's truncated
prediction, default 3 with the WLSTM and 10 with the ILM: :data:`FILTER_GOAL_SLOTS`) after
particles are sorted by intention: particles sharing intention and slot share the goal
sample and hence the forecast, so rows are deduplicated. Each particle's goal is still
uniform in its region and fresh at every call (as in the reference code); only the
correlation between particles changes. With ``goal_slots = filter_goal_slots = M`` every
particle has its own goal: the plain 340-row computation. ``scripts/bench_mif.py`` compares
them (speed, and accuracy over seeds).

All randomness comes from the Generator passed to :meth:`reset`.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crowdnav_mif.forum import N_INTENTIONS, REGION_CENTRES, sample_in_regions
from crowdnav_mif.predictors.base import (
    Prediction,
    Predictor,
    PredictorError,
    check_horizon,
    register_predictor,
    uniform_belief,
)
from crowdnav_mif.predictors.goal_stats import GoalStats, history_scalars
from crowdnav_mif.predictors.ilm import ILMModel, MotionModel, time_to_go
from crowdnav_mif.predictors.spread import SPREAD_METHODS, SpreadParams, apply_spread

#: default ``filter_goal_slots`` per motion-model name (others: 10). With the WLSTM, 3 goal
#: samples per intention in the filter's truncated prediction meet the speed targets, and on
#: the validation split IEA and mean AOE/FOE stay within seed noise of the plain 340-row
#: computation or better (docs/mif.md, "Plain vs deduplicated accuracy"); the ILM is cheap
#: enough for 10.
FILTER_GOAL_SLOTS: dict[str, int] = {"wlstm": 3}

#: the choices an ``algorithm`` name stands for (keys left None in the config take these).
#: "paper" is Algorithm 2 as published (heuristic time-to-go to the region centre, goals
#: uniform in the region, no anchoring): Tables I-III. "tuned" uses the statistics fitted on
#: the train split (:mod:`.goal_stats`) and blends the first ``anchor_steps`` of each
#: forecast from constant velocity into the intention-driven one (docs/mif.md, "Tuned
#: MIF"; chosen on the validation split), then widens each intention group's samples about
#: its weighted mean by a residual spread fitted on the train split (:mod:`.spread`,
#: docs/mif.md "Calibrated samples"). Its row budget (3 forecast goal samples for the top
#: intention and 1 for the others, 1 in the filter, a 5-step backward window) was chosen on
#: the validation split: docs/mif.md, "Fewer LSTM rows per point".
ALGORITHMS: dict[str, dict[str, Any]] = {
    "paper": {"time_to_go": "heuristic", "goal_sampling": "uniform", "anchor_steps": 0,
              "intention_prior": "uniform", "anchor": "cv", "anchor_confidence": 0.0,
              "early_forecast": "all", "backward_window": 0, "precision": "fp32",
              "goal_slots": 10, "spread": "none"},
    "tuned": {"time_to_go": "learned", "goal_sampling": "empirical", "anchor_steps": 80,
              "intention_prior": "empirical", "anchor": "lstm", "anchor_confidence": 1.0,
              "early_forecast": "kept", "backward_window": 5, "precision": "fp32",
              "goal_slots": 3, "spread": "residual", "goal_slots_rest": 1,
              "filter_goal_slots": 1},
}
#: part of :meth:`MIFPredictor.cache_key`: bump when the computation changes for the same
#: config (2: fused LSTM-anchor rollout, per-pedestrian streams, bounded backward window;
#: 3: batched goal and time-to-go rows, time-major WLSTM projection)
VERSION: int = 3
TIME_TO_GO = ("heuristic", "learned")
GOAL_SAMPLING = ("uniform", "empirical")
INTENTION_PRIOR = ("uniform", "empirical")
ANCHORS = ("cv", "lstm")
EARLY_FORECAST = ("all", "kept")
PRECISION = ("fp32", "bf16")


def make_motion_model(
    name: str, device: str = "cpu", weights_dir: str | None = None, precision: str = "fp32"
) -> MotionModel:
    """The motion model ``"ilm"`` or ``"wlstm"`` (shipped weights, or ``weights_dir``).

    ``precision`` ("fp32" | "bf16") is the WLSTM's recurrence dtype; the ILM has none.
    """
    if name == "ilm":
        return ILMModel()
    if name == "wlstm":
        from crowdnav_mif.predictors.wlstm import WLSTMModel

        if weights_dir:
            return WLSTMModel.from_dir(weights_dir, device=device, precision=precision)
        return WLSTMModel.pretrained(device=device, precision=precision)
    raise KeyError(f"unknown motion model '{name}' (available: ilm, wlstm)")


def pedestrian_rng(seed: int, group: str, index: int) -> np.random.Generator:
    """A pedestrian's own stream: ``SeedSequence((seed, crc32(group), index))``.

    ``group`` names the batch-independent context (e.g. the day label of a cache build),
    ``index`` the pedestrian within it (e.g. the track index of the day).
    """
    return np.random.default_rng(np.random.SeedSequence(
        (int(seed), zlib.crc32(group.encode("utf-8")), int(index))))


def log_normalise(logw: np.ndarray) -> np.ndarray:
    """Weights ``exp(logw) / sum(exp(logw))`` computed stably; finite ``logw`` -> sums to 1."""
    z = logw - np.max(logw)
    w = np.exp(z)
    return w / w.sum()


def systematic_resample(w: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices (M,) drawn by systematic resampling from normalised weights ``w`` (M,)."""
    m = len(w)
    u = (rng.random() + np.arange(m)) / m
    cdf = np.cumsum(w)
    cdf[-1] = 1.0
    return np.minimum(np.searchsorted(cdf, u, side="right"), m - 1)


@dataclass
class ParticleState:
    """One pedestrian's filter state.

    Attributes:
        intention: particle intentions, shape (M,), int64, sorted (slots follow positions).
        belief: weight mass per intention, shape (34,).
        iterations: filter iterations run so far.
    """

    intention: np.ndarray
    belief: np.ndarray
    iterations: int = 0


@dataclass
class _Rows:
    """Deduplicated motion-model rows of one pedestrian."""

    inverse: np.ndarray  # (n_particles_used,) row index of each particle
    n: int  # number of rows
    regions: np.ndarray  # (n,) intention of each row


class MIFPredictor(Predictor):
    """Mutable Intention Filter over an intention-aware motion model (ILM or WLSTM).

    Args:
        motion: optional motion-model instance (e.g. an untrained ``WLSTMModel`` in tests);
            default: built from ``config["motion_model"]``.
        **config: overrides of :meth:`default_config`.
    """

    name = "mif"
    uses_intentions = True

    def __init__(self, motion: MotionModel | None = None, **config: Any) -> None:
        super().__init__(**config)
        c = self.config
        self.name = f"mif-{c['motion_model']}"
        if not 0.0 <= float(c["p_mutation"]) <= 1.0:
            raise ValueError(f"p_mutation must be in [0, 1], got {c['p_mutation']}")
        asked_precision = c["precision"]
        self._resolve_algorithm(c)
        self.motion: MotionModel = (
            motion if motion is not None
            else make_motion_model(c["motion_model"], c["device"], precision=c["precision"])
        )
        runs = getattr(self.motion, "precision", None)
        if motion is not None and runs is not None and runs != c["precision"]:
            if asked_precision is not None:  # asked for explicitly: a contradiction
                raise ValueError(f"precision {asked_precision!r} but the given motion model "
                                 f"runs {runs!r}")
            c["precision"] = runs  # the config says what is computed
        if c["filter_goal_slots"] is None:
            c["filter_goal_slots"] = FILTER_GOAL_SLOTS.get(getattr(self.motion, "name", ""), 10)
        if min(int(c[k]) for k in ("n_particles", "goal_slots", "filter_goal_slots", "t_f")) < 1:
            raise ValueError("n_particles, goal_slots, filter_goal_slots and t_f must be >= 1")
        rest = c["goal_slots_rest"]
        if rest is not None and (isinstance(rest, bool) or not isinstance(rest, (int, np.integer))
                                 or rest < 1):
            raise ValueError(f"goal_slots_rest must be None or an integer >= 1, got {rest!r}")
        self.goal_stats: GoalStats | None = None
        if "learned" in (c["time_to_go"],) or "empirical" in (c["goal_sampling"],
                                                              c["intention_prior"]):
            self.goal_stats = GoalStats.load(c["goal_stats"])
        self._anchor_model: Predictor | None = None
        if c["anchor"] == "lstm" and int(c["anchor_steps"]) > 0:
            from crowdnav_mif.predictors.base import make_predictor

            self._anchor_model = make_predictor("lstm", device=c["device"])
        #: prior over the intentions (34,), None = uniform (the paper's stratified start)
        self.prior: np.ndarray | None = None
        if c["intention_prior"] == "empirical" and self.goal_stats is not None:
            share = float(c["prior_uniform_share"])
            if not 0.0 <= share <= 1.0:
                raise ValueError(f"prior_uniform_share must be in [0, 1], got {share}")
            counts = self.goal_stats.goals.counts.astype(np.float64)
            self.prior = (1 - share) * counts / counts.sum() + share / N_INTENTIONS
        self._state: dict[int, ParticleState] = {}
        #: pedestrians' own random streams (:meth:`set_pedestrian_rng`); others use ``rng``
        self._ped_rng: dict[int, np.random.Generator] = {}
        self._cache: tuple[tuple[int, int, bytes], Prediction] | None = None
        self._n_updates = 0
        #: motion-model rows of the last filter iteration / forecast (speed diagnostics)
        self.last_filter_rows = 0
        self.last_forecast_rows = 0

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Defaults: the paper's best MIF-WLSTM variant (Table II ID 4) except the model."""
        return {
            **super().default_config(),
            "motion_model": "ilm",  # "ilm" | "wlstm"
            "device": "cpu",  # torch device of the WLSTM
            "n_particles": 340,  # M (34 x 10)
            "tau": 10.0,  # temperature of the weight update [1/m]
            "p_mutation": 0.01,  # IMM probability per particle and iteration; 0 = off
            "nti": 1,  # number of top intentions whose particles are forecast (1, 3, 34)
            "t_f": 20,  # [steps] truncated window of the weight update
            "filter_every": 2,  # [updates] between filter iterations
            "warmup": 2,  # [steps] minimum truncated history (>= 2 for a speed estimate)
            # goal samples per intention in forecasts (M = plain rows); None = the algorithm's
            # (paper 10, tuned 3: docs/mif.md "Fast full-strength MIF-WLSTM")
            "goal_slots": None,
            # the same for the forecast intentions below the most probable one (nti > 1:
            # the env's cache keeps the top 3); None = ``goal_slots`` (paper), tuned 1; a
            # value above ``goal_slots`` is ``goal_slots``
            "goal_slots_rest": None,
            # the same in the truncated filter prediction; None = the algorithm's (tuned 1),
            # else FILTER_GOAL_SLOTS of the motion model (WLSTM 3, otherwise 10)
            "filter_goal_slots": None,
            "max_row_steps": 400_000,  # rows x T_g per motion-model call (memory bound)
            # "paper" | "tuned": the defaults of the next three keys (ALGORITHMS)
            "algorithm": "paper",
            "time_to_go": None,  # "heuristic" (Algorithm 2) | "learned" (goal_stats)
            "goal_sampling": None,  # "uniform" in the region | "empirical" end points
            "anchor_steps": None,  # [steps] CV -> intention blend of forecasts; 0 = off
            "anchor": None,  # "cv" (observed velocity) | "lstm" (the shipped LSTM baseline)
            "anchor_window": 2,  # [steps] velocity estimate of the CV anchor (as ``cv``)
            # exponent g of the belief confidence c (mass of the top intention and its two ring
            # neighbours): the intention-driven share is min(k / anchor_steps, 1) * c^g;
            # 0 = off (the full share after anchor_steps)
            "anchor_confidence": None,
            "goal_stats": None,  # path of the fitted statistics; None = shipped file
            # prior over intentions (initial particles, mutation targets): "uniform" (paper)
            # or "empirical" = the train split's end-point share per region mixed with
            # ``prior_uniform_share`` of the uniform prior
            "intention_prior": None,
            "prior_uniform_share": 0.5,
            # forecasts before a pedestrian's first filter iteration: "all" particles
            # (paper) | "kept" = only those of the prior's top-``nti`` intentions
            "early_forecast": None,
            # [steps] WLSTM backward direction: at most this many nominal steps beyond the
            # last needed output (an approximation, docs/mif.md "Bounded backward window");
            # 0 = the whole nominal future to the goal (the exact model)
            "backward_window": None,
            # WLSTM recurrences: "fp32" (both algorithms' default) or "bf16" (bfloat16 LSTM
            # states and weights, float32 inputs, projection and nominal; faster only on a CPU
            # with native bfloat16, several times slower elsewhere: docs/mif.md "bfloat16
            # recurrences")
            "precision": None,
            # calibration of the forecast samples about each intention group's weighted
            # mean (:mod:`.spread`, docs/mif.md "Calibrated samples"): "none" | a method of
            # ``spread.SPREAD_METHODS``, with its parameters fitted on the train split
            "spread": None,
            "spread_params": None,  # path of the fitted parameters; None = shipped file
        }

    @staticmethod
    def _resolve_algorithm(c: dict[str, Any]) -> None:
        """Fill the keys left None from ``ALGORITHMS[c["algorithm"]]``; check the values."""
        if c["algorithm"] not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {sorted(ALGORITHMS)}, "
                             f"got {c['algorithm']!r}")
        for key, value in ALGORITHMS[c["algorithm"]].items():
            if c[key] is None:
                c[key] = value
        for key, allowed in (("time_to_go", TIME_TO_GO), ("goal_sampling", GOAL_SAMPLING),
                             ("intention_prior", INTENTION_PRIOR), ("anchor", ANCHORS),
                             ("early_forecast", EARLY_FORECAST), ("precision", PRECISION),
                             ("spread", SPREAD_METHODS)):
            if c[key] not in allowed:
                raise ValueError(f"{key} must be one of {list(allowed)}, got {c[key]!r}")
        if not float(c["anchor_confidence"]) >= 0:
            raise ValueError(f"anchor_confidence must be >= 0, got {c['anchor_confidence']!r}")
        for key, low in (("anchor_steps", 0), ("anchor_window", 1), ("backward_window", 0)):
            v = c[key]
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ValueError(f"{key} must be an integer >= {low}, got {v!r}")
        if c["spread"] != "none":  # asked for: a missing or bad parameter file fails here
            SpreadParams.load(c["spread_params"]).per_step(c["spread"], 1)

    def cache_key(self) -> dict[str, Any]:
        """Name, config and the motion model's weight digests."""
        key = super().cache_key()
        if self.config["spread"] == "none":  # keys of configs without it stay as they were
            key["config"] = {k: v for k, v in key["config"].items()
                             if k not in ("spread", "spread_params")}
        if self.config["goal_slots_rest"] is None:  # the same for configs without it
            key["config"] = {k: v for k, v in key["config"].items() if k != "goal_slots_rest"}
        key["version"] = VERSION
        mk = getattr(self.motion, "cache_key", None)
        key["motion"] = mk() if callable(mk) else {"name": getattr(self.motion, "name", "?")}
        if self.goal_stats is not None:
            key["goal_stats"] = self.goal_stats.digest()
        if self._anchor_model is not None:
            key["anchor_model"] = self._anchor_model.cache_key()
        if self._spread_params() is not None:
            key["spread_params"] = self._spread_params().digest()
        return key

    @property
    def n_samples(self) -> int:
        """Every prediction has ``n_particles`` samples (padding has weight 0)."""
        return int(self.config["n_particles"])

    # --- state hooks -----------------------------------------------------------------------

    def _on_reset(self) -> None:
        self._state.clear()
        self._ped_rng.clear()
        self._cache = None
        self._n_updates = 0

    def _on_forget(self, pid: int) -> None:
        self._state.pop(pid, None)
        self._ped_rng.pop(pid, None)

    def set_pedestrian_rng(self, pid: int, rng: np.random.Generator) -> None:
        """Draw pedestrian ``pid``'s goals, resampling and mutation from ``rng`` from now on.

        Without it every pedestrian draws from the Generator of :meth:`reset` (online use),
        so a pedestrian's draws depend on the others present. With a stream of its own
        (e.g. from ``SeedSequence((seed, day, track))``, :func:`pedestrian_rng`) its
        forecasts do not depend on which pedestrians share its batch: the offline cache
        build. The stream is dropped when ``pid`` leaves (:meth:`reset` drops them all).
        """
        self._ped_rng[int(pid)] = rng

    def _rng(self, pid: int) -> np.random.Generator:
        return self._ped_rng.get(pid, self.rng)

    def _new_state(self) -> ParticleState:
        m = self.n_samples
        if self.prior is None:
            intention = np.sort(np.arange(m, dtype=np.int64) % N_INTENTIONS)
        else:  # stratified quantiles of the prior (deterministic, sorted)
            cdf = np.cumsum(self.prior)
            u = (np.arange(m) + 0.5) / m
            intention = np.minimum(np.searchsorted(cdf, u * cdf[-1], side="right"),
                                   N_INTENTIONS - 1).astype(np.int64)
        belief = np.bincount(intention, minlength=N_INTENTIONS) / m
        return ParticleState(intention=intention, belief=belief)

    def _on_update(self, ids: np.ndarray) -> None:
        self._n_updates += 1
        c = self.config
        start, every = int(c["t_f"]) + int(c["warmup"]), int(c["filter_every"])
        due = []
        for pid in ids.tolist():
            if pid not in self._state:
                self._state[pid] = self._new_state()
            n = len(self._hist[pid])
            if n >= start and (n - start) % every == 0:
                due.append(pid)
        if due:
            self._filter(due)

    # --- public views ----------------------------------------------------------------------

    def belief(self, pid: int) -> np.ndarray:
        """Current belief of pedestrian ``pid`` over the 34 intentions, shape (34,)."""
        return self._state[int(pid)].belief.copy()

    def particle_intentions(self, pid: int) -> np.ndarray:
        """Current particle intentions of ``pid``, shape (M,)."""
        return self._state[int(pid)].intention.copy()

    def iterations(self, pid: int) -> int:
        """Filter iterations run for ``pid``."""
        return self._state[int(pid)].iterations

    # --- the filter --------------------------------------------------------------------------

    def _rows(
        self, items: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.random.Generator]],
        k: int, slots: Sequence[np.ndarray] | None = None,
    ) -> tuple[list[_Rows], np.ndarray, np.ndarray]:
        """Deduplicated (intention, slot) rows of several pedestrians (``k`` slots each).

        ``items``: per pedestrian ``(intentions, particle positions, history, rng)``. Each
        pedestrian draws its goals from its own ``rng`` in the same order as alone; the
        rest (goal lookup, learned time-to-go) runs once over every row. ``slots``: per
        pedestrian, the number of slots (1..``k``) of each of its particles (default ``k``
        for all): a particle's slot is its position modulo its own number.

        Returns:
            the rows of each pedestrian, goals (R, 2) [m] and times-to-go (R,) of all rows.
        """
        c, gs = self.config, self.goal_stats
        empirical = c["goal_sampling"] == "empirical" and gs is not None
        learned = c["time_to_go"] == "learned" and gs is not None
        rows, regs, us, goals, t_go, scalars = [], [], [], [], [], []
        for i, (intention, positions, history, rng) in enumerate(items):
            key = intention * k + (positions % (k if slots is None else slots[i]))
            uniq, inverse = np.unique(key, return_inverse=True)
            regions = uniq // k
            rows.append(_Rows(inverse=inverse.reshape(-1), n=len(uniq), regions=regions))
            regs.append(regions)
            if empirical:
                us.append(rng.random((len(regions), 3)))
            else:
                goals.append(sample_in_regions(regions, rng))
            if learned:
                scalars.append(np.broadcast_to(np.array(history_scalars(history)),
                                               (len(regions), 6)))
            else:
                t_go.append(time_to_go(history, REGION_CENTRES, self.dt)[regions])
        if not rows:
            return rows, np.zeros((0, 2)), np.zeros(0, np.int64)
        g = gs.goals.sample_from(np.concatenate(regs), np.concatenate(us)) if empirical \
            else np.concatenate(goals)
        t = gs.time_to_go.predict_rows(np.concatenate(scalars), g) if learned \
            else np.concatenate(t_go)
        return rows, g, t

    def _call_model(
        self, observed: list[np.ndarray], g: np.ndarray, t: np.ndarray, steps: int,
    ) -> np.ndarray:
        """One motion-model call; split only when rows x T_g exceeds ``max_row_steps``.

        A learned model's memory grows with rows x longest T_g (the LSTM states of every
        step), so a huge batch (e.g. 64 pedestrians at their first iteration: 21 760 rows)
        is cut into chunks of rows with similar T_g; normal batches are one call.
        """
        budget = int(self.config["max_row_steps"])
        kw: dict[str, Any] = {"max_steps": steps}
        window = int(self.config["backward_window"])
        if window > 0 and getattr(self.motion, "supports_backward_window", False):
            kw["backward_window"] = window
        if len(t) * int(t.max(initial=1)) <= budget:
            out = np.asarray(self.motion.predict_future(observed, g, t, **kw))
        else:
            out = np.empty((len(t), steps, 2))
            chunks: list[list[int]] = [[]]
            for i in np.argsort(t, kind="stable").tolist():  # ascending T_g
                if chunks[-1] and (len(chunks[-1]) + 1) * int(t[i]) > budget:
                    chunks.append([])
                chunks[-1].append(i)
            for idx in chunks:
                out[idx] = self.motion.predict_future(
                    [observed[i] for i in idx], g[idx], t[idx], **kw)
        if out.shape != (len(g), steps, 2) or not np.all(np.isfinite(out)):
            raise PredictorError(
                f"motion model '{self.motion.name}' returned shape {out.shape} "
                f"(want {(len(g), steps, 2)}) or non-finite values"
            )
        return out

    def _filter(self, pids: Sequence[int]) -> None:
        """One filter iteration (Algorithm 1) for the pedestrians ``pids``, batched."""
        t_f, k = int(self.config["t_f"]), int(self.config["filter_goal_slots"])
        m = self.n_samples
        positions = np.arange(m)
        pasts = [self.history(pid)[:-t_f] for pid in pids]
        rows, goals, t_go = self._rows(
            [(self._state[pid].intention, positions, past, self._rng(pid))
             for pid, past in zip(pids, pasts, strict=True)], k)
        observed: list[np.ndarray] = []
        for past, r in zip(pasts, rows, strict=True):
            observed += [past] * r.n
        pred = self._call_model(observed, goals, t_go, t_f)
        self.last_filter_rows = len(observed)
        offset = 0
        for pid, r in zip(pids, rows, strict=True):
            truth = self.history(pid)[-t_f:]
            err = np.linalg.norm(pred[offset : offset + r.n] - truth, axis=-1).mean(axis=1)
            if not np.all(np.isfinite(err)):
                raise PredictorError(f"filter errors of pedestrian {pid} are not finite "
                                     "(observed positions too large)")
            offset += r.n
            self._step_particles(self._state[pid], err[r.inverse], self._rng(pid))

    def _step_particles(
        self, st: ParticleState, err: np.ndarray, rng: np.random.Generator
    ) -> None:
        """Weight update, resampling, mutation and aggregation for one pedestrian."""
        m = self.n_samples
        w = log_normalise(-float(self.config["tau"]) * err)
        intention = st.intention[systematic_resample(w, rng)]
        p = float(self.config["p_mutation"])
        if p > 0:
            hit = rng.random(m) < p
            if self.prior is None:
                shift = rng.integers(1, N_INTENTIONS, size=int(hit.sum()))
                intention[hit] = (intention[hit] + shift) % N_INTENTIONS
            else:
                intention[hit] = self._mutate_by_prior(intention[hit], rng)
        st.intention = np.sort(intention)
        st.belief = np.bincount(st.intention, minlength=N_INTENTIONS) / m
        st.iterations += 1

    def _mutate_by_prior(self, current: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """New intentions for mutating particles: the prior restricted to the other 33."""
        p = np.broadcast_to(self.prior, (len(current), N_INTENTIONS)).copy()
        p[np.arange(len(current)), current] = 0.0
        cdf = np.cumsum(p, axis=1)
        u = rng.random(len(current)) * cdf[:, -1]
        return np.minimum((cdf <= u[:, None]).sum(axis=1), N_INTENTIONS - 1).astype(np.int64)

    # --- forecasts ---------------------------------------------------------------------------

    def top_intentions(self, pid: int, k: int) -> np.ndarray:
        """The ``k`` most probable intentions of ``pid``, best first, shape (k,).

        Ranked by the belief; ties (e.g. before the first iteration, or between mutants of
        one particle each) by the intention prior, then by the lower index.
        """
        return self._top(self._state[int(pid)], k)

    def _top(self, st: ParticleState, k: int) -> np.ndarray:
        prior = self.prior if self.prior is not None else np.zeros(N_INTENTIONS)
        return np.lexsort((np.arange(N_INTENTIONS), -prior, -st.belief))[:k]

    def _selected(self, st: ParticleState) -> np.ndarray:
        """Indices of the particles to forecast (top-``nti`` intentions, or all)."""
        nti = int(self.config["nti"])
        early_all = st.iterations == 0 and self.config["early_forecast"] == "all"
        if early_all or nti >= N_INTENTIONS:
            return np.arange(self.n_samples)
        return np.flatnonzero(np.isin(st.intention, self._top(st, nti)))

    def predict(self, horizon: int) -> Prediction:
        """Forecast ``horizon`` steps; cached until the next update (it draws goals)."""
        horizon = check_horizon(horizon)
        key = (self._n_updates, horizon, self._ids.tobytes())
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        pred = super().predict(horizon)
        self._cache = (key, pred)
        return pred

    def _forecast(
        self, ids: np.ndarray, histories: list[np.ndarray], horizon: int
    ) -> tuple[np.ndarray, list[_Rows], list[np.ndarray]]:
        """Anchored forecasts of the distinct rows, and how particles map to them.

        Returns the forecasts (R, horizon, 2) [m], the rows of each pedestrian and its
        selected particles: what :meth:`_predict` expands to samples.
        """
        sel = [self._selected(self._state[pid]) for pid in ids.tolist()]
        k, rest = int(self.config["goal_slots"]), self.config["goal_slots_rest"]
        slots = None
        if rest is not None and int(rest) < k:  # fewer goal samples below the top intention
            slots = []
            for pid, s in zip(ids.tolist(), sel, strict=True):
                st = self._state[pid]
                top1 = self._top(st, 1)[0]
                slots.append(np.where(st.intention[s] == top1, k, int(rest)))
        rows, goals, t_go = self._rows(
            [(self._state[pid].intention[s], s, h, self._rng(pid))
             for pid, s, h in zip(ids.tolist(), sel, histories, strict=True)], k, slots)
        observed: list[np.ndarray] = []
        for h, r in zip(histories, rows, strict=True):
            observed += [h] * r.n
        fut = self._call_model(observed, goals, t_go, horizon)
        self.last_forecast_rows = len(observed)
        n = len(ids)
        if int(self.config["anchor_steps"]) > 0 and n:
            # the blend is per pedestrian and step, so it is applied to the distinct rows
            # before they are expanded to particles (the same numbers, fewer of them)
            ref, share = self._anchor_terms(histories, [self._state[p].belief
                                                        for p in ids.tolist()], horizon)
            ped = np.repeat(np.arange(n), [r.n for r in rows])
            fut = ref[ped] + share[ped] * (fut - ref[ped])
        return fut, rows, sel

    def _predict(self, ids: np.ndarray, histories: list[np.ndarray], horizon: int) -> Prediction:
        m, n = self.n_samples, len(ids)
        fut, rows, sel = self._forecast(ids, histories, horizon)
        positions = np.empty((n, m, horizon, 2))
        weights = np.zeros((n, m))
        intention = np.empty((n, m), np.int64)
        offset = 0
        for i, (pid, r, s) in enumerate(zip(ids.tolist(), rows, sel, strict=True)):
            pad = np.arange(m) % len(s)  # selected first, then zero-weight copies
            positions[i] = fut[offset + r.inverse[pad]]
            intention[i] = self._state[pid].intention[s][pad]
            weights[i, : len(s)] = 1.0 / len(s)
            offset += r.n
        positions = self._spread(positions, weights, intention, histories)
        belief = np.stack([self._state[p].belief for p in ids.tolist()]) if n else uniform_belief(0)
        return Prediction(ids.copy(), positions, weights, intention, belief)

    def predict_summary(
        self, horizon: int, sub: np.ndarray, top_n: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """The per-intention summary of :meth:`predict` without the (n, M, horizon, 2) samples.

        What ``envs.forecast_frame.summarise(self.predict(horizon), spec)`` computes (group
        weight = the selected particles' share, trajectory = their mean, the ``top_n`` most
        probable intentions best first, ties to the lower index; to float rounding), from
        the distinct rows: the forecast-cache build's path. The same random draws as
        :meth:`predict`, which it replaces at this step.

        Returns:
            traj (n, top_n, len(sub), 2) [m], prob (n, top_n), label (n, top_n) (-1 none)
            and belief (n, 34); None when :meth:`predict` already ran at this step (its
            draws are made: summarise that prediction instead).
        """
        horizon = check_horizon(horizon)
        sub = np.asarray(sub, np.int64)
        n = len(self._ids)
        traj = np.zeros((n, top_n, len(sub), 2))
        prob = np.zeros((n, top_n))
        label = np.full((n, top_n), -1, np.int64)
        if n == 0:
            return traj, prob, label, uniform_belief(0)
        key = (self._n_updates, horizon, self._ids.tobytes())
        if self._cache is not None and self._cache[0] == key:
            return None  # predict() already drew this step: summarise that prediction
        ids = self._ids
        fut, rows, sel = self._forecast(ids, [self.history(k) for k in ids.tolist()], horizon)
        if not np.all(np.isfinite(fut)):
            raise PredictorError(f"predictor '{self.name}' forecast non-finite positions")
        fut = fut[:, sub]
        k = min(top_n, N_INTENTIONS)
        offset = 0
        for i, (r, s) in enumerate(zip(rows, sel, strict=True)):
            count = np.bincount(r.inverse, minlength=r.n).astype(np.float64)  # per row
            row_int = r.regions
            gw = np.bincount(row_int, weights=count, minlength=N_INTENTIONS) / len(s)
            gpos = np.zeros((N_INTENTIONS, len(sub), 2))
            np.add.at(gpos, row_int, (count / len(s))[:, None, None] * fut[offset:offset + r.n])
            top = np.argsort(-gw, kind="stable")[:k]
            p_top = gw[top]
            valid = p_top > 0
            traj[i, :k] = np.where(valid[:, None, None],
                                   gpos[top] / np.maximum(p_top, 1e-12)[:, None, None], 0.0)
            prob[i, :k] = p_top
            label[i, :k] = np.where(valid, top, -1)
            offset += r.n
        belief = np.stack([self._state[p].belief for p in ids.tolist()])
        return traj, prob, label, belief

    def _anchor_terms(
        self, histories: list[np.ndarray], beliefs: list[np.ndarray], horizon: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Reference ``r`` (n, H, 2) and intention-driven share ``a`` (n, H, 1) of the blend.

        A forecast ``f`` becomes ``x_k = r_k + a_k (f_k - r_k)`` with ``a_k = min(k /
        anchor_steps, 1) c^g``: the first steps follow the reference ``r`` (constant velocity
        over ``anchor_window`` steps, as ``cv``, or the LSTM baseline), later ones the
        intention-driven forecast. ``c`` is the belief's confidence (the mass of the top
        intention and its ring neighbours), ``g = anchor_confidence`` (0: ``c^g = 1``): an
        undecided filter leans on the reference longer.
        """
        w, n = int(self.config["anchor_window"]), len(histories)
        k = np.arange(1, horizon + 1, dtype=np.float64)
        a = np.minimum(k / int(self.config["anchor_steps"]), 1.0)[None, :, None]
        if self._anchor_model is not None:
            ids = np.arange(n, dtype=np.int64)
            ref = self._anchor_model._predict(ids, histories, horizon).positions[:, 0]
        else:
            ref = np.empty((n, horizon, 2))
            for i, h in enumerate(histories):
                j = min(w, len(h) - 1)
                v = (h[-1] - h[-1 - j]) / j if j > 0 else np.zeros(2)
                ref[i] = h[-1] + k[:, None] * v
        g = float(self.config["anchor_confidence"])
        share = np.broadcast_to(a, (n, horizon, 1))
        if g > 0 and n:
            b = np.stack(beliefs)
            top = np.argmax(b, axis=1)[:, None] + np.array([-1, 0, 1])[None, :]
            conf = np.take_along_axis(b, top % N_INTENTIONS, axis=1).sum(axis=1)
            share = a * (np.minimum(conf, 1.0) ** g)[:, None, None]
        return ref, share


    def _spread(
        self, positions: np.ndarray, weights: np.ndarray, intention: np.ndarray,
        histories: list[np.ndarray],
    ) -> np.ndarray:
        """Calibrate the samples (:func:`.spread.apply_spread`, config ``spread``), in place.

        Each intention group is widened about its weighted mean by the per-step values
        fitted on the train split; weights, intentions and group means are unchanged.
        """
        method = self.config["spread"]
        if method == "none":
            return positions
        origins = np.stack([h[-1] for h in histories]) if histories else np.zeros((0, 2))
        return apply_spread(positions, weights, intention, method, self._spread_params(),
                            origins)

    def _spread_params(self) -> SpreadParams | None:
        """The fitted spread values (loaded and verified once), None for ``"none"``."""
        if self.config["spread"] == "none":
            return None
        loaded = getattr(self, "_spread_loaded", None)
        if loaded is None:
            loaded = self._spread_loaded = SpreadParams.load(self.config["spread_params"])
            loaded.per_step(self.config["spread"], 1)  # the method has values: fail early
        return loaded


register_predictor("mif-ilm")(MIFPredictor)
register_predictor("mif-wlstm")(MIFPredictor)
