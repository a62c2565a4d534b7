"""Compiled (numba) versions of a press's shape work: the lab frame, the cut, the flat under the band
and the back-stress on the patch's ends.

physics.DoughLog calls these on the path kernels.compiled_enabled() picks (the switch, the decorator
and the on-disk cache are kernels.py's); its numpy code stays the reference. They give the numpy
code's bits, not only its numbers to round-off:

- lab, flat widths, near: products, differences, min and max, each exact as numpy does it;
- end_stress: the products in numpy's order and the sums in its pairwise order;
- cut: every elementwise step as numpy evaluates it (same operands, same order, no FMA), the weight
  sum in numpy's pairwise order, and each section area (DoughLog.area, an einsum) in the order of
  numpy's einsum inner loop on x86-64 wheels (SSE baseline: two lanes, eight terms a pass). A numpy
  built for another SIMD baseline (aarch64 with FMA, say) may round an area differently in the last
  bit; tests/test_sim_kernels.py therefore holds the paths to round-off, not to bits.

The guards (physics.MAX_CUT_SHARE, MIN_RADIUS, LATERAL_POWER, FLAT_TOL, FLAT) are arguments, read from the
module at each call, so that a study can change them with setattr and both paths follow.
"""

from __future__ import annotations

import math

import numpy as np

from .kernels import _jit


@_jit
def _sum_sq(x):
    """sum(x * x) of a 1-D array (m^2 for radii in m), summed as numpy's einsum("ik,ik->i") sums one
    row on x86-64: two running sums (the lanes of an SSE register), eight terms a pass taken from the
    end of the pass backwards, then pairs, then the two lanes added. The same bits as np.einsum there."""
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
    if q < n:  # numpy pads the last register with a zero: s1 + 0 * 0 is s1 (a sum of squares, not -0)
        s0 = x[q] * x[q] + s0
    return s0 + s1


@_jit
def _block_sum(x, lo, n):
    """x[lo:lo + n].sum() for n <= 128 in numpy's order: eight running sums (pairwise_sum's block)."""
    if n < 8:
        res = -0.0  # numpy starts short sums at -0.0, which keeps the sign of a sum of negative zeros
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


@_jit
def _pairwise_sum(x, lo, n):
    """x[lo:lo + n].sum() in numpy's pairwise order (np.add.reduce along a contiguous axis): the same
    bits. Up to 128 terms one block; above that numpy sums the two halves (cut at a multiple of 8)
    recursively. The recursion is unrolled onto a stack here: numba segfaults loading a cached
    recursive function (numba issue 6061)."""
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


@_jit
def end_stress(area, ds, strip, rows, friction, weight, stick, sticks):
    """DoughLog._axial_share's back-stress (Pa) on the two end faces of the patch, shape (2, p): the
    force to slide the log beyond each end, sum of friction A ds weight (+ stick strip ds where it
    sticks), over the section of each yielding row. area: (n,) (m^2); ds, strip: (n,) (m); rows: (p,)
    the yielding rows, ascending; friction: the table's; weight: density x g (N/m^3); stick: the
    sticking shear (Pa), added where `sticks`. Products and sums in numpy's order: the same bits."""
    n = area.size
    resist = np.empty(n)
    for i in range(n):
        resist[i] = friction * area[i] * ds[i] * weight
        if sticks:
            resist[i] = resist[i] + stick * strip[i] * ds[i]
    first, last = rows[0], rows[rows.size - 1]
    # numpy's reduction starts from its identity, 0.0 (an end with no dough beyond it pushes nothing)
    before = 0.0 + _pairwise_sum(resist, 0, first)
    after = 0.0 + _pairwise_sum(resist, last + 1, n - last - 1)
    out = np.empty((2, rows.size))
    for j in range(rows.size):
        out[0, j], out[1, j] = before / area[rows[j]], after / area[rows[j]]
    return out


@_jit
def lab(r, cs, sn):
    """DoughLog.lab: boundary points t = r cos psi, z = r sin psi, each slice lifted so that its lowest
    point is on the table. r: (m, K) radii (m); cs, sn: (K,) cos and sin of the lab angles psi.
    Returns t, z, each (m, K) (m)."""
    m, n_k = r.shape
    t, z = np.empty((m, n_k)), np.empty((m, n_k))
    for i in range(m):
        low = np.inf
        for k in range(n_k):
            t[i, k] = r[i, k] * cs[k]
            z[i, k] = r[i, k] * sn[k]
            low = min(low, z[i, k])
        for k in range(n_k):
            z[i, k] -= low
    return t, z


@_jit
def _flat(t_row, z_row, flat_tol, interpolated):
    """One slice's bottom flat (m): the lateral extent of its points below flat_tol (m), and with
    `interpolated` out to where its edges cross flat_tol (physics.FLAT "interpolated"); (K,) rows."""
    n_k = z_row.size
    hi, lo = -np.inf, np.inf
    for k in range(n_k):
        if z_row[k] < flat_tol:
            hi, lo = max(hi, t_row[k]), min(lo, t_row[k])
    if interpolated and hi >= lo:
        for k in range(n_k):
            nxt = (k + 1) % n_k
            if (z_row[k] < flat_tol) != (z_row[nxt] < flat_tol):
                share = (flat_tol - z_row[k]) / (z_row[nxt] - z_row[k])
                crossing = t_row[k] + share * (t_row[nxt] - t_row[k])
                hi, lo = max(hi, crossing), min(lo, crossing)
    return max(hi - lo, 0.0)


@_jit
def flat_widths(t, z, flat_tol, interpolated):
    """DoughLog._flat_widths: each slice's flat on the table, shape (m,) (m); t, z: (m, K) (m)."""
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        out[i] = _flat(t[i], z[i], flat_tol, interpolated)
    return out


@_jit
def near(r, i0, rel, half_width, cs, sn, flat_tol, interpolated):
    """The end of DoughLog.press: the height (m) and widest bottom flat (m) of the slices right under
    the band, |rel| <= half_width (the nearest slice where none is). r: (n, K) radii (m); rel: (m,)
    axial offsets (m) of rows i0 .. i0 + m - 1 from the band centre; cs, sn: (K,) as for `lab`."""
    rows = np.empty(rel.size, np.int64)
    n_rows, nearest = 0, 0
    for j in range(rel.size):
        if abs(rel[j]) <= half_width:
            rows[n_rows] = i0 + j
            n_rows += 1
        if abs(rel[j]) < abs(rel[nearest]):  # np.argmin: ties to the first
            nearest = j
    if n_rows == 0:
        rows[0], n_rows = i0 + nearest, 1
    t, z = lab(r[rows[:n_rows]], cs, sn)
    height, flat = -np.inf, -np.inf
    for j in range(n_rows):
        for k in range(z.shape[1]):
            height = max(height, z[j, k])
        flat = max(flat, _flat(t[j], z[j], flat_tol, interpolated))
    return height, flat


@_jit
def _surface_reach(ri, zc, plane, allow_row, cs, sn, k):
    """DoughLog._surface_reach for boundary point k of one slice (ri, allow_row: (K,) m; zc, plane:
    m), operation for operation; called only where sn[k] > 1e-6."""
    n_k = cs.size
    nxt, prv = (k + 1) % n_k, (k - 1) % n_k
    excess = (zc + ri[k] * sn[k]) - allow_row[k]
    d_t = ri[nxt] * cs[nxt] - ri[prv] * cs[prv]
    d_l = allow_row[nxt] - allow_row[prv]
    den = sn[k] * d_t - cs[k] * d_l
    if not excess > 0.0 or den == 0.0 or not math.isfinite(d_l):
        return plane
    step = excess * d_t / den
    if not (math.isfinite(step) and step >= 0.0):
        return plane
    return ri[k] - min(step, ri[k] - plane)


@_jit
def cut(r, ds, area, rows, allow_top, cut_bottom, alpha, cs, sn, lateral, dphi, guards, surface):
    """DoughLog._cut, in place on rows `rows` (p,) of r (n, K) (m), ds (n,) (m) and area (n,) (m^2).

    allow_top: (p, K) the height each boundary point may keep (m, rest frame; inf: uncut);
    cut_bottom: (p,) (m); alpha: (p,) axial share of each cut; cs, sn: (K,) cos and sin of the lab
    angles; lateral: (K,) |cos psi| ** LATERAL_POWER (from numpy, so its power is numpy's); dphi: the
    angular step (rad); guards = (MAX_CUT_SHARE, MIN_RADIUS m) of physics.py; surface: TOP_CUT is
    "surface" (DoughLog._surface_reach, the same operations). A ds of each row is kept: ds *= a0 /
    area, so the volume is conserved to round-off."""
    max_cut_share, min_radius = guards
    n_k = cs.size
    rn, weight = np.empty(n_k), np.empty(n_k)
    for j in range(rows.size):
        i = rows[j]
        ri = r[i]
        a0 = area[i]
        low = np.inf
        for k in range(n_k):
            low = min(low, ri[k] * sn[k])
        zc = -low  # the centre's height: the slice rests on the table
        for k in range(n_k):
            reach = np.inf  # how far the cut lets the radius reach at this angle
            if sn[k] > 1e-6:
                reach = (allow_top[j, k] - zc) / sn[k]
                if surface:
                    reach = _surface_reach(ri, zc, reach, allow_top[j], cs, sn, k)
            elif sn[k] < -1e-6:
                reach = (cut_bottom[j] - zc) / sn[k]
            rn[k] = min(ri[k], max(reach, min_radius))
        keep = math.sqrt(max((1.0 - max_cut_share) * a0 / max(0.5 * _sum_sq(rn) * dphi, 1e-15), 1.0))
        for k in range(n_k):
            rn[k] = min(ri[k], rn[k] * keep)
            weight[k] = lateral[k] if rn[k] >= ri[k] else 0.0  # only the uncut boundary grows
        d_area = a0 - 0.5 * _sum_sq(rn) * dphi
        total = max(_pairwise_sum(weight, 0, n_k), 1e-12)
        grow = 2.0 * ((1.0 - alpha[j]) * d_area)
        for k in range(n_k):
            ri[k] = math.sqrt(rn[k] * rn[k] + grow * (weight[k] / total) / dphi)
        new = 0.5 * _sum_sq(ri) * dphi
        ds[i] *= a0 / new
        area[i] = new


def warm_up() -> None:
    """Load (or compile) every kernel here on a tiny slice, with the argument types physics.py uses."""
    one, r = np.ones(1), np.full((2, 4), 0.01)
    cs, sn = np.array([1.0, 0.0, -1.0, 0.0]), np.array([0.0, 1.0, 0.0, -1.0])
    t, z = lab(r, cs, sn)
    flat_widths(t, z, 3e-4, True)
    near(r, 0, 0.0 * one, 0.01, cs, sn, 3e-4, True)
    rows = np.zeros(1, np.int64)
    end_stress(np.ones(2), np.ones(2), np.ones(2), rows, 0.5, 1e4, 1e3, True)
    cut(r, np.ones(2), np.ones(2), rows, z[:1], one, one, cs, sn, cs * cs, 1.5, (0.5, 2e-5), True)
