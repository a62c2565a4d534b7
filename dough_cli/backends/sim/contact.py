"""The band-dough force balance for one press: where the band settles, and what yields.

The band is a membrane of tension T (N) across its width b. Where it presses on yielding dough at
pressure p its radius of curvature is R = T / (b p) (Laplace), so the dough under it is cut to an arc
of radius R with its apex at height a. Off the dough the band is straight: each span runs from its
fingertip at (+-ell/2, z_f) to the point of the (cut) dough it first meets, i.e. the one seen from the
fingertip at the steepest elevation. The band's length gives T = k_b (L - l0), its spans' angles the
force it puts on the dough, F_band(a) = T (sin theta_left + sin theta_right), rising with a. The dough
pushes back with F_dough(a) = sum_i q_i ds_i over the slices it overlaps, falling with a. Per slice i
with indentation e_i below the arc, contact chord c_i and height h_i:

    q_i = p_i c_i min(1, e_i / e_y,i),   e_y,i = eps_y h_i            (elastic up to the yield strain)
    p_i = c_p sigma_f(rate_i) (1 + mu min(c_i, b) / (2 h_sq,i))        (friction hill)
    rate_i = (e_i - e_y,i)+ / (h_i dt)                                 (plastic strain rate)

A bracket of apex heights is evaluated in one vectorised pass; the root is interpolated, and refined
by Illinois secant steps (at most BALANCE_STEPS, 100) until the forces agree to BALANCE_TOL (1e-9)
of the band force. R uses the tension and mean pressure of the previous sub-step (it changes slowly)
and the solved contact hands on the next value.

Five rules are module constants, each read by both paths at every call: where the arc is centred
(ARC_CENTRE), which dough the band presses (WRAP), how a slice's chord is measured (CHORD), and, in
physics.py, how the cut meets the allowed height (TOP_CUT) and how the bottom flat is measured
(FLAT). The defaults, since issue 14, make the answer converge in the resolution; rules.py holds the
ones before (docs/simulator.md, "Discretisation").

`solve_contact` runs the compiled kernel (kernels.solve_press: the same arithmetic in scalar loops,
without the vectorised passes' temporaries) unless DOUGH_SIM_KERNEL=numpy or kernels.kernel_path
picks the numpy code below, which stays the reference the kernel is tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from . import band as band_geom
from . import kernels
from .band import BandSpans, arc_drop, membrane_radius

if TYPE_CHECKING:
    from .physics import DoughLog

N_CANDIDATES = 6  # apex heights tried at once to bracket the force balance
# The force balance after its bracket: secant steps (Illinois) until the gap is under BALANCE_TOL of
# the band force, at most BALANCE_STEPS of them. Solved to 1e-9 (since issue 14): the simulator up to
# then took one step at 2 %, and at fine sub-steps that tolerance, not the dough, decided whether a
# sub-step yields at all (docs/simulator.md, "Discretisation").
BALANCE_TOL = 1e-9
BALANCE_STEPS = 100
PLASTIC_MIN = 1e-7  # a slice yields where its plastic indentation exceeds this (m)
# Where the band's arc is centred across the log: "centroid", the lateral centroid of the slices it
# reaches (A ds weighted; the default since issue 14), or "crest", its single highest boundary point.
# On a top cut flat to microns the crest is ill-conditioned, and at fine sub-steps it decides the
# answer (docs/simulator.md, "Discretisation").
ARC_CENTRE = "centroid"
ARC_CENTRES = ("crest", "centroid")
# What the band presses: "profile", the dough above the band as it lies: its arc between the points
# where its two straight spans leave the dough, and those spans beyond them (the default since issue
# 14), or "section", the dough above its arc wherever that is (beyond the membrane radius the arc is a
# wall and flatter dough is met at its own curvature, so where R is under the section's half-width
# the whole width counts and the contact flips between sub-steps) (docs/simulator.md,
# "Discretisation").
WRAP = "profile"
WRAPS = ("section", "profile")
# How wide a slice's contact chord is: "interpolated", out to where the cut top crosses the arc along
# each boundary edge (the default since issue 14), or "vertices", the lateral extent of its boundary
# points above the arc, which steps by a whole angular step as the apex moves (docs/simulator.md).
CHORD = "interpolated"
CHORDS = ("vertices", "interpolated")
MIN_SQUEEZE = 0.02  # the friction hill's layer thickness never counts below this share of h
RADIUS_CAP = 10.0  # the membrane radius never exceeds this many ball radii (a taut band is flat)
# The guards here and in band.py are read at each call, by both paths: a study may setattr them.
_FRACTIONS = np.linspace(0.0, 1.0, N_CANDIDATES)  # the candidates, as shares of [lo, z_top]


@dataclass
class Contact:
    """The solved press on the m slices the band reaches (rows of the `idx` slice).

    force: vertical band force (N). apex: height of the band's arc apex above the table (m).
    band_theta: mean angle of the straight spans (rad). tension: T (N).
    next_radius: the membrane radius for the next sub-step (m). plastic: rows that yield, shape (p,).
    allow_top: (m, K) height each boundary point may keep (rest frame, m). cut_bottom: (m,) the flat
    cut from the bottom (m). chord, thickness, pressure, indent: (m,) contact chord (m), squeezed layer
    (m), contact pressure (Pa), total indentation (m). length: axial length of the contact patch (m).
    settled: the membrane radius changed by under 1 % (the arc has converged). Filled in after the
    cut: axial_share (mean over the yielding slices), near_height and near_flat (height and widest
    bottom flat of the slices right under the band, m).
    """

    force: float
    apex: float
    band_theta: float
    tension: float
    next_radius: float
    plastic: np.ndarray
    allow_top: np.ndarray
    cut_bottom: np.ndarray
    chord: np.ndarray
    thickness: np.ndarray
    pressure: np.ndarray
    indent: np.ndarray
    length: float
    axial_share: float = field(default=0.0)
    near_height: float = field(default=0.0)
    near_flat: float = field(default=0.0)
    settled: bool = field(default=False)


class _Resistance:
    """The dough's push-back F_dough(a) of one press, for any vector of apex heights a.

    The arc at apex a cuts the boundary points whose top = z + arc lies above a, by top - a. Since
    x - a is monotone in x and x - a > 0 exactly when x > a, the indentation is max(top) - a and the
    cut points are those with top > a: the same numbers as subtracting first, with two fewer passes
    over every point. The boundary is held transposed, (K, m), because numpy reduces over a short
    last axis several times slower than over the first; max and min are exact, so the layout changes
    no number either."""

    def __init__(self, log: DoughLog, arc, tt, zz, edge, height, e_y, ds, dt, adjacent) -> None:
        mat, band = log.dough.material, log.band
        # adjacent: (K,) whether column k and the next (cyclically) are neighbouring angles; None
        # keeps the chord at the vertices (CHORD "vertices").
        self._adjacent = adjacent
        self._zz, self._zz_t = zz, None  # zz.T, (K, m), made on first need (WRAP "profile")
        top = zz + arc
        self._top_max = top.max(axis=1)
        self._top = np.ascontiguousarray(top.T)  # (K, m)
        self._t = np.ascontiguousarray(tt.T)[:, None, :]
        self._edge, self._e_y, self._ds = edge, e_y, ds
        self._height_dt = height * dt
        self._floor = MIN_SQUEEZE * height
        self._log, self._contact_factor = log, mat.contact_factor
        self._mu = 0.5 * (mat.table_friction + band.friction)
        self._band_width = band.width

    def __call__(self, apex: np.ndarray, spans=None):
        """Resistance (N) per candidate apex, shape (c,), and per-slice details, shapes (c, m).
        spans: the band's BandState for the candidates (WRAP "profile": beyond its departure
        points the band is its straight spans); None: the dough above the arc everywhere."""
        if spans is not None:
            return self._profile(apex, spans)
        inside = self._top[:, None, :] > apex[None, :, None]  # (K, c, m)
        e = np.maximum(self._top_max[None, :] - apex[:, None], 0.0)
        return self._loads(apex, e, inside, self._top[:, None, :])

    def _profile(self, apex: np.ndarray, spans):
        """WRAP "profile": the cut top of each point against the band's own profile, the arc between
        the spans' departure points and the straight spans beyond: top - apex = zz - band(t)."""
        if self._zz_t is None:
            self._zz_t = np.ascontiguousarray(self._zz.T)[:, None, :]  # (K, 1, m)
        t, zz = self._t, self._zz_t  # (K, 1, m)
        c = (slice(None), None)  # a candidate's values against (K, c, m)
        span_l, span_r = spans.spans_at(t, c)
        top = self._top[:, None, :]
        top = np.where(t > spans.t_right[c], zz + (apex[c] - span_r), top)
        top = np.where(t < spans.t_left[c], zz + (apex[c] - span_l), top)
        e = np.maximum(top.max(axis=0) - apex[:, None], 0.0)
        return self._loads(apex, e, top > apex[None, :, None], top)

    def _loads(self, apex, e, inside, top):
        """The rest of __call__ from the indentation e (c, m), the points under the band inside
        (K, c, m) and the cut-top heights top ((K, 1, m) or (K, c, m))."""
        t_hi = np.where(inside, self._t, -np.inf).max(axis=0)
        t_lo = np.where(inside, self._t, np.inf).min(axis=0)
        if self._adjacent is not None:
            t_hi, t_lo = self._crossings(apex, inside, t_hi, t_lo, top)
        chord = np.where(e > 0.0, t_hi - t_lo, 0.0)
        rate = np.maximum(e - self._e_y, 0.0) / self._height_dt
        pressure = self._contact_factor * self._log.flow_stress(rate)
        squeezed = np.maximum(apex[:, None] - self._edge[None], self._floor[None])
        pressure = pressure * (1.0 + self._mu * np.minimum(chord, self._band_width) / (2.0 * squeezed))
        q = pressure * chord * np.minimum(1.0, e / self._e_y)
        return q @ self._ds, e, chord, squeezed, pressure

    def _crossings(self, apex, inside, t_hi, t_lo, top):
        """CHORD "interpolated": t_hi, t_lo (c, m) widened to where the cut top crosses the apex
        height along each edge between a point under the band and its neighbour that is not (linear
        along the edge)."""
        t = self._t  # (K, 1, m); top: (K, 1, m) or (K, c, m)
        top_next, t_next = np.roll(top, -1, axis=0), np.roll(t, -1, axis=0)
        inside_next = np.roll(inside, -1, axis=0)
        ends = self._adjacent[:, None, None] & (inside != inside_next)  # (K, c, m)
        top_in, top_out = np.where(inside, top, top_next), np.where(inside, top_next, top)
        t_in, t_out = np.where(inside, t, t_next), np.where(inside, t_next, t)
        with np.errstate(invalid="ignore", divide="ignore"):
            share = (top_in - apex[None, :, None]) / (top_in - top_out)
        cross = t_in + share * (t_out - t_in)
        t_hi = np.maximum(t_hi, np.where(ends, cross, -np.inf).max(axis=0))
        t_lo = np.minimum(t_lo, np.where(ends, cross, np.inf).min(axis=0))
        return t_hi, t_lo


def solve_contact(
    log: DoughLog,
    idx: slice,
    rel: np.ndarray,
    t: np.ndarray,
    z: np.ndarray,
    z_f: float,
    ell: float,
    dt: float,
) -> Contact | None:
    """Force balance of the band centred at axial offsets `rel` (m, shape (m,)) from slices `idx`,
    whose lab boundary is t, z (shape (m, K), m); fingertips at z_f (m), band length ell (m), for a
    sub-step of dt (s). None where the band cannot touch the dough. The compiled kernel or the numpy
    reference, as kernels.compiled_enabled() says: the same Contact to round-off either way."""
    if WRAP not in WRAPS:
        raise ValueError(f"contact.WRAP = {WRAP!r} is not one of {WRAPS}")
    if CHORD not in CHORDS:
        raise ValueError(f"contact.CHORD = {CHORD!r} is not one of {CHORDS}")
    cap = RADIUS_CAP * log.dough.ball_radius_m
    radius = min(log.band_radius, cap)  # the arc's radius this sub-step: the last one's R (m)
    solve = _solve_compiled if kernels.compiled_enabled() else _solve_numpy
    return solve(log, idx, rel, t, z, z_f, ell, dt, radius, cap, arc_centre(log, idx))


def arc_centre(log: DoughLog, idx: slice) -> float:
    """The lateral position (m, lab t) the arc is centred on, as ARC_CENTRE says: NaN for the crest
    (each path finds the highest point itself), else the centroid of slices `idx`: per slice
    sum_k r^3 cos(psi) dphi / 3 over its area, weighted by A ds."""
    if ARC_CENTRE == "crest":
        return math.nan
    if ARC_CENTRE != "centroid":
        raise ValueError(f"contact.ARC_CENTRE = {ARC_CENTRE!r} is not one of {ARC_CENTRES}")
    cs, _ = log._trig()
    r = log.r[idx]
    area = log.area()[idx]
    t_c = (r * r * r) @ cs * (log.dphi / 3.0) / area
    weight = area * log.ds[idx]
    return float(np.dot(weight, t_c) / weight.sum())


def _adjacent(cols: np.ndarray, n_angles: int) -> np.ndarray | None:
    """Whether each of the band's columns and the next one (cyclically) are neighbouring angles,
    shape (len(cols),); None unless CHORD is "interpolated"."""
    if CHORD == "vertices":
        return None
    return (np.roll(cols, -1) - cols) % n_angles == 1


def _radius_update(
    tension: float, width: float, mean_p: float, radius: float, cap: float
) -> tuple[float, bool]:
    """The membrane radius for the next sub-step (m), and whether the arc has settled (the radius
    changed by under 1 %): the one rule both paths hand on."""
    next_radius = membrane_radius(tension, width, mean_p, cap) or radius
    return next_radius, abs(next_radius - radius) <= 0.01 * radius


def _solve_compiled(
    log: DoughLog, idx: slice, rel: np.ndarray, t: np.ndarray, z: np.ndarray,
    z_f: float, ell: float, dt: float, radius: float, cap: float, centre: float,
) -> Contact | None:  # fmt: skip
    """solve_contact through kernels.solve_press (arguments as there, plus this sub-step's arc radius,
    the cap on the next one, m, and the arc's centre, `arc_centre`)."""
    band, mat = log.band, log.dough.material
    mu = 0.5 * (mat.table_friction + band.friction)
    sigma_f = log.sigma_y * log.flow_scale  # what DoughLog.flow_stress scales
    f64 = kernels.f64
    found, force, apex, theta, tension, mean_p, length, e, chord, squeezed, pressure, cut, allow, plastic = (
        kernels.solve_press(
            f64(t), f64(z), f64(rel), f64(log.ds[idx]), float(z_f), float(ell), float(dt), float(radius),
            _FRACTIONS,
            (band.width, band.edge_radius, band.stiffness_n_per_m, band.rest_length,
             band_geom.MIN_SPAN, band_geom.WALL_SLOPE),
            (mat.yield_strain, mat.contact_factor, sigma_f, mat.static_fraction, mat.rate_ref,
             mat.flow_index, mu, band.width, MIN_SQUEEZE),
            (BALANCE_TOL, BALANCE_STEPS), PLASTIC_MIN, centre, WRAPS.index(WRAP), CHORD == "interpolated",
        )
    )  # fmt: skip
    if not found:
        return None
    next_radius, settled = _radius_update(tension, band.width, mean_p, radius, cap)
    return Contact(
        force=force,
        apex=apex,
        band_theta=theta,
        tension=tension,
        next_radius=next_radius,
        plastic=plastic,
        allow_top=allow,
        cut_bottom=cut,
        chord=chord,
        thickness=squeezed,
        pressure=pressure,
        indent=e,
        length=length,
        settled=settled,
    )


def _solve_numpy(
    log: DoughLog, idx: slice, rel: np.ndarray, t: np.ndarray, z: np.ndarray,
    z_f: float, ell: float, dt: float, radius: float, cap: float, centre: float,
) -> Contact | None:  # fmt: skip
    """solve_contact in vectorised numpy (arguments as _solve_compiled's): the reference path."""
    band, mat = log.band, log.dough.material
    edge = np.maximum(np.abs(rel) - band.width / 2, 0.0) ** 2 / (2 * band.edge_radius)
    height = z.max(axis=1)
    lo = max(z_f, 0.0)
    # Only boundary points above the fingertips can meet the band (the band never dips below them).
    cols = np.nonzero((z - edge[:, None] > lo).any(axis=0))[0]
    if cols.size == 0:
        return None
    zz = z[:, cols] - edge[:, None]  # the band's edges curl away from the dough along the axis
    top, k_top = divmod(int(np.argmax(zz)), zz.shape[1])
    z_top = float(zz[top, k_top])
    tt = t[:, cols] - (t[top, cols[k_top]] if math.isnan(centre) else centre)
    e_y = mat.yield_strain * height
    ds = log.ds[idx]
    # Where the dough is flatter than the membrane arc, the band lies on it at the dough's own
    # curvature (its pressure T / (b r) is below yield there): it cannot carve the flanks.
    arc = np.minimum(arc_drop(tt, radius), zz.max(axis=1, keepdims=True) - zz)

    spans = BandSpans(arc, tt, zz, z_f, ell, band.stiffness_n_per_m, band.rest_length)
    resistance = _Resistance(log, arc, tt, zz, edge, height, e_y, ds, dt, _adjacent(cols, z.shape[1]))

    def balance(apex: np.ndarray):
        state = spans(apex)
        loads = resistance(apex, spans=state if WRAP == "profile" else None)
        return state.force - loads[0], state, loads

    apexes = lo + (z_top - lo) * np.linspace(0.0, 1.0, N_CANDIDATES)
    g_all = balance(apexes)[0]
    j = int(np.argmax(g_all > 0.0))  # the gap rises with the apex height
    if g_all[j] <= 0.0:
        return None
    apex = float(apexes[0])
    if j > 0:
        a0, a1, g0, g1 = apexes[j - 1], apexes[j], g_all[j - 1], g_all[j]
        apex = float(a0 - g0 * (a1 - a0) / (g1 - g0))
    g, state, loads = balance(np.array([apex]))
    gap, side, steps = float(g[0]), 0, 0
    while j > 0 and steps < BALANCE_STEPS and abs(gap) > BALANCE_TOL * max(float(state.force[0]), 1e-3):
        # A secant step against the bracket end of opposite sign; Illinois halves the other end's gap
        # when one end is replaced twice running (the kernel's loop, step for step).
        steps += 1
        if gap < 0:
            a0, g0 = apex, gap
            if side == -1:
                g1 *= 0.5
            side, other_a, other_g = -1, a1, g1
        else:
            a1, g1 = apex, gap
            if side == 1:
                g0 *= 0.5
            side, other_a, other_g = 1, a0, g0
        if other_g == gap:
            break
        apex = float(np.clip(apex - gap * (other_a - apex) / (other_g - gap), a0, a1))
        g, state, loads = balance(np.array([apex]))
        gap = float(g[0])
    _, e, chord, squeezed, pressure = (x[0] for x in loads)
    e_p = np.maximum(e - e_y, 0.0)
    area = np.dot(chord, ds)
    mean_p = float(np.dot(pressure * chord, ds) / area) if area > 0 else 0.0
    tension = float(state.tension[0])
    next_radius, settled = _radius_update(tension, band.width, mean_p, radius, cap)
    allow = np.full(z.shape, np.inf)
    allow[:, cols] = (apex - arc + edge[:, None]) + (e_y + e_p / 2.0)[:, None]
    if WRAP == "profile":  # beyond the spans' departure points the band is the straight spans
        keep = (edge + e_y + e_p / 2.0)[:, None]
        span_l, span_r = state.spans_at(tt, 0)
        allow[:, cols] = np.where(tt > state.t_right[0], span_r + keep, allow[:, cols])
        allow[:, cols] = np.where(tt < state.t_left[0], span_l + keep, allow[:, cols])
    return Contact(
        force=float(state.force[0]),
        apex=apex,
        band_theta=float(state.theta[0]),
        tension=tension,
        next_radius=next_radius,
        plastic=np.nonzero(e_p > PLASTIC_MIN)[0],
        allow_top=allow,
        cut_bottom=e_p / 2.0,
        chord=chord,
        thickness=squeezed,
        pressure=pressure,
        indent=e,
        length=max(float(ds[chord > 0].sum()), 1e-4),
        settled=settled,
    )
