"""Deterministic, seeded train/val/test splits of tracks (disjoint by ``track_id``).

* ``mode="random"`` (the paper's 80/20, §IV): within each day, tracks ordered by id are
  permuted by a generator seeded with ``(seed, day)``; the first ``round(test_frac * n)`` go
  to test, and ``round(val_frac * n_train)`` of the rest (also per day) to validation.
  Stratifying by day keeps every day's crowd conditions on both sides; the result does not
  depend on the order in which the tracks are passed in, nor on which other days are loaded.
* ``mode="by-day"``: whole days go to test (``test_days``, or ``max(1, round(test_frac *
  n_days))`` days drawn with the seed); validation is a seeded slice of the train tracks.
* ``mode="by-time"`` (**the project's split**, :data:`PROJECT_SPLIT`): every day is cut into
  blocks of ``block_s`` = 120 s and every ``test_every``-th block (index ``n - 1`` modulo n)
  is test; a track belongs to the block of its first point. The environment's held-out
  episodes use exactly this rule (:func:`time_block_is_test`, called by
  ``envs.crowd.ReplayCrowd``), so the pedestrians of a benchmark's test episodes are unseen by
  every predictor trained on the train split. Validation is a seeded ``val_frac`` of each
  day's train-block tracks (model selection never sees test pedestrians).
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Sequence

import numpy as np

from crowdnav_mif.data.types import DT, Dataset, Split, Track

MODES = ("random", "by-day", "by-time")

#: Block length [s] and test period of the project's by-time split (env and predictors).
BLOCK_S: float = 120.0
TEST_EVERY: int = 5
#: The one split definition shared by the predictors' training and the env's held-out
#: episodes (keyword arguments of :func:`split_tracks`).
PROJECT_SPLIT: dict = {"mode": "by-time", "seed": 0, "val_frac": 0.1, "block_s": BLOCK_S,
                       "test_every": TEST_EVERY}


def time_block_is_test(
    start_steps: np.ndarray, dt: float, block_s: float = BLOCK_S, test_every: int = TEST_EVERY
) -> np.ndarray:
    """Whether each track (by the global step of its first point) lies in a test block.

    Args:
        start_steps: first global step of each track on its day's grid, shape (n,).
        dt: grid step [s].
        block_s: block length [s].
        test_every: every ``test_every``-th block (index ``test_every - 1`` modulo it) is test.

    Returns:
        Boolean mask, shape (n,).
    """
    if not block_s > 0 or int(test_every) < 1:
        raise ValueError(f"need block_s > 0 and test_every >= 1, got {block_s}, {test_every}")
    block = np.floor_divide(np.asarray(start_steps, np.int64), max(1, round(block_s / dt)))
    return (block % int(test_every)) == int(test_every) - 1


def _rng(seed: int, tag: str) -> np.random.Generator:
    """A generator seeded by ``seed`` and a stable hash of ``tag`` (not PYTHONHASHSEED)."""
    return np.random.default_rng([int(seed), zlib.crc32(tag.encode())])


def _shuffled(tracks: Sequence[Track], rng: np.random.Generator) -> list[Track]:
    ordered = sorted(tracks, key=lambda t: t.track_id)
    return [ordered[i] for i in rng.permutation(len(ordered))]


def _group_by_day(tracks: Iterable[Track]) -> dict[str, list[Track]]:
    groups: dict[str, list[Track]] = {}
    for t in tracks:
        groups.setdefault(t.day, []).append(t)
    return dict(sorted(groups.items()))


def _take_per_day(
    tracks: list[Track], frac: float, seed: int, label: str
) -> tuple[list[Track], list[Track]]:
    """Split off a seeded share ``frac`` of each day's tracks: returns (rest, taken).

    ``label`` ("test" or "val") keys the per-day generator, so the two slices draw
    independently.
    """
    rest: list[Track] = []
    taken: list[Track] = []
    for day, group in _group_by_day(tracks).items():
        shuffled = _shuffled(group, _rng(seed, f"{label}:{day}"))
        n_take = round(frac * len(shuffled))
        taken += shuffled[:n_take]
        rest += shuffled[n_take:]
    return rest, taken


def split_tracks(
    tracks: Sequence[Track] | Dataset,
    mode: str = "random",
    seed: int = 0,
    test_frac: float = 0.2,
    val_frac: float = 0.1,
    test_days: Sequence[str] | None = None,
    block_s: float = BLOCK_S,
    test_every: int = TEST_EVERY,
    dt: float = DT,
) -> Split:
    """Split tracks into disjoint train / val / test lists.

    Args:
        tracks: the tracks (or a Dataset); ids must be unique.
        mode: ``"random"`` (by trajectory within each day), ``"by-day"`` or ``"by-time"``.
        seed: the split seed; same inputs and seed give the same split.
        test_frac: share of each day's tracks (random) or of the days (by-day) held out.
        val_frac: share of the train part moved to validation.
        test_days: by-day only: the test days (default: drawn with ``seed``).
        block_s: by-time only: block length [s].
        test_every: by-time only: every n-th block is test.
        dt: by-time only: the tracks' grid step [s].

    Returns:
        Split whose lists are sorted by track id.

    Raises:
        ValueError: unknown mode, fractions outside [0, 1), duplicate ids, unknown test day.
    """
    tracks = list(tracks.tracks if isinstance(tracks, Dataset) else tracks)
    if mode not in MODES:
        raise ValueError(f"unknown split mode '{mode}' (known: {', '.join(MODES)})")
    for name, frac in (("test_frac", test_frac), ("val_frac", val_frac)):
        if not 0.0 <= frac < 1.0:
            raise ValueError(f"{name} must be in [0, 1), got {frac}")
    if len({t.track_id for t in tracks}) != len(tracks):
        raise ValueError("split_tracks: track ids are not unique")
    if mode == "random":
        train, test = _take_per_day(tracks, test_frac, seed, "test")
    elif mode == "by-time":
        mask = time_block_is_test(np.array([t.start_step for t in tracks]), dt, block_s,
                                  test_every)
        train = [t for t, m in zip(tracks, mask, strict=True) if not m]
        test = [t for t, m in zip(tracks, mask, strict=True) if m]
    else:
        train, test = _day_split(tracks, seed, test_frac, test_days)
    train, val = _take_per_day(train, val_frac, seed, "val")

    def key(t: Track) -> str:
        return t.track_id

    return Split(train=sorted(train, key=key), val=sorted(val, key=key), test=sorted(test, key=key))


def project_split(tracks: Sequence[Track] | Dataset) -> Split:
    """The project's train / val / test split (:data:`PROJECT_SPLIT`, shared with the env)."""
    return split_tracks(tracks, **PROJECT_SPLIT)


def _day_split(
    tracks: list[Track], seed: int, test_frac: float, test_days: Sequence[str] | None
) -> tuple[list[Track], list[Track]]:
    groups = _group_by_day(tracks)
    days = list(groups)
    if test_days is None:
        n = max(1, round(test_frac * len(days))) if len(days) > 1 else 0
        order = _rng(seed, "days").permutation(len(days))
        chosen = {days[i] for i in order[:n]}
    else:
        chosen = set(test_days)
        unknown = sorted(chosen - set(days))
        if unknown:
            raise ValueError(
                f"test day(s) {', '.join(unknown)} not in the tracks (days: {', '.join(days)})"
            )
    train = [t for d in days if d not in chosen for t in groups[d]]
    test = [t for d in days if d in chosen for t in groups[d]]
    return train, test
