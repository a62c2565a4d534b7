"""The one evaluation of every model kind, in numba-compatible Python: `evaluate_rows`.

Every model's own `predict` runs it compiled on a batch of rows; the planners' rollout
(planning/rollout.py) compiles it into their loops, on one row or on K candidate sequences. A
polynomial model's *kernel form* is the tuple of arrays it evaluates:

    (weights (C,), divisor, bound, mean (C, 5), scale (C, 5), monomials (M, D), coef (C, 3, 5 + M),
     intercept (C, 3))

C polynomials of one degree over x = (l, w, h, ell, delta); component c predicts the next state
x[:3] + intercept[c] + coef[c] @ features((x - mean[c]) / scale[c]), the features being the five
standardised inputs and then the monomials of degree 2 and up (row n of `monomials` lists the
factors of monomial n, padded with -1). The form's prediction is the weighted sum of the components'
divided by `divisor`, clipped to [0, bound] (NaN to bound) where bound > 0. One polynomial is one
component of weight 1 (the mixture then changes no bit); the stiffness blend (paper eq. 4.1) is two,
weighted 1 - beta and beta; a bootstrap ensemble its members, weight 1 each, divided by their
number; `models.combine.BoundedPredictor` sets the bound.

The order of the floating-point operations is part of the model, because the MPC loop is chaotic
in the last bits: monomials multiply their factors left to right, each output sums coef * feature
from feature 0 upwards, then adds the intercept, then the state. `combine_into` mixes and clips
the predictions of models evaluated one by one, with the same operations: it is what the blend, the
ensemble and the clip predict with, so a mixture gives the same floats as its kernel form, and a
mixture of models without one (two GPs) is still a mixture.

The scikit-learn kinds have forms of their own, named tuples (`GPForm`, `MLPForm`) of their fitted
numbers on standardised inputs z = (x - input_mean) / input_scale, each predicting the next state
x[:3] + output_mean + output_scale * f(z), clipped as above where bound > 0:

    GP    f_j(z) = sum_n constant[j] * exp(-d2_jn / 2) * alpha[j, n], summed from row 0 up, where
                   d2_jn = sum_i (z_i v_ji - x_train[n, i] v_ji)^2 from input 0 up, v_ji =
                   1 / length_scale[j, i]; the form holds v and x_train[n, i] v_ji, (3, 5, N)
    MLP   h = z, then h_k = tanh(sum_m h_m W[m, k] + b[k]) through each hidden layer (the sum from
          m = 0 up, then the bias) and the same without tanh for the last; the form holds each W
          transposed, (out, in), so that unit k's weights are contiguous

`evaluate_rows` picks the evaluation by the form's type, in compiled code and in Python alike.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections import namedtuple

import numpy as np
from numba import types
from numba.extending import overload, register_jitable

from ..compiled import f64, jit, keeps_interrupts

N_INPUTS = 5


@functools.cache
def monomial_table(degree: int) -> np.ndarray:
    """(M, max(degree, 1)) factors of the monomials of degree 2..degree, in scikit-learn's
    PolynomialFeatures order, padded with -1; shared by every model of that degree, so read-only."""
    rows = [m for d in range(2, degree + 1) for m in itertools.combinations_with_replacement(range(5), d)]
    table = np.full((len(rows), max(degree, 1)), -1, dtype=np.int64)
    for n, m in enumerate(rows):
        table[n, : len(m)] = m
    table.setflags(write=False)
    return table


@register_jitable
def _accumulate(out, r, j, c, weight, value):
    if c == 0:
        out[r, j] = weight * value
    else:
        out[r, j] = out[r, j] + weight * value


@register_jitable
def _finish(out, r, divisor, bound):
    for j in range(3):
        v = out[r, j] / divisor
        if bound > 0.0:
            if not v >= 0.0:  # negative, or NaN: a model past any float lands at the bound
                v = bound if v != v else 0.0
            elif v > bound:
                v = bound
        out[r, j] = v


@register_jitable
def _quadratic_terms(coef, c, z, a0, a1, a2):
    """The sums a0, a1, a2 on over the degree-2 monomials of z, z_i z_j for i <= j in
    monomial_table(2)'s order, each product as the general loop forms it (z_i times z_j)."""
    z0, z1, z2, z3, z4 = z
    products = (z0 * z0, z0 * z1, z0 * z2, z0 * z3, z0 * z4, z1 * z1, z1 * z2, z1 * z3, z1 * z4,
                z2 * z2, z2 * z3, z2 * z4, z3 * z3, z3 * z4, z4 * z4)  # fmt: skip
    for n in range(15):
        f, i = products[n], N_INPUTS + n
        a0, a1, a2 = a0 + coef[c, 0, i] * f, a1 + coef[c, 1, i] * f, a2 + coef[c, 2, i] * f
    return a0, a1, a2


@register_jitable
def next_states(form, x, out):
    """out (N, 3): the next (l, w, h) of each row (l, w, h, ell, delta) of x (N, 5), in metres."""
    weights, divisor, bound, mean, scale, monomials, coef, intercept = form
    n_mono, depth = monomials.shape
    for r in range(x.shape[0]):
        for c in range(weights.shape[0]):
            z = (
                (x[r, 0] - mean[c, 0]) / scale[c, 0],
                (x[r, 1] - mean[c, 1]) / scale[c, 1],
                (x[r, 2] - mean[c, 2]) / scale[c, 2],
                (x[r, 3] - mean[c, 3]) / scale[c, 3],
                (x[r, 4] - mean[c, 4]) / scale[c, 4],
            )
            # The three outputs side by side, so each monomial is multiplied out once for all three;
            # each output still sums its terms from feature 0 upwards.
            a0, a1, a2 = coef[c, 0, 0] * z[0], coef[c, 1, 0] * z[0], coef[c, 2, 0] * z[0]
            for i in range(1, N_INPUTS):
                a0, a1, a2 = a0 + coef[c, 0, i] * z[i], a1 + coef[c, 1, i] * z[i], a2 + coef[c, 2, i] * z[i]
            if depth == 2 and n_mono == 15:  # degree 2, the paper's: its 15 products spelt out
                a0, a1, a2 = _quadratic_terms(coef, c, z, a0, a1, a2)
            else:
                for n in range(n_mono):
                    f = z[monomials[n, 0]]
                    for d in range(1, depth):
                        k = monomials[n, d]
                        if k < 0:
                            break
                        f = f * z[k]
                    i = N_INPUTS + n
                    a0, a1, a2 = a0 + coef[c, 0, i] * f, a1 + coef[c, 1, i] * f, a2 + coef[c, 2, i] * f
            _accumulate(out, r, 0, c, weights[c], x[r, 0] + (intercept[c, 0] + a0))
            _accumulate(out, r, 1, c, weights[c], x[r, 1] + (intercept[c, 1] + a1))
            _accumulate(out, r, 2, c, weights[c], x[r, 2] + (intercept[c, 2] + a2))
        _finish(out, r, divisor, bound)


GPForm = namedtuple(
    "GPForm",
    "bound input_mean input_scale output_mean output_scale scaled_train inverse_length_scale constant alpha",
)
MLPForm = namedtuple("MLPForm", "bound input_mean input_scale output_mean output_scale weights biases width")


@register_jitable
def _standardised(x, r, mean, scale, z):
    for i in range(N_INPUTS):
        z[i] = (x[r, i] - mean[i]) / scale[i]


@register_jitable
def gp_next_states(form, x, out):
    """out (N, 3): the GP form's next (l, w, h) of each row of x (N, 5), in metres."""
    z = np.empty(N_INPUTS)
    scaled, inverse, constant, alpha = form.scaled_train, form.inverse_length_scale, form.constant, form.alpha
    d2 = np.empty(scaled.shape[2])
    for r in range(x.shape[0]):
        _standardised(x, r, form.input_mean, form.input_scale, z)
        for j in range(3):
            # the distances first, over the training rows (contiguous: LLVM vectorises this loop)
            d2[:] = 0.0
            for i in range(N_INPUTS):
                zi = z[i] * inverse[j, i]
                row = scaled[j, i]
                for n in range(d2.shape[0]):
                    t = zi - row[n]
                    d2[n] = d2[n] + t * t
            acc = 0.0
            for n in range(d2.shape[0]):
                acc = acc + constant[j] * math.exp(-0.5 * d2[n]) * alpha[j, n]
            out[r, j] = x[r, j] + (form.output_mean[j] + form.output_scale[j] * acc)
        _finish(out, r, 1.0, form.bound)


@register_jitable
def mlp_next_states(form, x, out):
    """out (N, 3): the MLP form's next (l, w, h) of each row of x (N, 5), in metres."""
    h, g = np.empty(form.width), np.empty(form.width)
    last = len(form.weights) - 1
    for r in range(x.shape[0]):
        _standardised(x, r, form.input_mean, form.input_scale, h)
        for layer in range(last + 1):
            w, b = form.weights[layer], form.biases[layer]  # w (out, in): row k is unit k's weights
            for k in range(w.shape[0]):
                wk = w[k]
                acc = h[0] * wk[0]
                for m in range(1, w.shape[1]):
                    acc = acc + h[m] * wk[m]
                acc = acc + b[k]
                g[k] = math.tanh(acc) if layer < last else acc
            h, g = g, h
        for j in range(3):
            out[r, j] = x[r, j] + (form.output_mean[j] + form.output_scale[j] * h[j])
        _finish(out, r, 1.0, form.bound)


def evaluate_rows(form, x, out):
    """out (N, 3): the next (l, w, h) of each row (l, w, h, ell, delta) of x (N, 5) under any kernel
    form, in metres. Here, with the JIT off; in compiled code, the overload below."""
    if isinstance(form, GPForm):
        gp_next_states(form, x, out)
    elif isinstance(form, MLPForm):
        mlp_next_states(form, x, out)
    else:
        next_states(form, x, out)


@overload(evaluate_rows, inline="always")
def _evaluate_rows_compiled(form, x, out):
    kind = getattr(form, "instance_class", None) if isinstance(form, types.BaseNamedTuple) else None
    # A polynomial's kernel itself, inlined, not a lambda calling it: a call passes the form's arrays
    # with a reference count taken and dropped on each, a third of a one-row prediction. The GP and
    # the MLP keep a call of their own: their loops over training rows and units dwarf it, and
    # inlined, the GP's distance loop is no longer vectorised.
    if kind is GPForm:
        return lambda form, x, out: gp_next_states(form, x, out)
    if kind is MLPForm:
        return lambda form, x, out: mlp_next_states(form, x, out)
    if isinstance(form, types.BaseTuple):
        return next_states
    return None


@jit
def _next_states(form, x, out):
    evaluate_rows(form, x, out)


@jit
def combine_into(parts, weights, divisor, bound, out):
    """out (N, 3): the kernel's mixture and clip of predictions parts (C, N, 3)."""
    for r in range(parts.shape[1]):
        for c in range(parts.shape[0]):
            for j in range(3):
                _accumulate(out, r, j, c, weights[c], parts[c, r, j])
        _finish(out, r, divisor, bound)


@keeps_interrupts
def predict_with(form: tuple, x: np.ndarray) -> np.ndarray:
    """(N, 3) next states of the rows x (N, 5) under a kernel form."""
    out = np.empty((x.shape[0], 3))
    _next_states(form, f64(x), out)
    return out


@keeps_interrupts
def combine(parts: np.ndarray, weights: np.ndarray, divisor: float = 1.0, bound: float = 0.0) -> np.ndarray:
    """(N, 3): the predictions parts (C, N, 3) of C models mixed and clipped as a kernel form does."""
    parts = f64(parts)
    out = np.empty(parts.shape[1:])
    combine_into(parts, weights, divisor, bound, out)
    return out


def polynomial_form(mean, scale, degree: int, coef, intercept) -> tuple:
    """The kernel form of one polynomial (see the module docstring)."""
    return (
        np.ones(1), 1.0, 0.0, f64(mean).reshape(1, 5), f64(scale).reshape(1, 5), monomial_table(degree),
        f64(coef)[None], f64(intercept).reshape(1, 3),
    )  # fmt: skip


def _single(form) -> bool:
    """Whether `form` is one polynomial, unweighted and unclipped."""
    return type(form) is tuple and form[0].shape == (1,) and form[0][0] == 1.0 and form[1:3] == (1.0, 0.0)


def mixture_form(forms: list, weights, divisor: float = 1.0) -> tuple | None:
    """The kernel form of a weighted mixture of single polynomials of one degree; None where the
    parts are anything else (the mixture then predicts through `combine`)."""
    if not forms or not all(_single(f) for f in forms) or len({f[5].shape for f in forms}) != 1:
        return None
    stack = lambda i: np.ascontiguousarray(np.concatenate([f[i] for f in forms]))  # noqa: E731
    return (f64(weights), float(divisor), 0.0, stack(3), stack(4), forms[0][5], stack(6), stack(7))


def bounded_form(form: tuple | None, bound: float) -> tuple | None:
    """`form` with its next states clipped to [0, bound]; None where it has no form or a bound."""
    if isinstance(form, (GPForm, MLPForm)):
        return form._replace(bound=float(bound)) if form.bound == 0.0 else None
    if form is None or form[2] != 0.0:
        return None
    return (form[0], form[1], float(bound), *form[3:])


def form_of(model) -> tuple | None:
    """The model's kernel form, or None where it has none (any Predictor that only has `predict`).
    DataError for a zoo model that is not fitted: it has no numbers to form."""
    method = getattr(model, "kernel_form", None)
    return None if method is None else method()
