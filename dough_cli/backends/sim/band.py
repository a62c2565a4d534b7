"""The elastic band hand as a membrane: straight spans from the fingertips, an arc over the dough.

Cross-section of the band (lateral coordinate t, height z, metres): the fingertips hold the band at
(+-ell/2, z_f). Where the band presses on yielding dough at contact pressure p it is a membrane of
tension T (N over its width b), so its curvature radius there is R = T / (b p) (Laplace's law for a
membrane): the dough under it is cut to an arc of radius R. Off the dough the band carries no load and
is straight: each span runs from its fingertip to the point of the cut dough it first meets, the one
seen from the fingertip at the steepest elevation (the band is the taut string over the dough).

A taut band (large T) on soft dough therefore makes a wide, flat contact like a plate; a slack one
on stiff dough wraps it. That split, not a rule, decides whether a roll lengthens a log or squashes
it into a slab (docs/simulator.md). Every function takes a vector of candidate apex heights at once:
the force balance (contact.py) evaluates a bracket of them in one pass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_SPAN = 1e-3  # a span shorter than this (m) counts as this long: dough right at a fingertip
# Numerical guard: beyond its radius the arc goes on down as a wall this steep (drop per lateral
# metre), so no dough out there stands above it. Read at each call (also by kernels.solve_press).
WALL_SLOPE = 1e3


@dataclass(frozen=True)
class BandState:
    """The band for c candidate apex heights; every field has shape (c,).

    force: vertical force on the dough T (sin theta_l + sin theta_r) (N). tension: T (N).
    theta: mean angle of the two straight spans above horizontal (rad). length: band length (m).
    t_left, t_right: lateral offsets (m) of the points where the left and right spans leave the
    dough (a span that rises to no dough lies flat: at its fingertip): the band is on the dough
    between them. z_left, z_right: the heights there (m); slope_left, slope_right: the spans'
    slopes (rise over run, >= 0): beyond those points the band is the straight span.
    """

    force: np.ndarray
    tension: np.ndarray
    theta: np.ndarray
    length: np.ndarray
    t_left: np.ndarray
    t_right: np.ndarray
    z_left: np.ndarray
    z_right: np.ndarray
    slope_left: np.ndarray
    slope_right: np.ndarray

    def spans_at(self, t: np.ndarray, pick) -> tuple[np.ndarray, np.ndarray]:
        """Heights (m) of the left and right straight spans at lateral offsets t (m), for the
        candidates `pick` selects (an index, or a slice that broadcasts them against t)."""
        left = self.z_left[pick] - self.slope_left[pick] * (self.t_left[pick] - t)
        right = self.z_right[pick] - self.slope_right[pick] * (t - self.t_right[pick])
        return left, right


def arc_drop(tt: np.ndarray, radius: float) -> np.ndarray:
    """Depth of an arc of `radius` below its apex at lateral offsets tt (m, any shape). Beyond the
    radius the arc goes on down its vertical tangent, as a wall of slope WALL_SLOPE."""
    r2 = radius * radius
    t2 = np.minimum(tt * tt, r2)
    return radius - np.sqrt(r2 - t2) + np.maximum(np.abs(tt) - radius, 0.0) * WALL_SLOPE


class BandSpans:
    """The band stretched over one press's dough cut to the arc: everything that does not depend on
    the apex height is computed once here, then `__call__(apex)` solves the spans for each candidate.

    arc: (m, K) arc depth below the apex at each boundary point (m). tt, zz: (m, K) boundary points
    relative to the band centre (t, m) and their heights as the band sees them (m). z_f: fingertip
    height (m), ell: fingertip distance (m). Tension is linear in the stretch beyond the rest length;
    a slack band pulls nothing.
    """

    def __init__(
        self,
        arc: np.ndarray,
        tt: np.ndarray,
        zz: np.ndarray,
        z_f: float,
        ell: float,
        stiffness: float,
        rest_length: float,
    ) -> None:
        half = ell / 2.0
        self._half = half
        self._zz = zz.reshape(-1)
        self._arc = arc.reshape(-1)
        self._t = tt.reshape(-1)
        self._run_r = np.maximum(half - self._t, MIN_SPAN)
        self._run_l = np.maximum(half + self._t, MIN_SPAN)
        self._z_f, self._stiffness, self._rest_length = z_f, stiffness, rest_length

    def __call__(self, apex: np.ndarray) -> BandState:
        """The band for each apex height, apex: (c,) (m)."""
        rise = np.minimum(self._zz, apex[:, None] - self._arc)  # the dough's top under the band
        rise -= self._z_f
        grad_r, grad_l = rise / self._run_r, rise / self._run_l
        jr, jl = grad_r.argmax(axis=1), grad_l.argmax(axis=1)
        rows = np.arange(len(apex))
        slope_r = np.maximum(grad_r[rows, jr], 0.0)
        slope_l = np.maximum(grad_l[rows, jl], 0.0)
        t_r, t_l = self._t[jr], self._t[jl]
        secant_r, secant_l = np.sqrt(1.0 + slope_r**2), np.sqrt(1.0 + slope_l**2)
        length = self._run_r[jr] * secant_r + self._run_l[jl] * secant_l + np.maximum(t_r - t_l, 0.0)
        tension = self._stiffness * np.maximum(length - self._rest_length, 0.0)
        theta = 0.5 * (np.arctan(slope_r) + np.arctan(slope_l))
        force = tension * (slope_r / secant_r + slope_l / secant_l)
        # A span that rises to no dough lies flat from its fingertip: it leaves the dough there.
        leave_l = np.where(slope_l > 0.0, t_l, -self._half)
        leave_r = np.where(slope_r > 0.0, t_r, self._half)
        z_l = np.where(slope_l > 0.0, np.minimum(self._zz[jl], apex - self._arc[jl]), self._z_f)
        z_r = np.where(slope_r > 0.0, np.minimum(self._zz[jr], apex - self._arc[jr]), self._z_f)
        return BandState(force, tension, theta, length, leave_l, leave_r, z_l, z_r, slope_l, slope_r)


def band_over(
    apex: np.ndarray,
    arc: np.ndarray,
    tt: np.ndarray,
    zz: np.ndarray,
    z_f: float,
    ell: float,
    stiffness: float,
    rest_length: float,
) -> BandState:
    """The band stretched over the dough cut to the arc, for each apex height apex: (c,) (m); the
    other arguments as for `BandSpans`, which solves many apex heights of one press faster."""
    return BandSpans(arc, tt, zz, z_f, ell, stiffness, rest_length)(apex)


def membrane_radius(tension: float, width: float, pressure: float, cap: float) -> float | None:
    """Laplace's law R = T / (b p) (m), capped: a taut band on weak dough is flat (R -> cap).
    None where there is no tension or no pressure (keep the previous radius)."""
    if tension <= 0.0 or pressure <= 0.0:
        return None
    return min(tension / (width * pressure), cap)
