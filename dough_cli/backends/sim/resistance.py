"""The dough's push-back on the band at one apex height: F_dough(a) = sum_i q_i ds_i (contact.py).

The band lies on the dough as its arc between the points where its straight spans leave the dough,
and as those spans beyond them. A boundary point is under the band where its height, lifted by the
arc's depth below the apex there (its "cut top"), stands above the apex. Per slice i with indentation
e_i, contact chord c_i and height h_i:

    q_i = p_i c_i min(1, e_i / e_y,i),   e_y,i = eps_y h_i            (elastic up to the yield strain)
    p_i = c_p sigma_f(rate_i) (1 + mu min(c_i, b) / (2 h_sq,i))        (friction hill)
    rate_i = (e_i - e_y,i)+ / (h_i dt)                                 (plastic strain rate)

with sigma_f the Herschel-Bulkley flow stress s0 + (sigma_y - s0) (rate / rate_ref)^m. The chord runs
out to where the cut top crosses the apex height along the boundary's edges, so that it moves
smoothly with the apex instead of by a whole angular step.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit


@jit
def row_max(a, i, start):
    """max(start, a[i, 0], a[i, 1], ...) of a 2-D array a, as a running max(best, x) in that order
    gives it: NaNs passed over (but a NaN start), the first of equal values.

    A running max is a chain of compare-and-select, each waiting on the one before; four running
    maxima over interleaved elements, then combined, take a quarter of the waits. The largest value
    is the same in any order; which of equal values comes out is not where they are +0.0 and -0.0,
    so a row whose max is zero is taken again in order."""
    n = a.shape[1]
    b0, b1, b2, b3 = start, start, start, start
    k = 0
    while k + 4 <= n:
        b0, b1 = max(b0, a[i, k]), max(b1, a[i, k + 1])
        b2, b3 = max(b2, a[i, k + 2]), max(b3, a[i, k + 3])
        k += 4
    for q in range(k, n):
        b0 = max(b0, a[i, q])
    best = max(max(b0, b1), max(b2, b3))
    if best == 0.0:
        best = start
        for q in range(n):
            best = max(best, a[i, q])
    return best


@jit
def profile_top(top, zz, tt, apex, leave, reach, eff, eff_max):
    """Fills eff (m, c) with each point's cut top against the band as it lies, the arc between the
    spans' departure points and the straight spans beyond, and eff_max (m,) with each row's highest.
    top: (m, c) the cut tops against the arc alone; leave: band.band_force's departure points;
    reach = (top_max, zz_max, t_hi, t_lo), each (m,): per row the highest of top and of zz, and the
    largest and smallest lateral offset.

    A span's line falls away from its departure point, in floats too (each operation is monotone),
    so no cut top of a row stands above the one of its highest point at its outermost offset: a row
    whose bound stays at or below the apex is not under the band, and gets the bound as its highest
    and no cut tops (dough_force reads a row's only where its highest is above the apex)."""
    t_l, t_r, z_l, z_r, s_l, s_r = leave
    top_max, zz_max, t_hi, t_lo = reach
    for i in range(top.shape[0]):
        right = zz_max[i] + (apex - (z_r - s_r * (t_hi[i] - t_r)))
        left = zz_max[i] + (apex - (z_l - s_l * (t_l - t_lo[i])))
        bound = max(top_max[i], max(right, left))
        if bound <= apex:
            eff_max[i] = bound
            continue
        for c in range(top.shape[1]):  # both spans' values, then a select: no branch to mispredict
            t = tt[i, c]
            right = zz[i, c] + (apex - (z_r - s_r * (t - t_r)))
            left = zz[i, c] + (apex - (z_l - s_l * (t_l - t)))
            eff[i, c] = right if t > t_r else (left if t < t_l else top[i, c])
        eff_max[i] = row_max(eff, i, -np.inf)


@jit
def _extent(top, tt, i, apex, adjacent):
    """(t_hi, t_lo) of slice i: the lateral extent (m) of its points under the band (their cut top
    above the apex), widened to where the cut top crosses the apex height along each edge between
    a point under the band and a neighbour that is not.

    One pass over the row finds both. The points' extremes and the crossings' are kept apart and
    joined at the end, the points' first: a running max keeps the first element of the largest
    value, so this is the float of a running max over the points, then over the crossings (which
    of +0.0 and -0.0 included)."""
    nc = top.shape[1]
    t_hi, t_lo, cross_hi, cross_lo = -np.inf, np.inf, -np.inf, np.inf
    in_next = top[i, 0] > apex
    for c in range(nc):
        c2 = c + 1 if c + 1 < nc else 0
        in_c, in_next = in_next, top[i, c2] > apex
        if in_c:
            t_hi, t_lo = max(t_hi, tt[i, c]), min(t_lo, tt[i, c])
        if adjacent[c] and in_c != in_next:
            top_in, top_out = (top[i, c], top[i, c2]) if in_c else (top[i, c2], top[i, c])
            t_in, t_out = (tt[i, c], tt[i, c2]) if in_c else (tt[i, c2], tt[i, c])
            cross = t_in + (top_in - apex) / (top_in - top_out) * (t_out - t_in)
            cross_hi, cross_lo = max(cross_hi, cross), min(cross_lo, cross)
    return max(t_hi, cross_hi), min(t_lo, cross_lo)


@jit
def dough_force(apex, slices, dough, out, adjacent):
    """The push-back (N) at apex height `apex` (m), from the cut tops `profile_top` filled in. Fills
    out = (e, chord, squeezed, pressure), shapes (m,): indentation, chord, squeezed layer (m),
    pressure (Pa).

    slices = (top, tt, top_max, edge, e_y, height_dt, floor, ds): top, tt (m, c) cut tops and lateral
    offsets (m), the rest (m,) (m; height_dt m s). dough: the material tuple of contact.solve_press.
    adjacent: (c,) whether each column and the next are neighbouring angles (an edge of the
    boundary joins them)."""
    top, tt, top_max, edge, e_y, height_dt, floor, ds = slices
    e, chord, squeezed, pressure = out
    _, contact_factor, sigma_f, static_fraction, rate_ref, flow_index, mu, band_width, _ = dough
    s0 = static_fraction * sigma_f
    total = 0.0
    for i in range(top.shape[0]):
        e_i = max(top_max[i] - apex, 0.0)
        c_i = 0.0
        if e_i > 0.0:  # else no point of the slice is cut, and its chord is 0
            t_hi, t_lo = _extent(top, tt, i, apex, adjacent)
            c_i = t_hi - t_lo
        rate = max(e_i - e_y[i], 0.0) / height_dt[i]
        # At rate 0 the flow stress is s0 (0 ** m = 0), without the costly pow.
        flow = s0 if rate == 0.0 else s0 + (sigma_f - s0) * (max(rate, 0.0) / rate_ref) ** flow_index
        p_i = contact_factor * flow
        sq_i = max(apex - edge[i], floor[i])
        p_i = p_i * (1.0 + mu * min(c_i, band_width) / (2.0 * sq_i))
        total += p_i * c_i * min(1.0, e_i / e_y[i]) * ds[i]
        e[i], chord[i], squeezed[i], pressure[i] = e_i, c_i, sq_i, p_i
    return total


@jit
def resistance(apex, leave, top, zz, reach, slices, dough, out, adjacent):
    """The dough's push-back (N) at apex height `apex` (m) under the band whose spans leave the
    dough at `leave` (band.band_force's); top: (m, c) the cut tops against the arc alone; zz: (m, c)
    the points' heights as the band sees them; reach: per row bounds as for `profile_top`; the rest
    as for `dough_force`, whose slices' first and third entries this fills in."""
    profile_top(top, zz, slices[1], apex, leave, reach, slices[0], slices[2])
    return dough_force(apex, slices, dough, out, adjacent)
