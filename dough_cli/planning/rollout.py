"""The one rollout of a model over action sequences, and the paper's discounted objective (eq. 3.1).

Step n of a sequence acts on the state predicted after step n - 1: its action is clipped to that
state's box (ell in [w, ell_max], delta in [delta_min, h - tip_clearance]; a box a predicted state
leaves empty collapses onto its feasible edge), or, for normalised sequences, u in [0, 1] maps onto
it (0: the low edge, 1: the high edge). The model's prediction is then kept physical
(`project_states`). Objective, as scored here: J = sum_{n=0}^{H-1} gamma^n r(s_{t+n+1}),
r(s) = -||(l, w, h) - goal||, where s_{t+n+1} is the state predicted after the n-th planned action.
The paper writes r(s_{t+n}, a_{t+n}); scoring the state an action leads to is the reading under
which the first action matters at all (r(s_t) is the same for every plan).

Both are written once, in numba-compatible Python (`roll_into`, `sequence_cost`): a model with a
kernel form (models/kernel.py: the polynomials, their blends and ensembles, the GP and the MLP,
clipped or not) rolls in compiled code, inside CEM's batches and inside Powell's optimiser; any
other Predictor (a blend of two GPs, a test's toy model) runs the same source in the interpreter,
its `predict` called once per step on all K sequences.
"""

from __future__ import annotations

import math

import numpy as np
from numba import types
from numba.extending import overload, register_jitable

from ..compiled import f64, jit, keeps_interrupts
from ..models import kernel
from ..models.kernel import _evaluate_rows_compiled, evaluate_rows, form_of
from . import bounded_powell

# Predicted sizes are clipped to at least this (m): a model extrapolating past its data can predict a
# negative width, and the bounds ell >= w, delta <= h - tip_clearance would then mean nothing.
MIN_DIMENSION = 1e-4


@register_jitable
def _box(w, h, ell_max, delta_min, tip_clearance):
    """(ell_lo, delta_hi) of a state of width w and height h; ell_hi is ell_max, delta_lo delta_min."""
    ell_lo = w if w < ell_max else ell_max
    delta_hi = h - tip_clearance
    return ell_lo, (delta_min if delta_hi < delta_min else delta_hi)


@jit
def _bounds_into(states, ell_max, delta_min, tip_clearance, lo, hi):
    for k in range(states.shape[0]):
        lo[k, 0], hi[k, 1] = _box(states[k, 1], states[k, 2], ell_max, delta_min, tip_clearance)
        hi[k, 0], lo[k, 1] = ell_max, delta_min


# Step n's helpers index the (K, H, ...) buffers themselves: a slice per step (states[:, n]) is
# a view with a reference count taken and dropped, which in Powell's one-row rollouts cost as much
# as the model's evaluation.
@jit
def _inputs_into(start, states, n, raw, normalised, ell_max, delta_min, tip_clearance, actions, x):
    """Step n's actions actions[:, n] (K, 2), those raw[:, n] (K, 2) stands for in the boxes of the
    states before it (start (K, 3) for n = 0, else states[:, n - 1]), and the model's input rows
    x (K, 5) = (l, w, h, ell, delta)."""
    for k in range(raw.shape[0]):
        if n == 0:
            l, w, h = start[k, 0], start[k, 1], start[k, 2]
        else:
            l, w, h = states[k, n - 1, 0], states[k, n - 1, 1], states[k, n - 1, 2]
        ell_lo, delta_hi = _box(w, h, ell_max, delta_min, tip_clearance)
        a, b = raw[k, n, 0], raw[k, n, 1]
        if normalised:
            a = 0.0 if a < 0.0 else (1.0 if a > 1.0 else a)
            b = 0.0 if b < 0.0 else (1.0 if b > 1.0 else b)
            ell = ell_lo + a * (ell_max - ell_lo)
            delta = delta_min + b * (delta_hi - delta_min)
        else:
            ell = ell_lo if a < ell_lo else (ell_max if a > ell_max else a)
            delta = delta_min if b < delta_min else (delta_hi if b > delta_hi else b)
        actions[k, n, 0], actions[k, n, 1] = ell, delta
        x[k, 0], x[k, 1], x[k, 2], x[k, 3], x[k, 4] = l, w, h, ell, delta


@jit
def _project_into(predicted, states, n):
    """states[:, n] (K, 3) = predicted (K, 3) with sizes >= MIN_DIMENSION and l >= w, as perception
    reports them (l and w are the long and short side of the bounding rectangle)."""
    for k in range(predicted.shape[0]):
        l, w, h = predicted[k, 0], predicted[k, 1], predicted[k, 2]
        l = MIN_DIMENSION if l < MIN_DIMENSION else l
        w = MIN_DIMENSION if w < MIN_DIMENSION else w
        h = MIN_DIMENSION if h < MIN_DIMENSION else h
        if w > l:
            l, w = w, l
        states[k, n, 0], states[k, n, 1], states[k, n, 2] = l, w, h


def predict_rows(form, x, out):
    """out (K, 3) = the next states for the input rows x (K, 5) of `form`: a kernel form's
    evaluation, or with the JIT off any other Predictor's `predict`. In compiled code, the overload
    below: the kernel's own evaluation inlined (its arguments named as the kernels name theirs)."""
    if isinstance(form, tuple):
        evaluate_rows(form, x, out)
        return
    pred = np.asarray(form.predict(x[:, :3], x[:, 3:]))
    if pred.shape != out.shape:  # numpy would broadcast one column (K,) over all three, silently
        raise ValueError(
            f"{type(form).__name__}.predict gave shape {pred.shape} for {len(x)} rows; a Predictor "
            "returns the next states (N, 3), (l, w, h) in metres"
        )
    out[:] = pred


@overload(predict_rows, inline="always")
def _predict_rows_compiled(form, x, out):
    if isinstance(form, types.BaseTuple):
        return _evaluate_rows_compiled(form, x, out)
    return None


# Inlined into its callers: a compiled call hands over every array of the buffers and the form with a
# reference count taken and dropped on each, more than one step's arithmetic.
@register_jitable(inline="always")
def roll_into(
    model, start, raw, normalised, ell_max, delta_min, tip_clearance, first, actions, states, x, pred
):
    """Steps first..H-1 of K sequences raw (K, H, 2) from start (K, 3), into actions (K, H, 2) and
    states (K, H, 3), the states before `first` taken from `states`; x (K, 5) and pred (K, 3) are
    scratch."""
    for n in range(first, raw.shape[1]):
        _inputs_into(start, states, n, raw, normalised, ell_max, delta_min, tip_clearance, actions, x)
        predict_rows(model, x, pred)
        _project_into(pred, states, n)


@register_jitable
def _step_cost(total, states, k, n, goal, weight):
    """The discounted sum after one more predicted state, states[k, n]: a step of weight 0 adds
    nothing, even at an infinite distance (0 * inf would be NaN)."""
    if weight == 0.0:
        return total
    dl, dw, dh = states[k, n, 0] - goal[0], states[k, n, 1] - goal[1], states[k, n, 2] - goal[2]
    return total - weight * math.sqrt(dl * dl + dw * dw + dh * dh)


@jit
def _objective_into(states, goal, weights, out):
    for k in range(states.shape[0]):
        total = 0.0
        for n in range(states.shape[1]):
            total = _step_cost(total, states, k, n, goal, weights[n])
        out[k] = total


@register_jitable
def sequence_cost(problem, x):
    """-J of one normalised sequence x (2H,) = (ell, delta) of each step in turn under the task
    `problem` (sequence_task), for Powell. Rolls on from the first step whose (ell, delta) changed
    since the previous call (a line search along one step's coordinates leaves the earlier steps as
    they were), with the same operations as a fresh rollout, so the same floats. Its arguments are
    named as bounded_powell.objective's, whose compiled overload it is."""
    u = x
    model, start, goal, weights, ell_max, delta_min, tip, seen, raw, actions, states, sums, x, pred = problem
    horizon = weights.shape[0]
    first = 0
    if seen[0] == seen[0]:  # NaN until the first call
        while first < horizon and u[2 * first] == seen[2 * first] and u[2 * first + 1] == seen[2 * first + 1]:
            first += 1
    for i in range(2 * first, 2 * horizon):
        seen[i] = u[i]
        raw[0, i // 2, i % 2] = u[i]
    roll_into(model, start, raw, True, ell_max, delta_min, tip, first, actions, states, x, pred)
    total = sums[first - 1] if first > 0 else 0.0
    for n in range(first, horizon):
        total = _step_cost(total, states, 0, n, goal, weights[n])
        sums[n] = total
    return -total


@overload(bounded_powell.objective)
def _sequence_objective(problem, x):
    if isinstance(problem, types.BaseTuple):
        return sequence_cost
    return None


@jit(depends=(kernel,))
def _roll_compiled(form, start, raw, normalised, ell_max, delta_min, tip, actions, states, x, pred):
    roll_into(form, start, raw, normalised, ell_max, delta_min, tip, 0, actions, states, x, pred)


@jit(depends=(kernel,))
def _cost_compiled(task, u):
    return sequence_cost(task, u)


def discount_weights(gamma: float, horizon: int) -> np.ndarray:
    """gamma^n for n = 0..H-1, multiplied up step by step."""
    return np.cumprod([1.0] + [float(gamma)] * (horizon - 1))[:horizon]


@keeps_interrupts
def rollout(model, state: np.ndarray, raw: np.ndarray, ell_max: float, delta_min: float,
            normalised: bool = False, tip_clearance: float = 0.0,
            ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Roll K candidate sequences of H actions through the model from one state.

    state: (3,) observed (l, w, h) in metres. raw: (K, H, 2) actions, in metres or, with
    `normalised`, in [0, 1] per step. Returns the executed actions (K, H, 2) in metres and the states
    after each action (K, H, 3) in metres."""
    raw = f64(raw)
    k, horizon, _ = raw.shape
    start = f64(np.broadcast_to(np.asarray(state, dtype=float), (k, 3)).copy())
    actions, states = np.empty((k, horizon, 2)), np.empty((k, horizon, 3))
    args = (start, raw, bool(normalised), float(ell_max), float(delta_min), float(tip_clearance))
    out = (actions, states, np.empty((k, 5)), np.empty((k, 3)))
    form = form_of(model)
    if form is None:  # the same source, interpreted: the model's own predict, once per step
        roll_into(model, *args, 0, *out)
    else:
        _roll_compiled(form, *args, *out)
    return actions, states


def sequence_task(model, state: np.ndarray, goal: np.ndarray, weights: np.ndarray, ell_max: float,
                  delta_min: float, tip_clearance: float) -> tuple:  # fmt: skip
    """What `sequence_cost` reads: the model's kernel form (or the model), the start, the goal, the
    discount weights and the box, and the buffers of the rolled-on sequence."""
    horizon = len(weights)
    form = form_of(model)
    return (
        model if form is None else form, f64(np.reshape(state, (1, 3))), f64(goal), f64(weights),
        float(ell_max), float(delta_min), float(tip_clearance), np.full(2 * horizon, np.nan),
        np.empty((1, horizon, 2)), np.empty((1, horizon, 2)), np.empty((1, horizon, 3)), np.empty(horizon),
        np.empty((1, 5)), np.empty((1, 3)),
    )  # fmt: skip


@keeps_interrupts
def evaluate(task: tuple, u: np.ndarray) -> float:
    """`sequence_cost` of u, compiled where the task holds a kernel form."""
    u = f64(u)
    return float(_cost_compiled(task, u) if isinstance(task[0], tuple) else sequence_cost(task, u))


def discounted_objective(states: np.ndarray, goal: np.ndarray, gamma: float) -> np.ndarray:
    """J (K,) = -sum_n gamma^n ||s_{t+n+1} - goal|| for predicted states (K, H, 3), in metres (higher is
    better)."""
    states = f64(states)
    out = np.empty(states.shape[0])
    weights = discount_weights(gamma, states.shape[1])
    _objective_into(states, f64(np.asarray(goal, dtype=float)[:3]), weights, out)
    return out


def predicted_bounds(
    states: np.ndarray, ell_max: float, delta_min: float, tip_clearance: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """lo, hi of shape (K, 2) for predicted states (K, 3): ell in [w, ell_max], delta in
    [delta_min, h - tip_clearance].

    A predicted state can fall outside what the real dough allows (w > ell_max, h < delta_min); there
    the box collapses onto the nearest feasible edge instead of failing, because the prediction is a
    guess and only the observed state decides whether a roll is possible."""
    states = f64(states)
    lo, hi = np.empty((states.shape[0], 2)), np.empty((states.shape[0], 2))
    _bounds_into(states, float(ell_max), float(delta_min), float(tip_clearance), lo, hi)
    return lo, hi


def project_states(states: np.ndarray) -> np.ndarray:
    """Keep predicted states physical: sizes >= MIN_DIMENSION and l >= w. Shape (K, 3) -> (K, 3)."""
    out = np.empty((len(states), 1, 3))
    _project_into(f64(states), out, 0)
    return out[:, 0]
