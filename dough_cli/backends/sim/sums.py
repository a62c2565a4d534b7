"""Sums in a fixed order, so that a section's area or a back-stress is the same float on any machine
and in any numpy build.

A float sum depends on the order of its terms in the last bits, and over hundreds of rolls the last
bits of one press become a different dough. The orders here are those the committed data sets and
tests/golden/ were made with: `sum_sq` two interleaved running sums, eight terms a pass, taken from
the end of the pass backwards (the order of an SSE2 einsum), `pairwise_sum` eight running sums per
block of 128 and pairwise above that (the order of numpy's add.reduce).
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit


@jit
def sum_sq(x):
    """sum(x * x) of a 1-D array (m^2 for radii in m)."""
    n = x.size
    s0, s1 = 0.0, 0.0
    q = 0
    while q + 8 <= n:
        u0 = x[q + 6] * x[q + 6] + s0
        u1 = x[q + 7] * x[q + 7] + s1
        u0 = x[q + 4] * x[q + 4] + u0
        u1 = x[q + 5] * x[q + 5] + u1
        u0 = x[q + 2] * x[q + 2] + u0
        u1 = x[q + 3] * x[q + 3] + u1
        s0 = x[q] * x[q] + u0
        s1 = x[q + 1] * x[q + 1] + u1
        q += 8
    while q + 2 <= n:
        s0 = x[q] * x[q] + s0
        s1 = x[q + 1] * x[q + 1] + s1
        q += 2
    if q < n:  # an odd count: the last term goes to the first sum
        s0 = x[q] * x[q] + s0
    return s0 + s1


@jit
def areas(r, dphi):
    """Cross-section areas 1/2 sum_k r_k^2 dphi of every row of r (n, K) (m), shape (n,) (m^2)."""
    out = np.empty(r.shape[0])
    for i in range(r.shape[0]):
        out[i] = 0.5 * sum_sq(r[i]) * dphi
    return out


@jit
def _block_sum(x, lo, n):
    """x[lo:lo + n].sum() for n <= 128: eight running sums, then the rest in turn."""
    if n < 8:
        res = -0.0  # the sum of no terms, or of negative zeros, is -0.0
        for i in range(lo, lo + n):
            res += x[i]
        return res
    r0, r1, r2, r3 = x[lo], x[lo + 1], x[lo + 2], x[lo + 3]
    r4, r5, r6, r7 = x[lo + 4], x[lo + 5], x[lo + 6], x[lo + 7]
    i = 8
    while i < n - n % 8:
        r0 += x[lo + i]
        r1 += x[lo + i + 1]
        r2 += x[lo + i + 2]
        r3 += x[lo + i + 3]
        r4 += x[lo + i + 4]
        r5 += x[lo + i + 5]
        r6 += x[lo + i + 6]
        r7 += x[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[lo + i]
        i += 1
    return res


@jit
def pairwise_sum(x, lo, n):
    """x[lo:lo + n].sum(): up to 128 terms one block; above that the two halves (cut at a multiple
    of 8) summed recursively. The recursion is unrolled onto a stack: numba segfaults loading a
    cached recursive function (https://github.com/numba/numba/issues/6061)."""
    if n <= 128:
        return _block_sum(x, lo, n)
    seg_lo, seg_n, stage = np.empty(64, np.int64), np.empty(64, np.int64), np.zeros(64, np.int64)
    vals = np.empty(64)  # the finished halves, in order; depth <= log2(n) < 64
    top, n_vals = 0, 0
    seg_lo[0], seg_n[0] = lo, n
    while top >= 0:
        a, m = seg_lo[top], seg_n[top]
        if m <= 128:
            vals[n_vals] = _block_sum(x, a, m)
            n_vals += 1
            top -= 1
            continue
        half = m // 2
        half -= half % 8
        if stage[top] == 2:  # both halves done: their sum replaces them
            vals[n_vals - 2] += vals[n_vals - 1]
            n_vals -= 1
            top -= 1
            continue
        stage[top] += 1
        top += 1
        seg_lo[top], seg_n[top], stage[top] = (a, half, 0) if stage[top - 1] == 1 else (a + half, m - half, 0)
    return vals[0]


@jit
def centres_and_weights(ds, area):
    """DoughLog.s_centers' terms for slices of thicknesses ds and areas `area` (n,): each slice's
    centre from the log's end, the running sum of ds (added in turn, as np.cumsum adds) less half
    its own; its weight A ds; and the weights' sum (as pairwise_sum adds)."""
    n = ds.size
    centre, weight = np.empty(n), np.empty(n)
    edge = 0.0
    for i in range(n):
        edge = ds[i] if i == 0 else edge + ds[i]
        centre[i] = edge - 0.5 * ds[i]
        weight[i] = area[i] * ds[i]
    return centre, weight, pairwise_sum(weight, 0, n)
