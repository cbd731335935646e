"""The resumable chunked filtering evaluation (crowdnav_mif.evaluation.chunks)."""

from __future__ import annotations

import numpy as np
import pytest

from crowdnav_mif.data.types import Track
from crowdnav_mif.evaluation import chunks
from crowdnav_mif.evaluation.windows import WindowSpec, run_filtering
from crowdnav_mif.forum import REGION_CENTRES, region_of
from crowdnav_mif.predictors import make_predictor


def _track(i: int, j: int, k: int) -> Track:
    a, b = REGION_CENTRES[i], REGION_CENTRES[j]
    n = int(np.linalg.norm(b - a) / 0.12) + 1
    xy = a + (b - a) * np.linspace(0, 1, n)[:, None]
    xy = xy + 0.02 * np.sin(np.arange(n) / 3.0)[:, None]
    return Track(f"t{k}", "synthetic", 0, xy, int(region_of(xy[-1])))


TRACKS = [_track(2, 19, 0), _track(12, 28, 1), _track(5, 22, 2), _track(7, 30, 3)]


def _preds():
    return {"cv": make_predictor("cv"), "mif": make_predictor("mif-ilm", nti=34)}


def _run(tmp_path, limit=None):
    return chunks.run_filtering_chunked(TRACKS, _preds(), WindowSpec(), 0, 64, 1, 2,
                                        tmp_path, limit)


def test_chunks_equal_their_separate_runs_and_are_reused(tmp_path, monkeypatch):
    run, used = _run(tmp_path)
    assert used == 2 and run.n_tracks == 4
    parts = [run_filtering(TRACKS[k::2], _preds(), seed=0) for k in range(2)]
    assert run.n_windows == sum(p.n_windows for p in parts)
    for key in (("cv", "-", "h20"), ("mif", "1", "h50"), ("mif", "iea", "final")):
        for m in ("mean_aoe", "iea1"):
            n = sum(p.acc.count(key, m) for p in parts)
            assert run.acc.count(key, m) == n
            if n:
                s = sum(p.acc.mean(key, m) * p.acc.count(key, m) for p in parts)
                assert run.acc.mean(key, m) == pytest.approx(s / n, rel=1e-12)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chunk_0of2.json", "chunk_1of2.json"]

    def boom(*a, **k):
        raise AssertionError("a finished chunk was recomputed")

    monkeypatch.setattr(chunks, "run_filtering_parallel", boom)
    again, _ = _run(tmp_path)
    assert again.acc.as_rows() == run.acc.as_rows()


def test_a_stale_chunk_is_recomputed_and_a_limit_gives_a_partial_run(tmp_path):
    part, used = _run(tmp_path, limit=1)
    assert used == 1 and part.n_tracks == 2
    (tmp_path / "chunk_0of2.json").write_text('{"fingerprint": "other"}')
    run, used = _run(tmp_path)
    assert used == 2 and run.n_tracks == 4
    assert chunks.load_chunk(tmp_path / "chunk_0of2.json", "other") is None
