"""The planner's inner loop, compiled: first predicted contact and proximity cost per pair.

:meth:`agents.planner.MPCPlanner.cost_terms` needs, for every candidate velocity c and
pedestrian trajectory m, the surface gaps at the J plan times, the first time the gap falls
below the contact margin (before the robot has arrived) and the clipped proximity cost
summed over the plan times. As numpy array expressions that is about fifteen passes over
(C, M, J) temporaries (98 x 18 x 40 at x10), called up to three times per env step in the
dense setups (the residual's planner, the ``planner_costs`` and ``privileged_costs``
entries): the largest single cost of their training steps. One fused loop with numba (a
maintained JIT compiler, already installed with pysocialforce) reads each distance once and
writes two (C, M) results.

The results are bit for bit those of the numpy expressions it replaced (kept as the
reference in ``tests/agents/test_contact_kernel.py``, which compares the two): the same
float32 operations in the same order (no fast-math, so no fused multiply-adds), numpy's
pairwise summation order for the float32 sum over the plan times (8 accumulators, which
numpy uses for up to 128 terms), and the exponential and the weighted sums over
trajectories left to numpy in the caller. The compiled code is cached on disk
(``cache=True``: numba's ``__pycache__`` next to this file, or its user cache directory when
that is read-only), so a process pays the compilation (a few seconds) once per install.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: numpy's pairwise summation switches to recursive halving above this many terms
_PW_BLOCKSIZE = 128


@numba.njit(cache=True)
def _pairwise_sum(a: np.ndarray) -> np.float32:
    """The float32 pairwise sum of ``a`` in numpy's order (n <= 128): 8 accumulators."""
    n = a.shape[0]
    if n < 8:
        res = np.float32(0.0)
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    while i < n - (n % 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


#: plan times per block of the broad phase
_BLOCK = 8
#: [m] slack of the broad phase's test against float32 rounding of the exact gaps
_SLACK = 1.0e-3


@numba.njit(cache=True)
def _boxes(x, y, n_b):
    """Per row and block of ``_BLOCK`` plan times: (x_min, x_max, y_min, y_max)."""
    n, n_j = x.shape
    out = np.empty((n, n_b, 4), np.float64)
    for i in range(n):
        for b in range(n_b):
            lo, hi = b * _BLOCK, min((b + 1) * _BLOCK, n_j)
            x0 = x1 = x[i, lo]
            y0 = y1 = y[i, lo]
            for j in range(lo + 1, hi):
                x0, x1 = min(x0, x[i, j]), max(x1, x[i, j])
                y0, y1 = min(y0, y[i, j]), max(y1, y[i, j])
            out[i, b, 0], out[i, b, 1], out[i, b, 2], out[i, b, 3] = x0, x1, y0, y1
    return out


@numba.njit(cache=True)
def _contact_loop(px, py, qx, qy, arrived, times, contact, margin, slope, skip, first, prox):
    n_c, n_j = px.shape
    n_m = qx.shape[0]
    n_b = (n_j + _BLOCK - 1) // _BLOCK
    pbox, qbox = _boxes(px, py, n_b), _boxes(qx, qy, n_b)
    buf = np.empty(n_j, np.float32)
    one, zero = np.float32(1.0), np.float32(0.0)
    for c in range(n_c):
        for m in range(n_m):
            f = np.inf
            for b in range(n_b):
                lo, hi = b * _BLOCK, min((b + 1) * _BLOCK, n_j)
                # broad phase: the gap between the two boxes bounds every gap in the block
                bx = max(0.0, qbox[m, b, 0] - pbox[c, b, 1], pbox[c, b, 0] - qbox[m, b, 1])
                by = max(0.0, qbox[m, b, 2] - pbox[c, b, 3], pbox[c, b, 2] - qbox[m, b, 3])
                if math.sqrt(bx * bx + by * by) - contact > skip:
                    for j in range(lo, hi):  # no contact, no proximity cost: exact zeros
                        buf[j] = zero
                    continue
                for j in range(lo, hi):
                    dx = px[c, j] - qx[m, j]
                    dy = py[c, j] - qy[m, j]
                    g = np.sqrt(dx * dx + dy * dy) - contact
                    if f == np.inf and g < margin and not arrived[c, j]:
                        f = times[j]
                    v = g * slope + one
                    buf[j] = v if v > zero else zero
            first[c, m] = f
            prox[c, m] = _pairwise_sum(buf)


def contact_terms(
    px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray, arrived: np.ndarray,
    times: np.ndarray, contact: np.float32, margin: np.float32, slope: np.float32,
) -> tuple[np.ndarray, np.ndarray]:
    """First predicted contact time and summed proximity cost of every (candidate, trajectory).

    Args:
        px: the robot's path per candidate relative to its position, x [m], (C, J) float32.
        py: its y [m], (C, J) float32.
        qx: the pedestrian trajectories on the plan grid, x [m], (M, J) float32.
        qy: their y [m], (M, J) float32.
        arrived: (C, J) bool, the robot has reached the goal by that plan time.
        times: the plan times [s], (J,) float64.
        contact: robot + pedestrian radius [m], float32.
        margin: the surface gap counted as a contact [m], float32.
        slope: -1 / comfort [1/m], float32.

    Returns:
        ``first`` (C, M) float64: the first plan time with a surface gap below ``margin``
        and the robot not yet arrived, inf if none; ``prox`` (C, M) float32: the sum over
        the plan times of max(0, 1 + slope * gap).
    """
    if px.shape[1] > _PW_BLOCKSIZE:
        raise ValueError(f"contact_terms sums at most {_PW_BLOCKSIZE} plan times the way numpy "
                         f"does, got {px.shape[1]}")
    n_c, n_m = px.shape[0], qx.shape[0]
    first = np.empty((n_c, n_m), np.float64)
    prox = np.empty((n_c, n_m), np.float32)
    # a block of plan times whose gaps all exceed this contributes nothing (max(0, 1 + slope *
    # gap) = 0 beyond -1 / slope, and no contact beyond the margin)
    skip = max(-1.0 / float(slope), float(margin)) + _SLACK
    _contact_loop(px, py, qx, qy, arrived, times, contact, margin, slope, skip, first, prox)
    return first, prox

