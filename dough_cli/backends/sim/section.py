"""A slice's cross-section: its boundary in the lab frame, its flat on the table, and the cut; and
what is made of the sections together: the log's upper surface on the world grid, equal slices again.

A section is a star-shaped polygon: radii r_k on K polar angles, turned by the log's roll angle
(lab angle psi), resting on the table. Its area is 1/2 sum_k r_k^2 dphi (sums.areas).

The cut brings each boundary point down to the height the band allows it (contact.py) along its
ray, onto the allowed curve L(t) itself: one Newton step with L's slope from the neighbouring
points, never further than the horizontal line through its own L. (Moving it to that line instead
cuts a point near the horizontal by microns / sin(psi), millimetres, where the flank is lowered by
microns.) The cut area, less the share `alpha` that goes along the axis, is given back to the free
boundary, and the slice's thickness grows so that A ds stays what it was: the volume is conserved to
round-off.
"""

from __future__ import annotations

import math

import numpy as np

from ...compiled import jit
from . import sums
from .sums import pairwise_sum, sum_sq


@jit
def lab(r, cs, sn):
    """Boundary points t = r cos psi, z = r sin psi, each slice lifted so that its lowest point is on
    the table. r: (m, K) radii (m); cs, sn: (K,) cos and sin of the lab angles psi. Returns t, z,
    each (m, K) (m)."""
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


@jit
def _centre_height(ri, sn):
    """The height (m) of a slice's centre when it rests on the table: minus its lowest r sin psi.
    ri: (K,) radii (m); sn: (K,) sin of the lab angles psi."""
    low = np.inf
    for k in range(ri.size):
        low = min(low, ri[k] * sn[k])
    return -low


@jit
def centre_heights(r, sn):
    """Each slice's `_centre_height`, shape (m,) (m); r: (m, K) radii (m)."""
    out = np.empty(r.shape[0])
    for i in range(r.shape[0]):
        out[i] = _centre_height(r[i], sn)
    return out


@jit
def _flat(t_row, z_row, flat_tol):
    """One slice's bottom flat (m): out to where its boundary's edges cross the height flat_tol (m),
    so that it does not step by a vertex spacing as the section turns (the flat decides whether a
    deep-pressed ball rolls or drags). t_row, z_row: (K,) (m)."""
    n_k = z_row.size
    hi, lo = -np.inf, np.inf
    for k in range(n_k):
        if z_row[k] < flat_tol:
            hi, lo = max(hi, t_row[k]), min(lo, t_row[k])
    if hi >= lo:
        for k in range(n_k):
            nxt = k + 1 if k + 1 < n_k else 0  # not %: an integer division per point
            if (z_row[k] < flat_tol) != (z_row[nxt] < flat_tol):
                share = (flat_tol - z_row[k]) / (z_row[nxt] - z_row[k])
                crossing = t_row[k] + share * (t_row[nxt] - t_row[k])
                hi, lo = max(hi, crossing), min(lo, crossing)
    return max(hi - lo, 0.0)


@jit
def flat_widths(t, z, flat_tol):
    """Each slice's flat on the table, shape (m,) (m); t, z: (m, K) lab boundary (m)."""
    out = np.empty(t.shape[0])
    for i in range(t.shape[0]):
        out[i] = _flat(t[i], z[i], flat_tol)
    return out


@jit
def upper_profiles(t, z, res, upsample, t_max):
    """Each slice's upper surface on the lateral grid of bins res (m) wide from -t_max to t_max: the
    highest point of its boundary in each bin, 0 where none falls, shape (m, nb) (m). t, z: (m, K)
    the lab boundary (m). Each edge of the boundary polygon is sampled at least every res / 2 (and
    `upsample` times), so that no bin under a long edge stays empty."""
    m, n_k = t.shape
    nb = int(2 * t_max / res) + 1
    prof = np.zeros((m, nb))
    # Most edges are shorter than res / 2 and get the fewest samples: their shares j / upsample, the
    # same divisions, once instead of at every sample.
    fewest = np.empty(upsample)
    for j in range(upsample):
        fewest[j] = j / upsample
    for i in range(m):
        for k in range(n_k):
            nxt = k + 1 if k + 1 < n_k else 0  # not %: an integer division per point
            d_t, d_z = t[i, nxt] - t[i, k], z[i, nxt] - z[i, k]
            count = max(int(np.ceil(abs(d_t) / (0.5 * res))), upsample)
            for j in range(count):
                frac = fewest[j] if count == upsample else j / count
                t2, z2 = t[i, k] + d_t * frac, z[i, k] + d_z * frac
                b = min(max(int((t2 + t_max) / res), 0), nb - 1)
                if z2 > prof[i, b]:  # a bin keeps its highest point (lab heights are finite, >= +0.0)
                    prof[i, b] = z2
    return prof


@jit
def to_local(dx, dy, ca, sa):
    """A point's offset (dx, dy) (m, world) from the log's centre -> its (s along, t across) the log
    of yaw cos ca, sin sa."""
    return dx * ca + dy * sa, -dx * sa + dy * ca


@jit
def grid_local(origin, shape, res, centre, yaw):
    """(s, t) (m, local) of the cell centres of the world grid whose cell [0, 0] is at origin = (x0,
    y0) (m), `shape` = (ny, nx) cells res (m) apart, for the log centred at centre = (x, y) (m) with
    yaw = (cos, sin); each (ny, nx)."""
    ny, nx = shape
    s, t = np.empty((ny, nx)), np.empty((ny, nx))
    for j in range(ny):
        dy = (origin[1] + j * res) - centre[1]
        for i in range(nx):
            s[j, i], t[j, i] = to_local((origin[0] + i * res) - centre[0], dy, yaw[0], yaw[1])
    return s, t


@jit
def surface_grid(prof, edges, t_max, res, s_loc, t_loc):
    """The upper surface sampled onto a world grid whose cells lie at s_loc, t_loc ((ny, nx) m,
    local: `grid_local`'s), in m above the table, 0 off the log: each cell takes the profile bin
    (prof (n, nb), bins res wide from -t_max) of the slice between edges (n + 1,) (m, ascending)
    that holds its s, the first edge at or above s closing it, as np.searchsorted's left side finds
    it."""
    ny, nx = s_loc.shape
    n, nb = edges.size - 1, prof.shape[1]
    z = np.empty((ny, nx))
    above = 0  # the first edge at or above s: a grid row's s moves monotonically, so this walks
    for j in range(ny):
        for i in range(nx):
            s = s_loc[j, i]
            while above > 0 and edges[above - 1] >= s:
                above -= 1
            while above <= n and edges[above] < s:
                above += 1
            k, b = above - 1, math.floor((t_loc[j, i] + t_max) / res)
            z[j, i] = prof[k, int(b)] if 0 <= k < n and 0.0 <= b < nb else 0.0
    return z


@jit
def reslice(r, ds, edges, even, new_ds):
    """The radii (n, K) (m) of the slices new_ds (n,) (m) thick between the ascending axial
    positions `even` (n + 1,) (m, from the log's end) that keep the integral of r^2 along the axis
    at each angle. That integral over the slices r (n, K), ds (n,) with edges (n + 1,) (m, from 0)
    runs on in turn, as np.cumsum adds it, and is taken linearly within the slice each position
    falls in (the last edge at or before it, as np.searchsorted's right side finds it); a slice's
    r^2 is its difference over its thickness, 0 where rounding leaves that below zero."""
    n, n_k = r.shape
    cum = np.empty((n + 1, n_k))
    cum[0] = 0.0  # 0 + x is x: the first running sum is the first term, as in np.cumsum
    for i in range(n):
        for k in range(n_k):
            cum[i + 1, k] = cum[i, k] + r[i, k] * r[i, k] * ds[i]
    at = np.empty((n + 1, n_k))
    after = 0  # the first edge after the position: the positions ascend, so this walks
    for e in range(n + 1):
        while after > 0 and edges[after - 1] > even[e]:
            after -= 1
        while after <= n and edges[after] <= even[e]:
            after += 1
        j = min(max(after - 1, 0), n - 1)
        frac = (even[e] - edges[j]) / ds[j]
        for k in range(n_k):
            at[e, k] = cum[j, k] + frac * (cum[j + 1, k] - cum[j, k])
    out = np.empty((n, n_k))
    for e in range(n):
        for k in range(n_k):
            step = at[e + 1, k] - at[e, k]
            out[e, k] = math.sqrt((step if step > 0.0 else 0.0) / new_ds[e])
    return out


@jit
def near(r, i0, rel, half_width, cs, sn, flat_tol):
    """The height (m) and widest bottom flat (m) of the slices right under the band, |rel| <=
    half_width (the nearest slice where none is). r: (n, K) radii (m); rel: (m,) axial offsets (m)
    of rows i0 .. i0 + m - 1 from the band centre; cs, sn: (K,) as for `lab`."""
    rows = np.empty(rel.size, np.int64)
    n_rows, nearest = 0, 0
    for j in range(rel.size):
        if abs(rel[j]) <= half_width:
            rows[n_rows] = i0 + j
            n_rows += 1
        if abs(rel[j]) < abs(rel[nearest]):  # ties to the first
            nearest = j
    if n_rows == 0:
        rows[0], n_rows = i0 + nearest, 1
    t, z = lab(r[rows[:n_rows]], cs, sn)
    height, flat = -np.inf, -np.inf
    for j in range(n_rows):
        for k in range(z.shape[1]):
            height = max(height, z[j, k])
        flat = max(flat, _flat(t[j], z[j], flat_tol))
    return height, flat


@jit
def _surface_reach(ri, zc, plane, allow_row, cs, sn, k):
    """How far ray k of one slice may reach (m) so that its point lands on the allowed curve L(t):
    dr = (z - L) / (sin psi - L' cos psi), L' the central difference of the neighbours' allowed
    heights over their t; `plane` (the reach to the horizontal line through its own L, m) where that
    step is undefined (a neighbour uncut: L = inf) and as its bound. ri, allow_row: (K,) (m); zc:
    the centre's height (m). Only where sn[k] > 1e-6."""
    n_k = cs.size
    # The neighbours round the polygon by comparison, not %: an integer division per point.
    nxt, prv = (k + 1 if k + 1 < n_k else 0), (k - 1 if k > 0 else n_k - 1)
    excess = (zc + ri[k] * sn[k]) - allow_row[k]
    d_t = ri[nxt] * cs[nxt] - ri[prv] * cs[prv]
    # Without a branch per neighbour (four times faster compiled); the floats keep an uncut
    # neighbour's inf - inf a quiet nan where the JIT is off, as it is compiled.
    d_l = float(allow_row[nxt]) - float(allow_row[prv])
    den = sn[k] * d_t - cs[k] * d_l
    if not excess > 0.0 or den == 0.0 or not math.isfinite(d_l):
        return plane
    step = excess * d_t / den
    if not (math.isfinite(step) and step >= 0.0):
        return plane
    return ri[k] - min(step, ri[k] - plane)


@jit(depends=(sums,))
def cut(r, ds, area, rows, allow_top, cut_bottom, alpha, cs, sn, lateral, dphi, guards):
    """Cut rows `rows` (p,) of r (n, K) (m), ds (n,) (m) and area (n,) (m^2), in place.

    allow_top: (p, K) the height each boundary point may keep (m, rest frame; inf: uncut);
    cut_bottom: (p,) the flat cut from the bottom (m); alpha: (p,) axial share of each cut; cs, sn:
    (K,) cos and sin of the lab angles; lateral: (K,) the weight |cos psi|^p with which the free
    boundary takes up the rest of the cut area; dphi: the angular step (rad); guards =
    (max_cut_share, min_radius m): one call never removes more than that share of a section, and no
    radius is cut below min_radius."""
    max_cut_share, min_radius = guards
    n_k = cs.size
    rn, weight = np.empty(n_k), np.empty(n_k)
    for j in range(rows.size):
        i = rows[j]
        ri = r[i]
        a0 = area[i]
        zc = _centre_height(ri, sn)
        for k in range(n_k):
            reach = np.inf  # how far the cut lets the radius reach at this angle
            if sn[k] > 1e-6:
                reach = (allow_top[j, k] - zc) / sn[k]
                reach = _surface_reach(ri, zc, reach, allow_top[j], cs, sn, k)
            elif sn[k] < -1e-6:
                reach = (cut_bottom[j] - zc) / sn[k]
            rn[k] = min(ri[k], max(reach, min_radius))
        keep = math.sqrt(max((1.0 - max_cut_share) * a0 / max(0.5 * sum_sq(rn) * dphi, 1e-15), 1.0))
        for k in range(n_k):
            rn[k] = min(ri[k], rn[k] * keep)
            weight[k] = lateral[k] if rn[k] >= ri[k] else 0.0  # only the uncut boundary grows
        d_area = a0 - 0.5 * sum_sq(rn) * dphi
        total = max(pairwise_sum(weight, 0, n_k), 1e-12)
        grow = 2.0 * ((1.0 - alpha[j]) * d_area)
        for k in range(n_k):
            ri[k] = math.sqrt(rn[k] * rn[k] + grow * (weight[k] / total) / dphi)
        new = 0.5 * sum_sq(ri) * dphi
        ds[i] *= a0 / new
        area[i] = new
