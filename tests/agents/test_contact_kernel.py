"""The planner's compiled contact loop equals its numpy formulation bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from crowdnav_mif.agents.contact_kernel import contact_terms


def contact_terms_numpy(
    px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray, arrived: np.ndarray,
    times: np.ndarray, contact: np.float32, margin: np.float32, slope: np.float32,
) -> tuple[np.ndarray, np.ndarray]:
    """``contact_terms`` as the numpy array expressions the planner used before (reference)."""
    gap = px[:, None] - qx[None]  # (C, M, J)
    dy = py[:, None] - qy[None]
    np.multiply(gap, gap, out=gap)
    np.multiply(dy, dy, out=dy)
    gap += dy
    np.sqrt(gap, out=gap)
    gap -= contact
    hit = gap < margin
    hit &= ~arrived[:, None]
    idx = np.argmax(hit, -1)
    first = np.where(np.take_along_axis(hit, idx[..., None], -1)[..., 0], times[idx], np.inf)
    np.multiply(gap, slope, out=dy)
    dy += np.float32(1.0)
    np.maximum(dy, np.float32(0.0), out=dy)
    return first, dy.sum(-1)


def _inputs(rng: np.random.Generator, n_c: int, n_m: int, n_j: int, spread: float):
    """Straight candidate paths from the origin and wandering pedestrians around them."""
    t = np.arange(1, n_j + 1) * 0.1
    ang = rng.uniform(-np.pi, np.pi, n_c)
    speed = rng.uniform(0.0, 1.5, n_c)
    px = (np.cos(ang) * speed)[:, None] * t
    py = (np.sin(ang) * speed)[:, None] * t
    start = rng.uniform(-spread, spread, (n_m, 1, 2))
    walk = np.cumsum(rng.normal(0.0, 0.12, (n_m, n_j, 2)), axis=1)
    q = (start + walk).astype(np.float32)
    goal = rng.uniform(-3.0, 3.0, 2)
    arrived = np.maximum.accumulate(np.hypot(goal[0] - px, goal[1] - py) < 0.4, axis=1)
    return (px.astype(np.float32), py.astype(np.float32), np.ascontiguousarray(q[..., 0]),
            np.ascontiguousarray(q[..., 1]), arrived, t, np.float32(0.55), np.float32(0.1),
            np.float32(-1.0 / 0.6))


@pytest.mark.parametrize("n_j", [5, 8, 13, 40, 128])
@pytest.mark.parametrize("spread", [0.5, 3.0])
def test_contact_terms_equal_numpy_bit_for_bit(n_j, spread):
    rng = np.random.default_rng(n_j * 10 + int(spread))
    for _ in range(20):
        args = _inputs(rng, int(rng.integers(1, 100)), int(rng.integers(1, 20)), n_j, spread)
        first, prox = contact_terms(*args)
        first_np, prox_np = contact_terms_numpy(*args)
        assert first.dtype == first_np.dtype and prox.dtype == prox_np.dtype
        np.testing.assert_array_equal(first, first_np)
        np.testing.assert_array_equal(prox, prox_np)


def test_contact_terms_see_contacts_and_far_pedestrians():
    """A pedestrian on the path is hit (at its first contact time); a far one adds nothing."""
    t = np.arange(1, 41) * 0.1
    px = np.array([t * 1.0, t * 0.0], np.float32)  # candidate 0 drives +x, 1 stands still
    py = np.zeros((2, 40), np.float32)
    qx = np.array([np.full(40, 2.0), np.full(40, 20.0)], np.float32)
    qy = np.zeros((2, 40), np.float32)
    first, prox = contact_terms(px, py, qx, qy, np.zeros((2, 40), bool), t, np.float32(0.55),
                                np.float32(0.1), np.float32(-1.0 / 0.6))
    assert first[0, 0] == pytest.approx(t[np.argmax(2.0 - t - 0.55 < 0.1)])
    assert np.isinf(first[1, 0]) and np.isinf(first[:, 1]).all()
    assert prox[0, 0] > 0 and prox[1, 0] == 0 and (prox[:, 1] == 0).all()


def test_contact_terms_refuse_more_plan_times_than_numpy_sums_pairwise():
    args = _inputs(np.random.default_rng(0), 3, 2, 129, 1.0)
    with pytest.raises(ValueError, match="at most 128 plan times"):
        contact_terms(*args)
