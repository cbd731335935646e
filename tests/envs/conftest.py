"""Small hand-made crowds for fast env tests (no data files, no synthetic generator)."""

from __future__ import annotations

import numpy as np
import pytest
from crowdnav_mif.envs.crowd import ReplayCrowd, SplitSpec

from crowdnav_mif import forum
from crowdnav_mif.data.types import Track


def line_track(k: int, day: str, start_step: int, a, b, speed: float = 1.2) -> Track:
    """A pedestrian walking from a to b at ``speed`` [m/s], ending in b's region."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, int(np.linalg.norm(b - a) / (speed * 0.1)))
    xy = a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]
    return Track(f"{day}:R{k}", day, start_step, xy, int(forum.region_of(b)))


def make_tracks(n_tracks: int = 60, day: str = "T1", seed: int = 0, duration: int = 3000):
    """Pedestrians crossing between random region centres over ``duration`` steps."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_tracks):
        i, j = rng.choice(forum.N_INTENTIONS, size=2, replace=False)
        a = forum.REGION_CENTRES[i] + rng.uniform(-0.5, 0.5, 2)
        b = forum.REGION_CENTRES[j]
        out.append(line_track(k, day, int(rng.integers(0, duration)), a, b, rng.uniform(0.8, 1.5)))
    return out


@pytest.fixture(scope="session")
def track_factory():
    return line_track


@pytest.fixture(scope="session")
def small_tracks():
    return make_tracks(60, "T1", 0) + make_tracks(40, "T2", 1)


@pytest.fixture()
def small_crowd(small_tracks):
    return ReplayCrowd(small_tracks, split="train", spec=SplitSpec(block_s=60.0))


@pytest.fixture(scope="session")
def tracks_maker():
    """:func:`make_tracks` (n_tracks, day, seed, duration) for tests that need their own day."""
    return make_tracks
