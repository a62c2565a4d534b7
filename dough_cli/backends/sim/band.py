"""The elastic band hand as a membrane: straight spans from the fingertips, an arc over the dough.

Cross-section of the band (lateral coordinate t, height z, metres): the fingertips hold the band at
(+-ell/2, z_f). Where the band presses on yielding dough at contact pressure p it is a membrane of
tension T (N over its width b), so its curvature radius there is R = T / (b p) (Laplace's law for a
membrane): the dough under it is cut to an arc of radius R. Off the dough the band carries no load and
is straight: each span runs from its fingertip to the point of the cut dough it first meets, the one
seen from the fingertip at the steepest elevation (the band is the taut string over the dough).

A taut band (large T) on soft dough therefore makes a wide, flat contact like a plate; a slack one
on stiff dough wraps it. That split, not a rule, decides whether a roll lengthens a log or squashes
it into a slab (docs/simulator.md). The force balance (contact.py) calls `band_force` for each apex
height it tries; the indenter (indenter.py) calls it through `band_over`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...compiled import f64, jit, keeps_interrupts


@jit
def arc_drop(t, radius, wall_slope):
    """Depth (m) of an arc of `radius` (m) below its apex at lateral offset t (m). Beyond the radius
    the arc goes on down its vertical tangent as a wall of slope `wall_slope`, so that no dough out
    there stands above it."""
    r2 = radius * radius
    return radius - math.sqrt(r2 - min(t * t, r2)) + max(abs(t) - radius, 0.0) * wall_slope


@jit
def span_runs(t, half, min_span):
    """The horizontal runs (m) from the right and the left fingertip (at +-half, m) to a point at
    lateral offset t (m); a point right at a fingertip counts as `min_span` (m) away."""
    return max(half - t, min_span), max(half + t, min_span)


@jit
def _first_max(a, b):
    """(max, index of its first occurrence) of each of two 1-D arrays of one size, in one pass."""
    best_a, j_a, best_b, j_b = a[0], 0, b[0], 0
    for p in range(1, a.size):
        if a[p] > best_a:
            best_a, j_a = a[p], p
        if b[p] > best_b:
            best_b, j_b = b[p], p
    return best_a, j_a, best_b, j_b


@jit
def band_force(apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half):
    """The band over the dough cut to an arc with its apex at `apex` (m): returns (force N,
    tension N, theta rad, leave).

    spans = (zz, arc, tt, run_r, run_l), each (n,) (m): the points' heights as the band sees them,
    the arc's depth below its apex there, their lateral offsets and their runs from the fingertips
    (`span_runs`). grad_r, grad_l: (n,) scratch for the elevations seen from each fingertip (a loop
    of their own, so that LLVM vectorises its divisions). force is the vertical force
    T (sin theta_l + sin theta_r), theta the spans' mean angle. leave = (t_left, t_right, z_left,
    z_right, slope_left, slope_right): where each span leaves the dough (m) and its slope (rise over
    run, >= 0); a span that rises to no dough lies flat and leaves at its fingertip (at +-half, m).
    Tension is linear in the stretch beyond the rest length; a slack band pulls nothing."""
    zz, arc, _, run_r, run_l = spans
    for p in range(zz.size):
        rise = min(zz[p], apex - arc[p]) - z_f  # the dough's top under the band
        grad_r[p], grad_l[p] = rise / run_r[p], rise / run_l[p]
    best_r, jr, best_l, jl = _first_max(grad_r, grad_l)
    return _band_of(apex, spans, z_f, stiffness, rest_length, half, best_r, jr, best_l, jl)


@jit
def steep_points(spans, z_f, leave, out_r, out_l):
    """The points (indices into spans, in order) that can be the steepest seen from each fingertip
    for any apex at or above the one whose band left the dough at `leave` (band_force's); returns
    their counts, and fills out_r, out_l (n,) with them.

    A point's elevation rise / run grows with the apex and is at most (zz - z_f) / run, its value
    with the whole point under the band; the steepest elevation at that apex, the span's slope,
    only grows too. So a point whose bound is below that slope is never the steepest (nor tied
    with it) at a higher apex: `band_among` skips it and finds the same float at the same index.
    The bound is tested as a product, with a margin far above its rounding (a point kept too many
    costs its evaluation, never a float); a side whose span lay flat (or nearly: no underflow in
    the product) keeps every point."""
    zz, _, _, run_r, run_l = spans
    slope_l, slope_r = leave[4], leave[5]
    keep_r, keep_l = 1.0 - 1e-12, 1.0 - 1e-12
    n_r, n_l = 0, 0
    for p in range(zz.size):
        bound = zz[p] - z_f
        out_r[n_r], out_l[n_l] = p, p  # stored always, counted where kept: no branch
        n_r += not slope_r > 1e-200 or bound >= (slope_r * run_r[p]) * keep_r
        n_l += not slope_l > 1e-200 or bound >= (slope_l * run_l[p]) * keep_l
    return n_r, n_l


@jit
def _steepest(apex, zz, arc, run, z_f, points, count):
    """(max, index of its first occurrence) of the elevations rise / run over `points[:count]`."""
    j = points[0]
    best = (min(zz[j], apex - arc[j]) - z_f) / run[j]
    for q in range(1, count):
        p = points[q]
        grad = (min(zz[p], apex - arc[p]) - z_f) / run[p]
        if grad > best:
            best, j = grad, p
    return best, j


@jit
def band_among(apex, spans, z_f, stiffness, rest_length, half, steep):
    """band_force's answer at an apex at or above the one `steep_points` was made for, from its
    points steep = (out_r, n_r, out_l, n_l) alone (the same floats)."""
    zz, arc, _, run_r, run_l = spans
    out_r, n_r, out_l, n_l = steep
    best_r, jr = _steepest(apex, zz, arc, run_r, z_f, out_r, n_r)
    best_l, jl = _steepest(apex, zz, arc, run_l, z_f, out_l, n_l)
    return _band_of(apex, spans, z_f, stiffness, rest_length, half, best_r, jr, best_l, jl)


@jit
def _band_of(apex, spans, z_f, stiffness, rest_length, half, best_r, jr, best_l, jl):
    """band_force's answer from the steepest elevations seen from each fingertip, best_r at point
    jr and best_l at jl."""
    zz, arc, tt, run_r, run_l = spans
    slope_r, slope_l = max(best_r, 0.0), max(best_l, 0.0)
    secant_r, secant_l = math.sqrt(1.0 + slope_r * slope_r), math.sqrt(1.0 + slope_l * slope_l)
    length = run_r[jr] * secant_r + run_l[jl] * secant_l + max(tt[jr] - tt[jl], 0.0)
    tension = stiffness * max(length - rest_length, 0.0)
    theta = 0.5 * (math.atan(slope_r) + math.atan(slope_l))
    leave_l = tt[jl] if slope_l > 0.0 else -half
    leave_r = tt[jr] if slope_r > 0.0 else half
    z_l = min(zz[jl], apex - arc[jl]) if slope_l > 0.0 else z_f
    z_r = min(zz[jr], apex - arc[jr]) if slope_r > 0.0 else z_f
    force = tension * (slope_r / secant_r + slope_l / secant_l)
    return force, tension, theta, (leave_l, leave_r, z_l, z_r, slope_l, slope_r)


@jit
def _band_over(apex, arc, tt, zz, z_f, ell, stiffness, rest_length, min_span):
    half = ell / 2.0
    run_r, run_l = np.empty(tt.size), np.empty(tt.size)
    for p in range(tt.size):
        run_r[p], run_l[p] = span_runs(tt[p], half, min_span)
    grad_r, grad_l = np.empty(tt.size), np.empty(tt.size)
    force, tension, theta, _ = band_force(
        apex, (zz, arc, tt, run_r, run_l), z_f, stiffness, rest_length, grad_r, grad_l, half
    )
    return force, tension, theta


@dataclass(frozen=True)
class BandState:
    """The band over the dough: vertical force on it (N), tension (N), the spans' mean angle (rad)."""

    force: float
    tension: float
    theta: float


@keeps_interrupts
def band_over(
    apex: float,
    arc: np.ndarray,
    tt: np.ndarray,
    zz: np.ndarray,
    z_f: float,
    ell: float,
    stiffness: float,
    rest_length: float,
    min_span: float,
) -> BandState:
    """The band stretched over the dough cut to an arc with its apex at `apex` (m). arc, tt, zz:
    (n,) the arc's depth below its apex (m), the points' lateral offsets and heights (m); fingertips
    at height z_f (m), ell (m) apart; stiffness (N/m) and rest length (m) of the band; min_span as
    for `span_runs` (m)."""
    out = _band_over(
        float(apex), f64(arc), f64(tt), f64(zz), float(z_f), float(ell), float(stiffness),
        float(rest_length), float(min_span),
    )  # fmt: skip
    return BandState(*(float(x) for x in out))


@jit
def next_radius(tension, width, pressure, cap, radius):
    """The membrane radius (m) for the next sub-step: Laplace's law R = T / (b p) (T the tension N, b
    the band's `width` m, p the mean contact pressure Pa), capped at `cap` (a taut band on weak dough
    is flat); this sub-step's `radius` where there is no tension or no pressure."""
    if tension <= 0.0 or pressure <= 0.0:
        return radius
    out = min(tension / (width * pressure), cap)
    return out if out != 0.0 else radius  # an underflow to 0 keeps this sub-step's radius
