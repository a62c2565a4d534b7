"""Powell's conjugate-direction method on the unit box [0, 1]^n, with Brent's line minimisation.

The planner's variables are normalised so that every point of the box is a feasible sequence
(planning/powell.py), so the only constraint is the box itself. The method (Powell 1964, with the
direction-replacement rule of Numerical Recipes, ch. 10.7):

1. Start from x0 with the coordinate directions.
2. Minimise along each direction in turn, over the segment of that line inside the box (`_search`:
   Brent's method, golden-section steps and parabolic fits from the segment's golden-section point,
   Brent 1973, ch. 5, to an absolute tolerance `xtol` in the line's parameter, at most
   MAX_LINE_EVALUATIONS evaluations).
3. Stop when a whole sweep gained little: 2 (f_start - f) <= ftol (|f_start| + |f|) + 1e-20.
4. Otherwise try the sweep's net step once more (cut at the box's edge). Where the extrapolated
   point is better and Powell's test says the step is worth keeping, minimise along it and let it
   replace the direction of the sweep's largest gain.

Two rules are this implementation's own: a line search moves the point only where it found a
better one (Brent's method may end worse than where the line started), so the result is never worse
than the start; and nothing is evaluated outside the box (a line ends at its edges, and rounding is
clipped). tests/test_bounded_powell.py holds its plans to those of scipy's Powell from the same
start on many states: as good on a typical state; where the two settle in different local minima,
either may be the better one.

Written in numba-compatible Python: `minimise(problem, ...)` runs as Python for a callable
`problem(x) -> float`, and compiled wherever a caller's compiled code passes a problem type for
which it overloads `objective` (planning/rollout.py does for the planner's sequence cost).
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable

MAX_LINE_EVALUATIONS = 500
_GOLDEN = 0.5 * (3.0 - math.sqrt(5.0))  # the golden-section fraction, 0.381966...
_SQRT_EPS = math.sqrt(2.220446049250313e-16)


def objective(problem, x):
    """f(x) of a problem: here a callable; compiled code overloads it for its own problem types."""
    return problem(x)


@register_jitable
def _segment(x, d):
    """(t_lo, t_hi): the parameters t with x + t d inside [0, 1]^n (t_lo <= 0 <= t_hi for x inside);
    (0, 0) for a direction of zeros."""
    t_lo, t_hi = -math.inf, math.inf
    for i in range(x.shape[0]):
        if d[i] > 0.0:
            t_lo = max(t_lo, -x[i] / d[i])
            t_hi = min(t_hi, (1.0 - x[i]) / d[i])
        elif d[i] < 0.0:
            t_lo = max(t_lo, (1.0 - x[i]) / d[i])
            t_hi = min(t_hi, -x[i] / d[i])
    if t_lo == -math.inf:
        return 0.0, 0.0
    return min(t_lo, 0.0), max(t_hi, 0.0)


@register_jitable(inline="always")  # a call per evaluation would pass the problem's arrays each time
def _along(problem, x, d, t, trial):
    for i in range(x.shape[0]):
        trial[i] = min(max(x[i] + t * d[i], 0.0), 1.0)
    return objective(problem, trial)


@register_jitable
def _search(problem, x, d, fx, tol, trial):
    """Brent's minimisation of f(x + t d) over the segment of the line inside the box; fx = f(x).
    Moves x to the best point found where it beats fx; returns (the value at x, the step taken as a
    multiple of d, the evaluations used)."""
    a, b = _segment(x, d)
    if not b > a:
        return fx, 0.0, 0
    t = w = v = a + _GOLDEN * (b - a)  # the best point, the second best, the previous second best
    ft = fw = fv = _along(problem, x, d, t, trial)
    step = last = 0.0  # the last step and the one before it
    used = 1
    while used < MAX_LINE_EVALUATIONS:
        mid = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(t) + tol / 3.0
        tol2 = 2.0 * tol1
        if abs(t - mid) <= tol2 - 0.5 * (b - a):
            break
        golden = True
        if abs(last) > tol1:  # try the minimum of the parabola through t, w, v
            r = (t - w) * (ft - fv)
            q = (t - v) * (ft - fw)
            p = (t - v) * q - (t - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            previous, last = last, step
            # accepted when it lies inside (a, b) and moves less than half the step before last
            if abs(p) < abs(0.5 * q * previous) and q * (a - t) < p < q * (b - t):
                step = p / q
                golden = False
                if (t + step) - a < tol2 or b - (t + step) < tol2:
                    step = tol1 if t < mid else -tol1  # not too close to an end
        if golden:
            last = (b - t) if t < mid else (a - t)
            step = _GOLDEN * last
        u = t + (step if abs(step) >= tol1 else (tol1 if step > 0.0 else -tol1))
        fu = _along(problem, x, d, u, trial)
        used += 1
        if fu < ft:
            if u < t:
                b = t
            else:
                a = t
            v, fv, w, fw = w, fw, t, ft
            t, ft = u, fu
        else:
            if u < t:
                a = u
            else:
                b = u
            if fu <= fw or w == t:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v == t or v == w:
                v, fv = u, fu
    if ft < fx:
        for i in range(x.shape[0]):
            x[i] = min(max(x[i] + t * d[i], 0.0), 1.0)
        return ft, t, used
    return fx, 0.0, used


@register_jitable
def minimise(problem, x0, xtol, ftol, maxiter):
    """Minimise `problem` over [0, 1]^n from x0 (clipped into the box): (x, f(x), sweeps, evaluations,
    converged). `xtol`: the line searches' absolute tolerance; `ftol`: the relative gain of a sweep
    below which it stops; `maxiter`: at most this many sweeps."""
    n = x0.shape[0]
    x = np.empty(n)
    for i in range(n):
        x[i] = min(max(x0[i], 0.0), 1.0)
    directions = np.eye(n)
    trial = np.empty(n)
    start = np.empty(n)
    net = np.empty(n)
    fx = objective(problem, x)
    evaluations = 1
    sweeps = 0
    converged = False
    while sweeps < maxiter:
        sweeps += 1
        f_start = fx
        start[:] = x
        gain, biggest = 0.0, 0
        for i in range(n):
            f_before = fx
            fx, _, used = _search(problem, x, directions[i], fx, xtol, trial)
            evaluations += used
            if f_before - fx > gain:
                gain, biggest = f_before - fx, i
        if 2.0 * (f_start - fx) <= ftol * (abs(f_start) + abs(fx)) + 1e-20:
            converged = True
            break
        for i in range(n):
            net[i] = x[i] - start[i]
        _, t_hi = _segment(x, net)
        if not t_hi > 0.0:
            continue
        f_ext = _along(problem, x, net, min(1.0, t_hi), trial)
        evaluations += 1
        if f_ext < f_start:
            # Powell's test: keep the step where the function is not too flat along it already.
            # Products, not ** 2: Python's float power and numba's x * x may differ in the last bit.
            kept, far = f_start - fx - gain, f_start - f_ext
            if 2.0 * (f_start - 2.0 * fx + f_ext) * (kept * kept) < gain * (far * far):
                fx, t, used = _search(problem, x, net, fx, xtol, trial)
                evaluations += used
                if t != 0.0:
                    directions[biggest] = directions[n - 1]
                    for i in range(n):
                        directions[n - 1, i] = t * net[i]
    return x, fx, sweeps, evaluations, converged
