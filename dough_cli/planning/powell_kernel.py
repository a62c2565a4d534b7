"""Powell's method on the planner's objective, compiled: scipy's bounded Powell, operation for operation.

`PowellPlanner` spends most of its time in Python: scipy's line searches (`_minimize_scalar_bounded`,
Brent's bounded method) and the objective (`SequenceCost`) call each other hundreds of times a plan.
Here the same three pieces run as one numba kernel for a model that is a polynomial (`poly2`, the
paper's, or any degree) or the stiffness blend of two of the same degree:

- `_sequence_cost`: `powell.roll_on` and `SequenceCost` in scalar loops (the same clipping,
  projection and discounted sum, in the same order, so the same floats);
- `_bounded_min`: scipy 1.17's `_minimize_scalar_bounded` (xatol = tol / 100, maxiter 500);
- `_powell`: scipy's `_minimize_powell` with bounds (its direction set, extrapolation and stopping
  rules), `_linesearch_powell` and `_line_for_search` included.

Every branch and every float operation follows scipy's source, so a plan is the same plan, bit for
bit, as `scipy.optimize.minimize(..., method="Powell")` gives (tests/test_powell_kernel.py holds the
two to each other on many states, goals and models). Where scipy would leave that path (the function
budget maxfev spent, or a line whose bounds are not finite), the kernel says so and the planner
runs scipy instead, so those plans are scipy's own too.

The switch: DOUGH_PLAN_KERNEL (`compiled`, the default, or `scipy`) or `plan_path(...)`.
"""

from __future__ import annotations

import math

import numpy as np

from ..compiled import PathSwitch, jit
from .base import MIN_DIMENSION

ENV_VAR = "DOUGH_PLAN_KERNEL"
PATHS = ("compiled", "scipy")
SWITCH = PathSwitch(ENV_VAR, PATHS, "plan")

# _powell's status codes, as scipy's warnflag (0 success, 2 maxiter, 3 nan, 4 out of bounds), and
# FALLBACK: scipy must run this one (maxfev reached, or a line search scipy solves another way).
FALLBACK = -1
MESSAGES = {  # scipy.optimize._optimize._status_message, for the warnflags the kernel returns
    0: "Optimization terminated successfully.",
    2: "Maximum number of iterations has been exceeded.",
    3: "NaN result encountered.",
    4: "The result is outside of the provided bounds.",
}
_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN_MEAN = 0.5 * (3.0 - math.sqrt(5.0))


def plan_mode() -> str:
    """The path Powell's plans take now: `compiled` or `scipy`."""
    return SWITCH.mode()


def plan_path(mode: str):
    """Run the block with Powell's plans on `mode` (`compiled` or `scipy`), whatever the environment says."""
    return SWITCH.path(mode)


def problem_for(cost) -> tuple:
    """The kernel's problem tuple of a powell.SequenceCost: start (3,), goal (3,), discount (H,),
    ell_max, delta_min, tip_clearance, MIN_DIMENSION and a run-time 2.0 (see _sequence_cost)."""
    p = cost.planner
    return (
        np.array(cost.start), np.array(cost.goal), np.array(cost.discount), float(p.ell_max),
        float(p.delta_min), float(p.tip_clearance), float(MIN_DIMENSION), 2.0,
    )  # fmt: skip


def pack_model(model) -> tuple | None:
    """The model as the kernel's arrays, or None where it has no compiled form (the zoo's GP, MLP and
    ensemble; a blend of other models): (weights (c,), mean (c, 5), scale (c, 5), monomials (M, d)
    int64 padded with -1, coef (c, 3, 5 + M), intercept (c, 3)). A blend is (1 - beta) f_hydrated +
    beta f_dry, as BlendedDynamics.predict_one sums it; one polynomial has the weight 1, unused."""
    from ..dynamics import BlendedDynamics, PolynomialDynamics, _monomial_index

    if isinstance(model, BlendedDynamics):
        parts = [model.hydrated, model.dry]
        weights = [1.0 - model.beta, model.beta]
    else:
        parts, weights = [model], [1.0]
    if not all(type(p) is PolynomialDynamics and getattr(p, "coef_", None) is not None for p in parts):
        return None
    degree = parts[0].degree
    if any(p.degree != degree for p in parts):
        return None
    blocks = [_monomial_index(5, d) for d in range(2, degree + 1)]
    monomials = np.full((sum(len(b) for b in blocks), max(degree, 1)), -1, dtype=np.int64)
    row = 0
    for block in blocks:
        monomials[row : row + len(block), : block.shape[1]] = block
        row += len(block)
    stack = lambda name: np.ascontiguousarray([getattr(p, name) for p in parts], dtype=np.float64)  # noqa: E731
    return (
        np.array(weights, dtype=np.float64),
        stack("input_mean_"),
        stack("input_scale_"),
        monomials,
        stack("coef_"),
        stack("intercept_"),
    )


@jit
def _predict_one(c, l, w, h, ell, delta, model, z, out):
    """Component c of the model at (l, w, h, ell, delta), into out[0:3]: the arithmetic of
    dynamics._compile_scalar_predictor (features left to right, the sums from feature 0)."""
    _, mean, scale, monomials, coef, intercept = model
    z[0] = (l - mean[c, 0]) / scale[c, 0]
    z[1] = (w - mean[c, 1]) / scale[c, 1]
    z[2] = (h - mean[c, 2]) / scale[c, 2]
    z[3] = (ell - mean[c, 3]) / scale[c, 3]
    z[4] = (delta - mean[c, 4]) / scale[c, 4]
    n_mono = monomials.shape[0]
    for j in range(3):
        acc = coef[c, j, 0] * z[0]
        for i in range(1, 5):
            acc = acc + coef[c, j, i] * z[i]
        for n in range(n_mono):
            f = z[monomials[n, 0]]
            for d in range(1, monomials.shape[1]):
                k = monomials[n, d]
                if k < 0:
                    break
                f = f * z[k]
            acc = acc + coef[c, j, 5 + n] * f
        out[j] = intercept[c, j] + acc


@jit
def _step(l, w, h, ell, delta, model, z, out):
    """The model's next (l, w, h) into out[0:3] (dynamics.one_step)."""
    weights = model[0]
    v0, v1, v2 = l, w, h
    if weights.shape[0] == 1:
        _predict_one(0, l, w, h, ell, delta, model, z, out)
        out[0] = v0 + out[0]
        out[1] = v1 + out[1]
        out[2] = v2 + out[2]
        return
    _predict_one(0, l, w, h, ell, delta, model, z, out)
    al, aw, ah = v0 + out[0], v1 + out[1], v2 + out[2]
    _predict_one(1, l, w, h, ell, delta, model, z, out)
    bl, bw, bh = v0 + out[0], v1 + out[1], v2 + out[2]
    keep, beta = weights[0], weights[1]
    out[0] = keep * al + beta * bl
    out[1] = keep * aw + beta * bw
    out[2] = keep * ah + beta * bh


@jit
def _sequence_cost(u, problem, model, z, out):
    """-J of the normalised 2H-vector u (powell.SequenceCost on a fresh call, from powell.roll_on)."""
    start, goal, discount, ell_max, delta_min, tip_clearance, min_dimension, two = problem
    l, w, h = start[0], start[1], start[2]
    gl, gw, gh = goal[0], goal[1], goal[2]
    total = 0.0
    for n in range(discount.shape[0]):
        ell_lo = w if w < ell_max else ell_max
        delta_hi = h - tip_clearance
        if delta_hi < delta_min:
            delta_hi = delta_min
        a, b = u[2 * n], u[2 * n + 1]
        a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
        b = 0.0 if b < 0.0 else (1.0 if b > 1.0 else b)
        _step(l, w, h, ell_lo + a * (ell_max - ell_lo), delta_min + b * (delta_hi - delta_min), model, z, out)
        l, w, h = out[0], out[1], out[2]
        if l < min_dimension:
            l = min_dimension
        if w < min_dimension:
            w = min_dimension
        if h < min_dimension:
            h = min_dimension
        if w > l:
            l, w = w, l
        dl, dw, dh = l - gl, w - gw, h - gh
        # Python's d ** 2 is libm's pow(|d|, 2.0), which differs from d * d in the last bit about once
        # in a thousand; `two` is a run-time 2.0 so that LLVM cannot fold the pow into d * d.
        sl, sw, sh = math.pow(abs(dl), two), math.pow(abs(dw), two), math.pow(abs(dh), two)
        # Python's float ** raises OverflowError where a finite number squares past the largest
        # float; SequenceCost then takes the trial as infinitely far (a zero weight: no change).
        if (
            (math.isfinite(dl) and math.isinf(sl))
            or (math.isfinite(dw) and math.isinf(sw))
            or (math.isfinite(dh) and math.isinf(sh))
        ):
            if discount[n] != 0.0:
                total = -math.inf
        else:
            total = total - discount[n] * math.sqrt(sl + sw + sh)
    return -total


@jit
def _evaluate(x, problem, model, z, out, count):
    """One objective call through scipy's wrapper: count[0] calls so far, count[1] the budget
    (maxfev); count[2] = 1 once a call would exceed it (scipy raises there: the caller falls back)."""
    if count[0] >= count[1]:
        count[2] = 1
        return 0.0
    count[0] += 1
    return _sequence_cost(x, problem, model, z, out)


@jit
def _line_for_search(x0, alpha):
    """scipy's _line_for_search with bounds [0, 1]: (lmin, lmax, has_nonzero)."""
    lmin, lmax, any_nonzero, has_nan = -math.inf, math.inf, False, False
    for i in range(x0.shape[0]):
        if alpha[i] == 0.0:
            continue
        any_nonzero = True
        low = (0.0 - x0[i]) / alpha[i]
        high = (1.0 - x0[i]) / alpha[i]
        pos = alpha[i] > 0
        lo_i = (low if pos else 0.0) + (0.0 if pos else high)
        hi_i = (high if pos else 0.0) + (0.0 if pos else low)
        if lo_i != lo_i or hi_i != hi_i:
            has_nan = True
        if lo_i > lmin:
            lmin = lo_i
        if hi_i < lmax:
            lmax = hi_i
    if not has_nan and lmax >= lmin:  # np.max and np.min pass a NaN on, and NaN >= NaN is False
        return lmin, lmax, any_nonzero
    return 0.0, 0.0, any_nonzero


@jit
def _line_value(alpha, p, xi, trial, problem, model, z, out, count):
    for i in range(p.shape[0]):
        trial[i] = p[i] + alpha * xi[i]
    return _evaluate(trial, problem, model, z, out, count)


@jit
def _bounded_min(x1, x2, xatol, p, xi, trial, problem, model, z, out, count):
    """scipy's _minimize_scalar_bounded on alpha -> f(p + alpha xi) over [x1, x2]: (x, f(x))."""
    maxfun = 500
    a, b = x1, x2
    fulc = a + _GOLDEN_MEAN * (b - a)
    nfc, xf = fulc, fulc
    rat = e = 0.0
    x = xf
    fx = _line_value(x, p, xi, trial, problem, model, z, out, count)
    num = 1
    ffulc = fnfc = fx
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    while abs(xf - xm) > (tol2 - 0.5 * (b - a)):
        if count[2]:
            return xf, fx
        golden = 1
        if abs(e) > tol1:
            golden = 0
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            pp = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                pp = -pp
            q = abs(q)
            r = e
            e = rat
            if (abs(pp) < abs(0.5 * q * r)) and (pp > q * (a - xf)) and (pp < q * (b - xf)):
                rat = (pp + 0.0) / q
                x = xf + rat
                if ((x - a) < tol2) or ((b - x) < tol2):
                    d = xm - xf
                    si = (1.0 if d > 0 else (-1.0 if d < 0 else (0.0 if d == 0 else math.nan))) + (
                        1.0 if d == 0 else 0.0
                    )
                    rat = tol1 * si
            else:
                golden = 1
        if golden:
            if xf >= xm:
                e = a - xf
            else:
                e = b - xf
            rat = _GOLDEN_MEAN * e
        si = (1.0 if rat > 0 else (-1.0 if rat < 0 else (0.0 if rat == 0 else math.nan))) + (
            1.0 if rat == 0 else 0.0
        )
        step = abs(rat)
        step = step if (step != step or step > tol1) else tol1  # np.maximum: a NaN wins
        x = xf + si * step
        fu = _line_value(x, p, xi, trial, problem, model, z, out, count)
        num += 1
        if fu <= fx:
            if x >= xf:
                a = xf
            else:
                b = xf
            fulc, ffulc = nfc, fnfc
            nfc, fnfc = xf, fx
            xf, fx = x, fu
        else:
            if x < xf:
                a = x
            else:
                b = x
            if (fu <= fnfc) or (nfc == xf):
                fulc, ffulc = nfc, fnfc
                nfc, fnfc = x, fu
            elif (fu <= ffulc) or (fulc == xf) or (fulc == nfc):
                fulc, ffulc = x, fu
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if num >= maxfun:
            break
    return xf, fx


@jit
def _linesearch(x, direc, fval, tol, trial, problem, model, z, out, count):
    """scipy's _linesearch_powell with bounds [0, 1], in place: x moves to its minimum along direc,
    and direc becomes the step taken. Returns (fval, ok); ok False where scipy would take its
    unbounded or half-bounded branch."""
    lmin, lmax, any_nonzero = _line_for_search(x, direc)
    if not any_nonzero:
        return fval, True
    if not (math.isfinite(lmin) and math.isfinite(lmax)):
        return fval, False
    alpha, fret = _bounded_min(lmin, lmax, tol / 100.0, x, direc, trial, problem, model, z, out, count)
    for i in range(x.shape[0]):
        direc[i] = alpha * direc[i]
        x[i] = x[i] + direc[i]
    return fret, True


@jit
def _powell(x0, xtol, ftol, maxiter, maxfev, problem, model):
    """scipy's _minimize_powell with bounds [0, 1] from x0: (x, fun, nit, nfev, status). status is
    scipy's warnflag, or FALLBACK where scipy has to run the plan itself."""
    n = x0.shape[0]
    x = x0.copy()
    direc = np.eye(n)
    direc1 = np.empty(n)
    trial = np.empty(n)
    x2 = np.empty(n)
    z = np.empty(5)
    out = np.empty(3)
    count = np.array([0, maxfev, 0], dtype=np.int64)
    fval = _evaluate(x, problem, model, z, out, count)
    x1 = x.copy()
    it = 0
    while True:
        fx = fval
        bigind = 0
        delta = 0.0
        for i in range(n):
            direc1[:] = direc[i]
            fx2 = fval
            fval, ok = _linesearch(x, direc1, fval, xtol * 100, trial, problem, model, z, out, count)
            if count[2] or not ok:
                return x, fval, it, count[0], FALLBACK
            if (fx2 - fval) > delta:
                delta = fx2 - fval
                bigind = i
        it += 1
        bnd = ftol * (abs(fx) + abs(fval)) + 1e-20
        if 2.0 * (fx - fval) <= bnd:
            break
        if count[0] >= maxfev:
            break
        if it >= maxiter:
            break
        if math.isnan(fx) and math.isnan(fval):
            break
        for i in range(n):
            direc1[i] = x[i] - x1[i]
            x1[i] = x[i]
        _, lmax, any_nonzero = _line_for_search(x, direc1)
        if not any_nonzero:
            return x, fval, it, count[0], FALLBACK  # scipy's np.max of nothing raises
        scale = 1.0 if 1.0 < lmax else lmax  # min(lmax, 1)
        for i in range(n):
            x2[i] = x[i] + scale * direc1[i]
        fx2 = _evaluate(x2, problem, model, z, out, count)
        if count[2]:
            return x, fval, it, count[0], FALLBACK
        if fx > fx2:
            t = 2.0 * (fx + fx2 - 2.0 * fval)
            temp = fx - fval - delta
            t *= temp * temp
            temp = fx - fx2
            t -= delta * temp * temp
            if t < 0.0:
                fval, ok = _linesearch(x, direc1, fval, xtol * 100, trial, problem, model, z, out, count)
                if count[2] or not ok:
                    return x, fval, it, count[0], FALLBACK
                moved = False
                for i in range(n):
                    if direc1[i] != 0.0:
                        moved = True
                if moved:
                    direc[bigind] = direc[n - 1]
                    direc[n - 1] = direc1
    status = 0
    outside = False
    for i in range(n):
        if x[i] < 0.0 or x[i] > 1.0:
            outside = True
    any_nan = False
    for i in range(n):
        if math.isnan(x[i]):
            any_nan = True
    if outside:
        status = 4
    elif count[0] >= maxfev:
        status = FALLBACK  # scipy's "maxfev" ends: rare enough to leave to scipy
    elif it >= maxiter:
        status = 2
    elif math.isnan(fval) or any_nan:
        status = 3
    return x, fval, it, count[0], status


def minimize_powell(
    x0: np.ndarray,
    packed: tuple,
    problem: tuple,
    xtol: float,
    ftol: float,
    maxiter: int | None,
) -> tuple[np.ndarray, float, int, int, int]:
    """Powell's method from x0 (2H,) for the packed model and problem (start (3,), goal (3,), discount
    (H,), ell_max, delta_min, tip_clearance, min_dimension, 2.0): (x, fun, nit, nfev, status), with scipy's
    defaults for the budgets (maxiter and maxfev N x 1000 unless maxiter is given, then no maxfev)."""
    n = x0.size
    big = np.iinfo(np.int64).max
    iters, fevs = (n * 1000, n * 1000) if maxiter is None else (int(maxiter), big)
    return _powell(
        np.ascontiguousarray(x0, dtype=np.float64), float(xtol), float(ftol), iters, fevs, problem, packed
    )


def warm_up() -> None:
    """Load (or compile) the kernel now, on a one-step linear model, so the first plan is not the slow
    one. The argument types are the planner's, so the same compiled version serves it."""
    coef = np.zeros((1, 3, 5 + 15))
    packed = (
        np.ones(1),
        np.zeros((1, 5)),
        np.ones((1, 5)),
        np.zeros((15, 2), dtype=np.int64),
        coef,
        np.zeros((1, 3)),
    )
    problem = (np.full(3, 0.05), np.full(3, 0.05), np.ones(1), 0.1, 0.005, 0.0, 1e-4, 2.0)
    minimize_powell(np.full(2, 0.5), packed, problem, 1e-2, 1e-4, None)
