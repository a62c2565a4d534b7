"""One press of the band on the log, compiled whole: the force balance on the slices the band
reaches (contact.solve_press), iterated on the membrane radius; the axial share of what yields
(flow.py); the cut (section.cut); and the height and flat right under the band after it.
`DoughLog.press` calls it once a press: a sub-step of a roll is one call into compiled code, with
no Python between its parts. The parts, and their equations, are documented where they are.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from . import band as band_module
from . import contact as contact_module
from . import flow, resistance, section, sums
from .band import next_radius
from .contact import solve_press
from .flow import end_stress, two_end_share
from .sums import pairwise_sum


@jit(depends=(contact_module, band_module, resistance, flow, section, sums))
def press_log(log, i0, rel, trig, press, arc, iterations, solver, share, cut_args, flat_tol):
    """Press the log whose shape is log = (r (n, K) m, ds (n,) m, area (n,) m^2, strip (n,) m, the
    table contact strips of this roll); the kernel cuts r, ds and area in place.

    i0: the first slice the band reaches; rel: (m,) the axial offsets (m) of slices i0 .. i0 + m - 1
    from the band's centre; trig = (cos psi, sin psi, |cos psi|^p), each (K,): the lab angles and the
    free boundary's weights (section.cut). press = (z_f, ell, dt) (m, m, s); arc = (radius, cap,
    centre): the membrane radius carried over (m), its cap (m) and the lateral t (m) the arc is
    centred on. The force balance is solved `iterations` (>= 1) times, each with the radius the
    previous one handed on. solver = (fractions, band, dough, balance, plastic_min):
    contact.solve_press's arguments of the same names. share = (table friction, weight N/m^3,
    sticking shear Pa, whether the dough sticks) for the axial share (flow.py), which takes the
    contact friction mu from `dough`. cut_args = (dphi rad, guards) for section.cut; flat_tol (m)
    for section.near.

    Returns (found, radius, settled, balance, axial_share, near_height, near_flat): found is False
    where the band does not touch the dough (nothing is cut; radius is what the iterations before
    handed on).
    radius: the membrane radius for the next sub-step (m); settled: whether it changed by under 1 %
    in the last iteration (the arc has converged); balance: solve_press's answer of the last
    iteration, packed (_packed); axial_share: the mean axial share of the yielding slices (0 where
    none yields); near_height, near_flat: height and widest bottom flat (m) of the slices right under
    the band.
    """
    r, ds, area, strip = log
    cs, sn, lateral = trig
    z_f, ell, dt = press
    radius, cap, centre = arc
    fractions, band, dough, balance, plastic_min = solver
    m = rel.size
    t, z = section.lab(r[i0 : i0 + m], cs, sn)
    for _ in range(iterations):
        arc_radius = min(radius, cap)
        res = solve_press(
            t, z, rel, ds[i0 : i0 + m], z_f, ell, dt, arc_radius, fractions, band, dough, balance,
            plastic_min, centre,
        )  # fmt: skip
        if not res[0]:
            return False, radius, False, _packed(res), 0.0, 0.0, 0.0
        radius = next_radius(res[4], band[0], res[5], cap, arc_radius)
    settled = abs(radius - arc_radius) <= 0.01 * arc_radius
    plastic = res[13]
    axial = 0.0
    if plastic.size:
        friction, weight, stick, sticks = share
        rows = plastic + i0
        back = end_stress(area, ds, strip, rows, friction, weight, stick, sticks)
        mu = dough[6]  # the contact friction, as the balance uses it
        alpha = two_end_share(res[6], res[8][plastic], res[9][plastic], res[10][plastic], back, mu)
        axial = pairwise_sum(alpha, 0, alpha.size) / alpha.size
        dphi, guards = cut_args
        allow, cut_bottom = res[12][plastic], res[11][plastic]
        section.cut(r, ds, area, rows, allow, cut_bottom, alpha, cs, sn, lateral, dphi, guards)
    height, flat = section.near(r, i0, rel, band[0] / 2.0, cs, sn, flat_tol)
    return True, radius, settled, _packed(res), axial, height, flat


@jit
def _packed(res):
    """solve_press's answer `res` as (its seven scalars, its five (m,) arrays e, chord, squeezed,
    pressure and cut_bottom as the rows of one (5, m) array, allow_top, plastic rows): numba boxes
    each array a kernel hands back to Python (about 0.5 us apiece), so one array for the five."""
    rows = np.empty((5, res[7].size))
    rows[0], rows[1], rows[2], rows[3], rows[4] = res[7], res[8], res[9], res[10], res[11]
    return res[:7], rows, res[12], res[13]


@jit
def reached(s, s_band, half_reach):
    """The slices a band at s_band reaches: [i0, i1), those whose centres s (m, ascending) lie within
    half_reach (m) of it (the bounds as np.searchsorted finds them), and their offsets s - s_band (m)."""
    i0 = np.searchsorted(s, s_band - half_reach)
    i1 = np.searchsorted(s, s_band + half_reach)
    return i0, i1, s[i0:i1] - s_band


@jit
def cubes(r, i0, i1):
    """r^3 of rows i0 .. i1 - 1 of r (n, K), multiplied as numpy multiplies r * r * r."""
    n_k = r.shape[1]
    out = np.empty((i1 - i0, n_k))
    for i in range(i1 - i0):
        for k in range(n_k):
            out[i, k] = r[i0 + i, k] * r[i0 + i, k] * r[i0 + i, k]
    return out


@jit(depends=(sums,))
def centroid_terms(moments, area, ds, i0, scale):
    """DoughLog.arc_centre's terms for rows i0 .. i0 + m - 1 of moments (m,): each slice's lateral
    centroid moments * scale / area (m), its weight area ds, and the weights' sum (as numpy sums)."""
    m = moments.size
    t_c, weight = np.empty(m), np.empty(m)
    for i in range(m):
        t_c[i] = moments[i] * scale / area[i0 + i]
        weight[i] = area[i0 + i] * ds[i0 + i]
    return t_c, weight, pairwise_sum(weight, 0, m)
