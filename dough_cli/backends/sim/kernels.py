"""Compiled (numba) versions of one press's hot loops, and the switch between them and numpy.

A press works on about m = 20-40 slices x K = 48 angles, hundreds of times per roll; at that size
numpy spends most of its time on per-call overhead and on (K, c, m) temporaries. The kernels here do
the same arithmetic as the numpy code in contact.py, band.py and flow.py, in the same order where
practical, as scalar loops (no fastmath: LLVM keeps every IEEE operation as written, no FMA). They
differ from it only in the order of a few sums, which numpy does through BLAS (q @ ds, np.dot) or
pairwise (ds[...].sum()): the last bits, about 1e-16 relative, and up to 1e-12 relative on an
indentation that is a small difference of heights (tests/test_sim_kernels.py holds them to the
numpy path). The axial share's mean is summed in numpy's pairwise order: the same bits. The numpy
code stays the reference. kernels_cut.py holds the same for physics.py's shape work (the lab frame,
the cut, the flat under the band), with the decorator and the switch of this module.

The path is chosen per call: the environment variable DOUGH_SIM_KERNEL (`compiled`, the default, or
`numpy`), unless `kernel_path(...)` forces one in this process (tests, benchmarks; not per thread).

Compiled code is cached on disk (`cache=True`: __pycache__ next to this file, or NUMBA_CACHE_DIR),
so a new process loads it (about 0.25 s, `warm_up`) instead of compiling again (about 4 s); editing
this file invalidates the cache. Where no cache directory is writable, the kernels are compiled in
each process instead: slower to start, the same numbers.
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from ...compiled import PathSwitch
from ...compiled import jit as _jit

ENV_VAR = "DOUGH_SIM_KERNEL"
PATHS = ("compiled", "numpy")
SWITCH = PathSwitch(ENV_VAR, PATHS, "kernel")


def kernel_mode() -> str:
    """The path a press takes now: `compiled` or `numpy` (read at each outermost keeps_interrupts
    call: tests set it)."""
    return SWITCH.mode()


def compiled_enabled() -> bool:
    """Whether the press runs the compiled kernels (True) or the numpy reference code (False)."""
    return SWITCH.mode() == "compiled"


def kernel_path(mode: str):
    """Run the block with the press on `mode` (`compiled` or `numpy`), whatever the environment says."""
    return SWITCH.path(mode)


def keeps_interrupts(func):
    """Decorate a Python function that calls kernels so that Ctrl-C stays a KeyboardInterrupt, and
    the path is read once for the whole call. A SIGINT that lands while numba converts a kernel's
    arguments or results surfaces as a SystemError ("returned a result with an exception set")
    caused, one or two SystemErrors down, by the KeyboardInterrupt; the commands' Ctrl-C handling
    (exit 130, the steps so far kept) looks for the KeyboardInterrupt. The outermost decorated call
    pins the path it finds (as kernel_path does) until it returns: a roll asks for it at every step
    of every press, and os.environ costs about 4 us a look."""

    @functools.wraps(func)
    def call(*args, **kwargs):
        outer = SWITCH.forced
        if outer is None:
            SWITCH.forced = SWITCH.mode()
        try:
            return func(*args, **kwargs)
        except SystemError as exc:
            if _interrupted(exc):
                raise KeyboardInterrupt from None
            raise
        finally:
            SWITCH.forced = outer

    return call


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is somewhere in the chain of causes (numba wraps one
    SystemError in another on the way out)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def f64(a) -> np.ndarray:
    """A C-contiguous float64 array (no copy where it is one already): the one array type the
    kernels are compiled for, so no other argument layout triggers a second compilation."""
    return np.ascontiguousarray(a, dtype=np.float64)


@_jit
def _first_max(a, b):
    """(max, index of its first occurrence) of each of two 1-D arrays of one size: numpy's argmax,
    ties to the first. One pass over both costs less than two."""
    best_a, j_a, best_b, j_b = a[0], 0, b[0], 0
    for p in range(1, a.size):
        if a[p] > best_a:
            best_a, j_a = a[p], p
        if b[p] > best_b:
            best_b, j_b = b[p], p
    return best_a, j_a, best_b, j_b


@_jit
def _band_force(apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half):
    """BandSpans.__call__ for one apex height (m): returns (force N, tension N, theta rad, leave).

    spans = (zz, arc, tt, run_r, run_l): the press's points flattened in row-major order, as
    BandSpans holds them, each (n,) (m). grad_r, grad_l: (n,) scratch for the elevation seen from
    each fingertip. Computing them in a loop of their own lets LLVM vectorise its divisions. Also
    returns where the spans leave the dough: (t_left, t_right, z_left, z_right, slope_left,
    slope_right), m and rise over run (BandState's fields); half: ell / 2."""
    zz, arc, tt, run_r, run_l = spans
    for p in range(zz.size):
        rise = min(zz[p], apex - arc[p]) - z_f  # the dough's top under the band
        grad_r[p], grad_l[p] = rise / run_r[p], rise / run_l[p]
    best_r, jr, best_l, jl = _first_max(grad_r, grad_l)
    slope_r, slope_l = max(best_r, 0.0), max(best_l, 0.0)
    secant_r, secant_l = math.sqrt(1.0 + slope_r * slope_r), math.sqrt(1.0 + slope_l * slope_l)
    length = run_r[jr] * secant_r + run_l[jl] * secant_l + max(tt[jr] - tt[jl], 0.0)
    tension = stiffness * max(length - rest_length, 0.0)
    theta = 0.5 * (math.atan(slope_r) + math.atan(slope_l))
    # where each span leaves the dough (BandSpans: a span that rises to no dough, at its fingertip)
    leave_l = tt[jl] if slope_l > 0.0 else -half
    leave_r = tt[jr] if slope_r > 0.0 else half
    z_l = min(zz[jl], apex - arc[jl]) if slope_l > 0.0 else z_f
    z_r = min(zz[jr], apex - arc[jr]) if slope_r > 0.0 else z_f
    force = tension * (slope_r / secant_r + slope_l / secant_l)
    return force, tension, theta, (leave_l, leave_r, z_l, z_r, slope_l, slope_r)


@_jit
def _profile_top(top, zz, tt, apex, spans, eff, eff_max):
    """_Resistance._profile: fills eff (m, c) with each point's cut top against the band's profile
    (the arc between the spans' departure points, the straight spans beyond) and eff_max (m,) with
    each row's highest. spans: _band_force's (t_left, t_right, z_left, z_right, slope_left,
    slope_right)."""
    t_l, t_r, z_l, z_r, s_l, s_r = spans
    for i in range(top.shape[0]):
        best = -np.inf
        for c in range(top.shape[1]):
            t = tt[i, c]
            if t > t_r:
                v = zz[i, c] + (apex - (z_r - s_r * (t - t_r)))
            elif t < t_l:
                v = zz[i, c] + (apex - (z_l - s_l * (t_l - t)))
            else:
                v = top[i, c]
            eff[i, c] = v
            best = max(best, v)
        eff_max[i] = best


@_jit
def _crossing_extent(top, tt, i, apex, adjacent, t_hi, t_lo):
    """_Resistance._crossings for slice i: (t_hi, t_lo) widened to where the cut top crosses the
    apex height along each edge between a point under the band and a neighbour that is not (m)."""
    nc = top.shape[1]
    for c in range(nc):
        if not adjacent[c]:
            continue
        c2 = c + 1 if c + 1 < nc else 0
        in1, in2 = top[i, c] > apex, top[i, c2] > apex
        if in1 == in2:
            continue
        top_in, top_out = (top[i, c], top[i, c2]) if in1 else (top[i, c2], top[i, c])
        t_in, t_out = (tt[i, c], tt[i, c2]) if in1 else (tt[i, c2], tt[i, c])
        cross = t_in + (top_in - apex) / (top_in - top_out) * (t_out - t_in)
        t_hi, t_lo = max(t_hi, cross), min(t_lo, cross)
    return t_hi, t_lo


@_jit
def _resist(apex, leave, wrap, slices, profiled, zz, dough, out, adjacent):
    """The dough's push-back at one apex height (N) for contact.WRAP's code wrap (0 section,
    1 profile), given _band_force's departure points `leave`."""
    if wrap == 1:
        _profile_top(slices[0], zz, slices[1], apex, leave, profiled[0], profiled[2])
        return _dough_force(apex, profiled, dough, out, adjacent)
    return _dough_force(apex, slices, dough, out, adjacent)


@_jit
def _dough_force(apex, slices, dough, out, adjacent):
    """_Resistance.__call__ for one apex height (m): the push-back (N). Fills out = (e, chord,
    squeezed, pressure), shapes (m,): indentation, chord, squeezed layer (m), pressure (Pa).

    slices = (top, tt, top_max, edge, e_y, height_dt, floor, ds): top, tt (m, c) cut-top heights and
    lateral offsets (m), the rest (m,) (m; height_dt m s). dough: the material tuple of `solve_press`.
    adjacent: (c,) whether each column and the next are neighbouring angles, empty for
    contact.CHORD "vertices" (else the chord is interpolated to the crossings)."""
    top, tt, top_max, edge, e_y, height_dt, floor, ds = slices
    e, chord, squeezed, pressure = out
    _, contact_factor, sigma_f, static_fraction, rate_ref, flow_index, mu, band_width, _ = dough
    s0 = static_fraction * sigma_f
    total = 0.0
    for i in range(top.shape[0]):
        e_i = max(top_max[i] - apex, 0.0)
        c_i = 0.0
        if e_i > 0.0:  # else no point of the slice is cut, and its chord is 0
            t_hi, t_lo = -np.inf, np.inf
            for k in range(top.shape[1]):
                if top[i, k] > apex:
                    t_hi, t_lo = max(t_hi, tt[i, k]), min(t_lo, tt[i, k])
            if adjacent.size > 0:
                t_hi, t_lo = _crossing_extent(top, tt, i, apex, adjacent, t_hi, t_lo)
            c_i = t_hi - t_lo
        rate = max(e_i - e_y[i], 0.0) / height_dt[i]
        # DoughLog.flow_stress (Herschel-Bulkley), written out: sigma_f = sigma_y * flow_scale. At
        # rate 0 it is s0 (0 ** m = 0), without the costly pow.
        flow = s0 if rate == 0.0 else s0 + (sigma_f - s0) * (max(rate, 0.0) / rate_ref) ** flow_index
        p_i = contact_factor * flow
        sq_i = max(apex - edge[i], floor[i])
        p_i = p_i * (1.0 + mu * min(c_i, band_width) / (2.0 * sq_i))
        total += p_i * c_i * min(1.0, e_i / e_y[i]) * ds[i]
        e[i], chord[i], squeezed[i], pressure[i] = e_i, c_i, sq_i, p_i
    return total


@_jit
def _row_max(a, i):
    """max(a[i]) of a 2-D array a, the same number as numpy's."""
    best = a[i, 0]
    for k in range(1, a.shape[1]):
        best = max(best, a[i, k])
    return best


@_jit
def _missed(cols):
    """solve_press's answer where the band cannot touch the dough (the same types as a contact)."""
    empty = np.empty(0)
    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, empty, empty, empty, empty, empty, np.empty((0, 0)), cols[:0]


@_jit
def solve_press(
    t, z, rel, ds, z_f, ell, dt, radius, fractions, band, dough, balance, plastic_min, centre, wrap, chord
):
    """contact.solve_contact's force balance in one compiled call.

    t, z: (m, K) lab boundary (m); rel, ds: (m,) axial offsets from the band and slice thicknesses
    (m); fingertips at z_f (m), ell (m) apart; sub-step dt (s); membrane radius (m, capped already);
    fractions: (c,) the candidate apex heights as shares of [lo, z_top]. band = (width, edge_radius,
    stiffness N/m, rest_length, min_span, wall_slope: band.arc_drop's), dough = (yield_strain,
    contact_factor, sigma_f Pa, static_fraction, rate_ref 1/s, flow_index, mu, band width m,
    min_squeeze): sigma_f is sigma_y * flow_scale, mu the mean of table and band friction;
    balance = (contact.BALANCE_TOL, contact.BALANCE_STEPS): the force balance is refined by secant
    steps until the gap is under that share of the band force, at most that many steps; plastic_min:
    contact.PLASTIC_MIN (m), the least plastic indentation that counts a slice as yielding; centre:
    the lateral t (m) the arc is centred on, NaN for the highest point (contact.arc_centre); wrap:
    contact.WRAP as 0 "section" or 1 "profile" (beyond the points where the spans leave the dough
    the band is those spans); chord:
    contact.CHORD is "interpolated" (the chord out to the crossings along the edges). The
    guards (band.MIN_SPAN, band.WALL_SLOPE, contact.MIN_SQUEEZE, the balance's tolerance and steps,
    PLASTIC_MIN, the radius capped at contact.RADIUS_CAP) are arguments, read from their modules at
    each call: a study's setattr on a module reaches both paths.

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
        edge[i] = d * d / (2 * edge_radius)
        height[i] = _row_max(z, i)  # array.max() on a row view costs more than the loop
    lo = max(z_f, 0.0)
    # Only boundary points above the fingertips can meet the band (the band never dips below them).
    cols = np.empty(n_k, np.int64)
    nc = 0
    for k in range(n_k):
        for i in range(m):
            if z[i, k] - edge[i] > lo:
                cols[nc] = k
                nc += 1
                break
    if nc == 0:
        return _missed(cols)
    cols = cols[:nc]
    adjacent = np.zeros(nc if chord else 0, np.bool_)
    for c in range(adjacent.size):
        adjacent[c] = (cols[(c + 1) % nc] - cols[c]) % n_k == 1
    zz, tt = np.empty((m, nc)), np.empty((m, nc))
    top_i, top_k = 0, 0
    for i in range(m):
        for c in range(nc):
            zz[i, c] = z[i, cols[c]] - edge[i]  # the band's edges curl away from the dough
            tt[i, c] = t[i, cols[c]]
            if zz[i, c] > zz[top_i, top_k]:
                top_i, top_k = i, c
    z_top, t_top = zz[top_i, top_k], (tt[top_i, top_k] if math.isnan(centre) else centre)
    e_y, floor, height_dt = yield_strain * height, min_squeeze * height, height * dt
    half, r2 = ell / 2.0, radius * radius
    arc, top, run_r, run_l = np.empty((m, nc)), np.empty((m, nc)), np.empty((m, nc)), np.empty((m, nc))
    top_max = np.empty(m)
    for i in range(m):
        zz_max = _row_max(zz, i)
        for c in range(nc):  # contiguous rows, no branches: LLVM vectorises this loop
            t_ic = tt[i, c] - t_top
            tt[i, c] = t_ic
            wall = max(abs(t_ic) - radius, 0.0) * wall_slope  # band.arc_drop: a steep wall beyond R
            drop = radius - math.sqrt(r2 - min(t_ic * t_ic, r2)) + wall
            # Flatter dough than the arc: the band lies on it at its own curvature (band.arc_drop).
            arc[i, c] = min(drop, zz_max - zz[i, c])
            top[i, c] = zz[i, c] + arc[i, c]
            run_r[i, c] = max(half - t_ic, min_span)
            run_l[i, c] = max(half + t_ic, min_span)
        top_max[i] = _row_max(top, i)
    n = m * nc
    spans = (zz.reshape(n), arc.reshape(n), tt.reshape(n), run_r.reshape(n), run_l.reshape(n))
    grad_r, grad_l = np.empty(n), np.empty(n)
    slices = (top, tt, top_max, edge, e_y, height_dt, floor, ds)
    eff, eff_max = np.empty((m, nc) if wrap == 1 else (0, 0)), np.empty(m if wrap == 1 else 0)
    profiled = (eff, tt, eff_max, edge, e_y, height_dt, floor, ds)
    e, chord, squeezed, pressure = out = (np.empty(m), np.empty(m), np.empty(m), np.empty(m))

    # Bracket the balance: the gap F_band - F_dough rises with the apex height, so the first
    # candidate with a positive gap ends it (the numpy code evaluates all of them; same numbers).
    j, a0, a1, g0, g1 = -1, 0.0, 0.0, 0.0, 0.0
    for c in range(fractions.size):
        a = lo + (z_top - lo) * fractions[c]
        force, _, _, leave = _band_force(a, spans, z_f, stiffness, rest_length, grad_r, grad_l, half)
        g = force - _resist(a, leave, wrap, slices, profiled, zz, dough, out, adjacent)
        if g > 0.0:
            j, a1, g1 = c, a, g
            break
        a0, g0 = a, g
    if j < 0:
        return _missed(cols)
    apex = lo + (z_top - lo) * fractions[0]
    if j > 0:
        apex = a0 - g0 * (a1 - a0) / (g1 - g0)
    force, tension, theta, leave = _band_force(apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half)
    g = force - _resist(apex, leave, wrap, slices, profiled, zz, dough, out, adjacent)
    tol, max_steps = balance
    side = 0  # which bracket end the last step replaced: -1 the low one, +1 the high one
    steps = 0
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
        force, tension, theta, leave = _band_force(
            apex, spans, z_f, stiffness, rest_length, grad_r, grad_l, half
        )
        g = force - _resist(apex, leave, wrap, slices, profiled, zz, dough, out, adjacent)

    cut_bottom, allow = np.empty(m), np.full((m, n_k), np.inf)
    area, loaded, length, n_plastic = 0.0, 0.0, 0.0, 0
    plastic = np.empty(m, np.int64)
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
        t_l, t_r, z_l, z_r, s_l, s_r = leave
        for c in range(nc):
            t_ic = tt[i, c]
            if wrap == 1 and t_ic > t_r:  # beyond the spans' departure points the band is a span
                allow[i, cols[c]] = (z_r - s_r * (t_ic - t_r)) + ((edge[i] + e_y[i]) + e_p / 2.0)
            elif wrap == 1 and t_ic < t_l:
                allow[i, cols[c]] = (z_l - s_l * (t_l - t_ic)) + ((edge[i] + e_y[i]) + e_p / 2.0)
            else:
                allow[i, cols[c]] = (apex - arc[i, c] + edge[i]) + (e_y[i] + e_p / 2.0)
    mean_p = loaded / area if area > 0 else 0.0
    return (
        True, force, apex, theta, tension, mean_p, max(length, 1e-4),
        e, chord, squeezed, pressure, cut_bottom, allow, plastic[:n_plastic],
    )  # fmt: skip


# ---------------------------------------------------------------------------------- where the cut goes
@_jit
def two_end_share(axial_len, lateral_len, thickness, pressure, back_stress, mu, nodes):
    """flow.friction_offset + flow.axial_share for both ends of the patch, averaged: shape (p,).

    axial_len (m); lateral_len, thickness (m), pressure (Pa): (p,); back_stress: (2, p) (Pa) on the
    two end faces; nodes: the midpoint quadrature nodes on [0, 1] (flow._Y), at most 128."""
    mu = max(mu, 1e-6)
    half_a = max(axial_len, 1e-9) / 2.0
    out, acc = np.empty(lateral_len.size), np.empty(8)
    n_eights = nodes.size - nodes.size % 8
    for i in range(lateral_len.size):
        half_c = max(lateral_len[i], 1e-9) / 2.0
        both = 0.0
        for end in range(2):
            offset = back_stress[end, i] * thickness[i] / (2.0 * mu * max(pressure[i], 1e-9))
            x0 = half_a - half_c + offset  # the axial region: x - y > x0
            # The mean over the nodes, summed in numpy's pairwise order for up to 128 terms (eight
            # running sums, then the rest in turn): the same bits as np.mean.
            acc[:] = 0.0
            for q in range(n_eights):
                acc[q % 8] += half_a - min(max(x0 + nodes[q] * half_c, 0.0), half_a)
            free = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
            for q in range(n_eights, nodes.size):
                free += half_a - min(max(x0 + nodes[q] * half_c, 0.0), half_a)
            area = free / nodes.size * half_c
            both += min(max(area / (half_a * half_c), 0.0), 1.0)
        out[i] = both / 2.0
    return out


def warm_up() -> float:
    """Load every kernel from the cache (or compile it) now, on a tiny press, so that the first real
    press is not the slow one; returns the seconds it took. The argument types are those of
    contact.py and flow.py, so the same compiled versions serve them."""
    start = time.perf_counter()
    one = np.ones(1)
    t, z = np.array([[0.01, 0.0, -0.01]]), np.array([[0.0, 0.01, 0.0]])
    band = (0.02, 0.005, 200.0, 0.03, 1e-3, 1e3)
    dough = (0.03, 2.0, 1e4, 0.3, 0.1, 0.3, 0.85, 0.02, 0.02)
    fractions = np.linspace(0.0, 1.0, 6)
    solve_press(
        t, z, 0.0 * one, 0.01 * one, 0.0, 0.05, 0.1, 0.01, fractions, band, dough, (0.02, 1), 1e-7, math.nan,
        0, False,
    )  # fmt: skip
    two_end_share(0.01, one, one, one, np.ones((2, 1)), 0.5, 0.5 * one)
    from . import kernels_cut  # here, not at the top: kernels_cut imports _jit from this module

    kernels_cut.warm_up()
    return time.perf_counter() - start
