"""Resumable filtering evaluation: the tracks in interleaved chunks, each saved when done.

Chunk ``k`` of ``n`` holds tracks ``k, k + n, ...`` of the split, so any set of finished
chunks is an even sample of the whole split. Each chunk runs like a whole evaluation
(:func:`~crowdnav_mif.evaluation.windows.run_filtering_parallel`, predictors reset with the
seed) and is written to ``<dir>/chunk_<k>of<n>.json`` with its accumulator's raw sums and a
fingerprint of what determines it (predictors' resolved configs and weight digests, the
chunk's track ids, window spec, seed, concurrency, workers); a rerun reuses every chunk
whose fingerprint matches and computes the rest. The merged result is a draw of the same
evaluation (the MIF's random stream restarts per chunk, as it does per worker).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from crowdnav_mif.data.types import Track
from crowdnav_mif.evaluation.windows import (
    Accumulator,
    FilterRun,
    WindowSpec,
    merge_runs,
    run_filtering_parallel,
)
from crowdnav_mif.io import atomic_write, stable_hash
from crowdnav_mif.predictors.base import Predictor


def chunk_fingerprint(
    tracks: Sequence[Track], keys: dict[str, Any], spec: WindowSpec, seed: int,
    concurrency: int, workers: int,
) -> str:
    """Hash of everything that determines one chunk's result."""
    return stable_hash([t.track_id for t in tracks], keys, spec.__dict__, seed, concurrency,
                       workers)


def save_chunk(path: Path, run: FilterRun, fingerprint: str) -> None:
    """Write one chunk's sums, counts and timing atomically."""
    doc = {"fingerprint": fingerprint, "acc": run.acc.to_json(), "seconds": run.seconds,
           "n_tracks": run.n_tracks, "n_windows": run.n_windows}
    with atomic_write(path, "w") as fh:
        fh.write(json.dumps(doc))


def load_chunk(path: Path, fingerprint: str) -> FilterRun | None:
    """A saved chunk, or None when missing, unreadable or computed for something else."""
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if doc.get("fingerprint") != fingerprint:
        return None
    return FilterRun(acc=Accumulator.from_json(doc["acc"]), seconds=doc["seconds"],
                     n_tracks=int(doc["n_tracks"]), n_windows=int(doc["n_windows"]))


def run_filtering_chunked(
    tracks: Sequence[Track], predictors: dict[str, Predictor], spec: WindowSpec,
    seed: int, concurrency: int, workers: int, chunks: int, directory: Path,
    limit: int | None = None, progress: Callable[[int], None] | None = None,
) -> tuple[FilterRun, int]:
    """The filtering evaluation over ``chunks`` interleaved chunks, resumable.

    Args:
        tracks: the split's tracks.
        predictors: name -> predictor (reset with ``seed`` per chunk).
        spec: window spec.
        seed: the predictors' seed.
        concurrency: tracks replayed at once.
        workers: processes per chunk.
        chunks: number of interleaved chunks.
        directory: where the chunk files live.
        limit: use only the first ``limit`` chunks (a partial result from the chunks done).
        progress: called with the number of tracks finished (or reused).

    Returns:
        The merged run and the number of chunks in it.
    """
    directory.mkdir(parents=True, exist_ok=True)
    keys = {k: p.cache_key() for k, p in predictors.items()}
    used = chunks if limit is None else min(limit, chunks)
    parts = []
    for k in range(used):
        part_tracks = list(tracks[k::chunks])
        fp = chunk_fingerprint(part_tracks, keys, spec, seed, concurrency, workers)
        path = directory / f"chunk_{k}of{chunks}.json"
        run = load_chunk(path, fp)
        if run is None:
            run = run_filtering_parallel(part_tracks, predictors, spec, seed, concurrency,
                                         workers, progress)
            save_chunk(path, run, fp)
        elif progress:
            progress(len(part_tracks))
        parts.append(run)
    return merge_runs(parts, list(predictors)), used
