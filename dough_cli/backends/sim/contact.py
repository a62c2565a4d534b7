"""The band-dough force balance for one press: where the band settles, and what yields.

The band is a membrane of tension T (N) across its width b. Where it presses on yielding dough at
pressure p its radius of curvature is R = T / (b p) (Laplace), so the dough under it is cut to an arc
of radius R with its apex at height a. Off the dough the band is straight: each span runs from its
fingertip at (+-ell/2, z_f) to the point of the (cut) dough it first meets, i.e. the one seen from the
fingertip at the steepest elevation (band.py). The band's length gives T = k_b (L - l0), its spans'
angles the force it puts on the dough, F_band(a) = T (sin theta_left + sin theta_right), rising with
a. The dough pushes back with F_dough(a) (resistance.py), falling with a.

A bracket of apex heights between the fingertips and the top ends at the lowest with a positive
gap; the root is interpolated, and refined by Illinois secant steps (at most `balance_steps`) until
the forces agree to `balance_tol` of the band force (SimNumerics). R uses the tension and mean
pressure of the previous sub-step (it changes slowly) and the solved contact hands on the next
value. The arc is centred on the lateral centroid of the slices the band reaches
(DoughLog.arc_centre): on a top cut flat to microns the highest point is ill-conditioned.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...compiled import from_kernel, jit
from ...config import BandConfig, MaterialConfig, SimNumerics
from . import band as band_module
from . import resistance as resistance_module
from .band import arc_drop, band_among, band_force, span_runs, steep_points
from .resistance import resistance, row_max

N_CANDIDATES = 6  # apex heights of the bracket, evenly from the fingertips to the top
_FRACTIONS = np.linspace(0.0, 1.0, N_CANDIDATES)  # the candidates, as shares of [lo, z_top]


def _row(k: int) -> property:
    """Row k of a Contact's `rows` as an (m,) array of its own, made when read."""
    return property(lambda self: from_kernel(self.rows[k]))


@dataclass
class Contact:
    """The solved press on the m slices the band reaches (rows of the `idx` slice).

    force: vertical band force (N). apex: height of the band's arc apex above the table (m).
    band_theta: mean angle of the straight spans (rad). tension: T (N).
    next_radius: the membrane radius for the next sub-step (m). length: axial length of the contact
    patch (m). settled: the membrane radius changed by under 1 % (the arc has converged). Filled in
    after the cut: axial_share (mean over the yielding slices), near_height and near_flat (height and
    widest bottom flat of the slices right under the band, m).
    plastic: rows that yield, shape (p,). allow_top: (m, K) height each boundary point may keep
    (rest frame, m). The rows of `rows`, read when asked for (a roll's sub-steps do not):
    indent, chord, thickness, pressure: (m,) total indentation (m), contact chord (m), squeezed layer
    (m), contact pressure (Pa); cut_bottom: (m,) the flat cut from the bottom (m).
    """

    force: float
    apex: float
    band_theta: float
    tension: float
    next_radius: float
    length: float
    rows: np.ndarray = field(repr=False)  # (5, m): indent, chord, thickness, pressure, cut_bottom
    allow_top: np.ndarray = field(repr=False)
    plastic: np.ndarray = field(repr=False)
    axial_share: float = 0.0
    near_height: float = 0.0
    near_flat: float = 0.0
    settled: bool = False

    @classmethod
    def of_balance(cls, balance: tuple, next_radius: float, settled: bool) -> Contact:
        """The contact of `solve_press`'s answer (found) as press_log packs it, handing on
        `next_radius` (m)."""
        (_, force, apex, theta, tension, _, length), rows, allow, plastic = balance
        return cls(
            force, apex, theta, tension, next_radius, length, rows, from_kernel(allow), from_kernel(plastic),
            settled=settled,
        )  # fmt: skip

    indent = _row(0)
    chord = _row(1)
    thickness = _row(2)
    pressure = _row(3)
    cut_bottom = _row(4)


def solver_args(band: BandConfig, material: MaterialConfig, sigma_f: float, numerics: SimNumerics) -> tuple:
    """solve_press's (fractions, band, dough, balance, plastic_min) for this band, dough and flow
    stress scale sigma_f (Pa)."""
    mu = 0.5 * (material.table_friction + band.friction)
    return (
        _FRACTIONS,
        (band.width, band.edge_radius, band.stiffness_n_per_m, band.rest_length,
         float(numerics.min_span), float(numerics.wall_slope)),
        (material.yield_strain, material.contact_factor, float(sigma_f), material.static_fraction,
         material.rate_ref, material.flow_index, mu, band.width, float(numerics.min_squeeze)),
        (float(numerics.balance_tol), int(numerics.balance_steps)),
        float(numerics.plastic_min),
    )  # fmt: skip


@jit
def _missed(cols):
    """solve_press's answer where the band cannot touch the dough (the same types as a contact)."""
    empty = np.empty(0)
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, empty, empty, empty, empty, empty, np.empty((0, 0)), cols[:0]


@jit(depends=(band_module,))
def _band(apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half, steep, floor_a):
    """band.band_force at `apex`, from the points `steep` alone where apex >= floor_a (the apex
    steep_points was made for)."""
    if apex >= floor_a:
        return band_among(apex, spans, z_f, stiffness, rest_length, half, steep)
    return band_force(apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half)


@jit(depends=(band_module, resistance_module))
def solve_press(t, z, rel, ds, z_f, ell, dt, radius, fractions, band, dough, balance, plastic_min, centre):
    """The force balance of one press on the m slices whose lab boundary is t, z ((m, K), m), at
    axial offsets rel (m,) (m) from the band's centre, of thicknesses ds (m,) (m): fingertips at
    height z_f (m), ell (m) apart, for the sub-step dt (s), under an arc of `radius` (m, capped
    already) centred on the lateral t `centre` (m).

    fractions: (c,) the bracket's apex heights as shares of [lo, z_top]. band = (width, edge_radius,
    stiffness N/m, rest_length, min_span, wall_slope), dough = (yield_strain, contact_factor,
    sigma_f Pa, static_fraction, rate_ref 1/s, flow_index, mu, band width m, min_squeeze): mu is the
    mean of table and band friction; balance = (tolerance, steps) of the secant refinement;
    plastic_min: the least plastic indentation (m) that counts a slice as yielding.

    Returns (found, force N, apex m, theta rad, tension N, mean pressure Pa, patch length m, e, chord,
    squeezed, pressure, cut_bottom (all (m,)), allow_top (m, K), plastic rows (p,)); found is False
    (and the rest empty) where the band cannot touch the dough.
    """
    width, edge_radius, stiffness, rest_length, min_span, wall_slope = band
    yield_strain, min_squeeze = dough[0], dough[8]
    m, n_k = z.shape
    edge, height = np.empty(m), np.empty(m)
    for i in range(m):
        d = max(abs(rel[i]) - width / 2, 0.0)
        edge[i] = d * d / (2 * edge_radius)  # the band's edges curl away from the dough along the axis
        height[i] = row_max(z, i, z[i, 0])
    lo = max(z_f, 0.0)
    # Only boundary points above the fingertips can meet the band (the band never dips below them).
    # Row by row (contiguous, no branches: LLVM vectorises it) rather than a strided walk down
    # each column.
    above = np.zeros(n_k, np.bool_)
    for i in range(m):
        for k in range(n_k):
            above[k] = above[k] | (z[i, k] - edge[i] > lo)
    cols = np.empty(n_k, np.int64)
    nc = 0
    for k in range(n_k):
        if above[k]:
            cols[nc] = k
            nc += 1
    if nc == 0:
        return _missed(cols)
    cols = cols[:nc]
    adjacent = np.zeros(nc, np.bool_)
    for c in range(nc):
        adjacent[c] = (cols[(c + 1) % nc] - cols[c]) % n_k == 1
    zz, tt = np.empty((m, nc)), np.empty((m, nc))
    top_i, top_k = 0, 0
    for i in range(m):
        for c in range(nc):
            zz[i, c] = z[i, cols[c]] - edge[i]
            tt[i, c] = t[i, cols[c]]
            if zz[i, c] > zz[top_i, top_k]:
                top_i, top_k = i, c
    z_top = zz[top_i, top_k]
    e_y, floor, height_dt = yield_strain * height, min_squeeze * height, height * dt
    half = ell / 2.0
    arc, top, run_r, run_l = np.empty((m, nc)), np.empty((m, nc)), np.empty((m, nc)), np.empty((m, nc))
    # Per row: the highest cut top against the arc, the highest point and the extreme lateral offsets
    # (resistance.profile_top bounds a row's cut tops with them).
    reach = (np.empty(m), np.empty(m), np.empty(m), np.empty(m))
    for i in range(m):
        zz_max = row_max(zz, i, zz[i, 0])
        for c in range(nc):  # contiguous rows, no branches: LLVM vectorises this loop
            t_ic = tt[i, c] - centre
            tt[i, c] = t_ic
            # Where the dough is flatter than the arc, the band lies on it at the dough's own
            # curvature (its pressure T / (b r) is below yield there): it cannot carve the flanks.
            arc[i, c] = min(arc_drop(t_ic, radius, wall_slope), zz_max - zz[i, c])
            top[i, c] = zz[i, c] + arc[i, c]
            run_r[i, c], run_l[i, c] = span_runs(t_ic, half, min_span)
        top_max, t_hi, t_lo = top[i, 0], tt[i, 0], tt[i, 0]
        for c in range(1, nc):
            top_max, t_hi, t_lo = max(top_max, top[i, c]), max(t_hi, tt[i, c]), min(t_lo, tt[i, c])
        reach[0][i], reach[1][i], reach[2][i], reach[3][i] = top_max, zz_max, t_hi, t_lo
    n = m * nc
    spans = (zz.reshape(n), arc.reshape(n), tt.reshape(n), run_r.reshape(n), run_l.reshape(n))
    grad_r, grad_l = np.empty(n), np.empty(n)
    slices = (np.empty((m, nc)), tt, np.empty(m), edge, e_y, height_dt, floor, ds)
    e, chord, squeezed, pressure = out = (np.empty(m), np.empty(m), np.empty(m), np.empty(m))

    # Bracket the balance: the gap F_band - F_dough rises with the apex height, so the bracket ends
    # at the first candidate with a positive gap. The balance mostly lies high in the range, so the
    # walk to it starts at the last candidate but one, down while the gap is positive, else up: the
    # same candidate and the same floats as a walk from the bottom, in about half the evaluations.
    n_c = fractions.size
    j, a0, a1, g0, g1 = -1, 0.0, 0.0, 0.0, 0.0
    leave0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # the band's departure at a0
    c, step = max(n_c - 2, 0), 0  # step: -1 walking down, +1 walking up, 0 at the first candidate
    while 0 <= c < n_c:
        a = lo + (z_top - lo) * fractions[c]
        force, _, _, leave = band_force(a, spans, z_f, stiffness, rest_length, grad_r, grad_l, half)
        g = force - resistance(a, leave, top, zz, reach, slices, dough, out, adjacent)
        if g > 0.0:
            j, a1, g1 = c, a, g
        else:
            a0, g0, leave0 = a, g, leave
        if step == (1 if g > 0.0 else -1):  # the walk has crossed the balance
            break
        step = -1 if g > 0.0 else 1
        c += step
    if j < 0:
        return _missed(cols)
    apex = lo + (z_top - lo) * fractions[0]
    # Every apex from here on lies in [a0, a1] (a0 only rises): the band there is found among the
    # points that can be steepest above a0 (band.steep_points), the same floats in fewer divisions.
    floor_a, cand_r, cand_l = np.inf, np.empty(n, np.int64), np.empty(n, np.int64)
    n_r, n_l = 0, 0
    if j > 0:
        apex = a0 - g0 * (a1 - a0) / (g1 - g0)
        floor_a = a0
        n_r, n_l = steep_points(spans, z_f, leave0, cand_r, cand_l)
    steep = (cand_r, n_r, cand_l, n_l)
    force, tension, theta, leave = _band(
        apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half, steep, floor_a
    )
    g = force - resistance(apex, leave, top, zz, reach, slices, dough, out, adjacent)
    tol, max_steps = balance
    side = 0  # which bracket end the last step replaced: -1 the low one, +1 the high one
    steps = 0
    # The gap and band force at the last two apex heights evaluated (the gap is a pure function of
    # the apex): once the bracket has closed onto two neighbouring floats with a jump of the gap
    # between them, which no apex resolves, every further step lands on one of the two, and is
    # taken without evaluating it again. `at`: the apex the band and out arrays were last made for.
    seen_a, seen_g, seen_f, prev_a, prev_g, prev_f, at = apex, g, force, np.nan, 0.0, 0.0, apex
    while j > 0 and steps < max_steps and abs(g) > tol * max(force, 1e-3):
        # A secant step against the bracket end of opposite sign (regula falsi). Illinois: when the
        # same end is replaced twice running, the other end's gap is halved, so the bracket closes
        # from both sides instead of creeping in from one.
        steps += 1
        if g < 0:
            a0, g0 = apex, g
            if side == -1:
                g1 *= 0.5
            side, other_a, other_g = -1, a1, g1
        else:
            a1, g1 = apex, g
            if side == 1:
                g0 *= 0.5
            side, other_a, other_g = 1, a0, g0
        if other_g == g:
            break
        apex = min(max(apex - g * (other_a - apex) / (other_g - g), a0), a1)
        if apex == seen_a:
            g, force = seen_g, seen_f
        elif apex == prev_a:
            g, force = prev_g, prev_f
        else:
            force, tension, theta, leave = _band(
                apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half, steep, floor_a
            )
            g = force - resistance(apex, leave, top, zz, reach, slices, dough, out, adjacent)
            prev_a, prev_g, prev_f, seen_a, seen_g, seen_f, at = seen_a, seen_g, seen_f, apex, g, force, apex
    if apex != at:  # the last step was taken from memory: the band and out arrays of its apex
        force, tension, theta, leave = _band(
            apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half, steep, floor_a
        )
        resistance(apex, leave, top, zz, reach, slices, dough, out, adjacent)

    # What each boundary point may keep: the band's profile (its arc, and beyond the spans'
    # departure points the straight spans) lifted by the springback and half the plastic
    # indentation (the other half is cut from the bottom).
    cut_bottom, allow = np.empty(m), np.full((m, n_k), np.inf)
    area, loaded, length, n_plastic = 0.0, 0.0, 0.0, 0
    plastic = np.empty(m, np.int64)
    t_l, t_r, z_l, z_r, s_l, s_r = leave
    for i in range(m):
        e_p = max(e[i] - e_y[i], 0.0)
        cut_bottom[i] = e_p / 2.0
        area += chord[i] * ds[i]
        loaded += pressure[i] * chord[i] * ds[i]
        if chord[i] > 0:
            length += ds[i]
        if e_p > plastic_min:
            plastic[n_plastic] = i
            n_plastic += 1
        for c in range(nc):
            t_ic = tt[i, c]
            if t_ic > t_r:
                allow[i, cols[c]] = (z_r - s_r * (t_ic - t_r)) + ((edge[i] + e_y[i]) + e_p / 2.0)
            elif t_ic < t_l:
                allow[i, cols[c]] = (z_l - s_l * (t_l - t_ic)) + ((edge[i] + e_y[i]) + e_p / 2.0)
            else:
                allow[i, cols[c]] = (apex - arc[i, c] + edge[i]) + (e_y[i] + e_p / 2.0)
    mean_p = loaded / area if area > 0 else 0.0
    return (
        True, force, apex, theta, tension, mean_p, max(length, 1e-4),
        e, chord, squeezed, pressure, cut_bottom, allow, plastic[:n_plastic],
    )  # fmt: skip
