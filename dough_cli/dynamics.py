"""Learned roll dynamics: (l, w, h, ell, delta) -> change of (l, w, h) over one roll (paper Sec. IV-E).

States are (l, w, h) in metres, actions (ell, delta) in metres. Models learn the change
next_state - state, as the paper does, and `predict` returns the next state itself.

`PolynomialDynamics` is the paper's model: degree-2 polynomial features and a linear regression,
fitted with scikit-learn (`PolynomialFeatures`, `LinearRegression`). It fits on standardised inputs
because squared metres (~1e-4) next to linear terms (~1e-2) make the least-squares problem badly
conditioned; a full polynomial basis spans the same functions either way, so the standardisation
changes the numerics, not the model. The saved JSON records the offsets and scales, so a reader can
evaluate the model without this code. No pickle is ever written or read.

Prediction does not go through scikit-learn: planners call it far too often for its per-call
checks. `predict` (numpy, batches) and `scalar_predictor` (Python floats, one state: see `one_step`)
evaluate the same polynomial and are tested equal to a scikit-learn pipeline's predict to 1e-12.
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .errors import ConfigError, DataError
from .runs import write_atomic
from .units import MAX_LENGTH_M, short_repr

INPUT_NAMES = ("l", "w", "h", "ell", "delta")
OUTPUT_NAMES = ("dl", "dw", "dh")
MODEL_FORMAT = "dough-dynamics"
MODEL_VERSION = 1
MAX_MODEL_FILE_BYTES = 10 << 20  # a degree-4 model is about 20 KB of JSON
# The physical range of a model's numbers, in metres: the means and scales of lengths on a table-top
# rig, and the terms of a roll's change of (l, w, h). A larger coefficient is no measurement but a
# damaged file or a fit the data did not determine, and it overflows a planner's arithmetic.
MAX_MODEL_VALUE_M = MAX_LENGTH_M


@runtime_checkable
class Predictor(Protocol):
    """Anything a planner can roll forward: next states (N, 3) from states (N, 3) and actions (N, 2)."""

    def predict(self, states: np.ndarray, actions: np.ndarray) -> np.ndarray: ...


def one_step(model: Predictor) -> Callable[[Any, Any], tuple[float, float, float]]:
    """(state, action) -> next (l, w, h) in Python floats: the model's `scalar_predictor()` where it
    has one, else `predict` on 1-row arrays. Look it up once, outside a loop of steps."""
    compiled = getattr(model, "scalar_predictor", None)
    if compiled is not None:
        return compiled()

    def slow(state, action) -> tuple[float, float, float]:
        nxt = model.predict(np.array([state], dtype=float), np.array([action], dtype=float))[0]
        return float(nxt[0]), float(nxt[1]), float(nxt[2])

    return slow


@runtime_checkable
class DynamicsModel(Predictor, Protocol):
    """A learnable dynamics model (scikit-learn conventions: fit returns self, learned attributes end
    in _)."""

    def fit(
        self,
        states: np.ndarray,
        actions: np.ndarray,
        next_states: np.ndarray,
        sample_weight: np.ndarray | None = None,
    ) -> DynamicsModel: ...


def _monomials(n_inputs: int, degree: int) -> list[tuple[int, ...]]:
    """Index tuples of every monomial of degree 1..`degree`, in scikit-learn's PolynomialFeatures order."""
    out: list[tuple[int, ...]] = []
    for d in range(1, degree + 1):
        out.extend(itertools.combinations_with_replacement(range(n_inputs), d))
    return out


def _monomial_name(index: tuple[int, ...], names: tuple[str, ...]) -> str:
    """The name scikit-learn's `get_feature_names_out` gives a monomial, e.g. (0, 0, 1) -> "l^2 w"."""
    parts = []
    for i in sorted(set(index)):
        power = index.count(i)
        parts.append(names[i] if power == 1 else f"{names[i]}^{power}")
    return " ".join(parts)


@functools.cache
def _monomial_index(n_columns: int, degree: int) -> np.ndarray:
    """(M, degree) column indices of the degree-`degree` monomials, in scikit-learn's order."""
    index = np.array(list(itertools.combinations_with_replacement(range(n_columns), degree)))
    index.setflags(write=False)  # shared by every call: nobody may change it
    return index


def polynomial_features(z: np.ndarray, degree: int) -> np.ndarray:
    """Shape (N, F): every monomial of the columns of `z` (N, D) up to `degree`, without the bias column,
    in the column order of scikit-learn's `PolynomialFeatures(degree, include_bias=False)`."""
    z = np.asarray(z, dtype=float)
    blocks = [z]
    for d in range(2, degree + 1):
        blocks.append(z[:, _monomial_index(z.shape[1], d)].prod(axis=2))
    return np.concatenate(blocks, axis=1)


def training_data_hash(
    states: np.ndarray, actions: np.ndarray, next_states: np.ndarray, sample_weight: np.ndarray
) -> str:
    """sha256 of the float64 bytes (and shapes) of the training arrays: names the data a model saw."""
    digest = hashlib.sha256()
    for arr in (states, actions, next_states, sample_weight):
        a = np.ascontiguousarray(arr, dtype=np.float64)
        digest.update(str(a.shape).encode())
        digest.update(a.tobytes())
    return "sha256:" + digest.hexdigest()


def _check_training_arrays(
    states, actions, next_states, sample_weight
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validate shapes and values; DataError names the array and the first bad row."""
    s = np.asarray(states, dtype=float)
    a = np.asarray(actions, dtype=float)
    s1 = np.asarray(next_states, dtype=float)
    for name, arr, cols in (("states", s, 3), ("actions", a, 2), ("next_states", s1, 3)):
        if arr.ndim != 2 or arr.shape[1] != cols:
            raise DataError(f"training data: {name} must have shape (N, {cols}), got {arr.shape}")
    n = s.shape[0]
    if n == 0:
        raise DataError("training data: no transitions to fit; record some rolls first (dough collect)")
    if a.shape[0] != n or s1.shape[0] != n:
        raise DataError(
            "training data: states, actions and next_states differ in length "
            f"({n}, {a.shape[0]}, {s1.shape[0]})"
        )
    for name, arr in (("states", s), ("actions", a), ("next_states", s1)):
        bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
        if bad.size:
            raise DataError(f"training data: {name} row {int(bad[0])} is not finite ({arr[bad[0]].tolist()})")
    if sample_weight is None:
        w = np.ones(n)
    else:
        w = np.asarray(sample_weight, dtype=float).reshape(-1)
        if w.shape[0] != n:
            raise DataError(f"training data: sample_weight has {w.shape[0]} entries for {n} transitions")
        bad = np.flatnonzero(~np.isfinite(w) | (w < 0))
        if bad.size:
            raise DataError(
                f"training data: sample_weight row {int(bad[0])} is {w[bad[0]]}; weights must be >= 0"
            )
        if w.sum() <= 0:
            raise DataError("training data: every sample weight is zero; nothing to fit")
    return s, a, s1, w


def _compile_scalar_predictor(
    mean: list[float],
    scale: list[float],
    monomials: list[tuple[int, ...]],
    coef: list[list[float]],
    intercept: list[float],
) -> Callable[[Any, Any], tuple[float, float, float]]:
    """A Python function (state, action) -> next (l, w, h) with the model's numbers written in as
    literals. Powell calls it hundreds of thousands of times per experiment, and straight-line
    arithmetic on locals and constants is 3x faster than looping over lists of coefficients. It is
    the same arithmetic, in the same order, as summing products left to right (feature 0 first), so
    it gives the same floats bit for bit (tests/test_dynamics.py). Floats are written with repr,
    which round-trips exactly."""
    names = ("l", "w", "h", "ell", "delta")
    lines = ["def predict_one(state, action):", "    l, w, h = state", "    ell, delta = action"]
    lines += [
        f"    z{i} = ({v} - {m!r}) / {k!r}"
        for i, (v, m, k) in enumerate(zip(names, mean, scale, strict=True))
    ]
    lines += [f"    f{n} = " + " * ".join(f"z{i}" for i in index) for n, index in enumerate(monomials)]
    feats = [f"z{i}" for i in range(len(names))] + [f"f{n}" for n in range(len(monomials))]
    outputs = [
        f"{v} + ({b!r} + (" + " + ".join(f"{c!r} * {f}" for c, f in zip(row, feats, strict=True)) + "))"
        for v, row, b in zip(names[:3], coef, intercept, strict=True)
    ]
    lines.append(f"    return ({', '.join(outputs)})")
    namespace: dict[str, Any] = {}
    exec(compile("\n".join(lines), "<PolynomialDynamics.scalar_predictor>", "exec"), namespace)  # noqa: S102
    return namespace["predict_one"]


class PolynomialDynamics:
    """Paper model: next - state = intercept + coef @ features(z), z = (x - input_mean) / input_scale,
    x = (l, w, h, ell, delta) in metres, features = all monomials of z up to `degree` (no bias).

    Learned attributes: coef_ (3, F), intercept_ (3,) in metres; input_mean_, input_scale_ (5,) in
    metres; feature_names_ (F names over the standardised inputs, e.g. "l^2", "w ell");
    data_hash_ (sha256 of the training arrays and weights); n_samples_.
    """

    def __init__(self, degree: int = 2):
        if not 1 <= int(degree) <= 4:
            raise ConfigError(f"dynamics degree: {degree} is not supported; use 1 to 4 (the paper uses 2)")
        self.degree = int(degree)
        self._scalar: Callable | None = None  # scalar_predictor(), built on first use

    # -- fitting -----------------------------------------------------------------------------------
    def fit(self, states, actions, next_states, sample_weight=None) -> PolynomialDynamics:
        """Weighted least squares on the change of state. states (N, 3), actions (N, 2),
        next_states (N, 3) in metres; sample_weight (N,) >= 0 (the MPC loop weights on-policy rows 10x)."""
        from sklearn.linear_model import LinearRegression
        from sklearn.preprocessing import PolynomialFeatures

        s, a, s1, w = _check_training_arrays(states, actions, next_states, sample_weight)
        x = np.concatenate([s, a], axis=1)
        # The weighted mean and standard deviation by hand: StandardScaler(sample_weight=w) sums with a
        # matrix product and a corrected two-pass variance, a few ulps off these, which moves the last
        # bits of every coefficient and so the committed experiment results, which are chaotic in them.
        mean = np.average(x, axis=0, weights=w)
        scale = np.sqrt(np.average((x - mean) ** 2, axis=0, weights=w))
        # A column that never varied (one fixed action) would divide by zero; any scale spans the same space.
        scale = np.where(scale > 1e-12, scale, 1.0)
        z = (x - mean) / scale

        poly = PolynomialFeatures(degree=self.degree, include_bias=False)
        feats = poly.fit_transform(z)
        names = [str(n) for n in poly.get_feature_names_out(list(INPUT_NAMES))]
        expected = [_monomial_name(m, INPUT_NAMES) for m in _monomials(len(INPUT_NAMES), self.degree)]
        if names != expected:
            # predict() builds the features itself; a different column order would silently mispredict.
            raise RuntimeError(f"scikit-learn's PolynomialFeatures order changed: {names} != {expected}")
        reg = LinearRegression().fit(feats, s1 - s, sample_weight=w)

        self.input_mean_ = mean
        self.input_scale_ = scale
        self.coef_ = np.asarray(reg.coef_, dtype=float).reshape(len(OUTPUT_NAMES), -1)
        self.intercept_ = np.asarray(reg.intercept_, dtype=float).reshape(len(OUTPUT_NAMES))
        self.feature_names_ = names
        self.data_hash_ = training_data_hash(s, a, s1, w)
        self.n_samples_ = int(s.shape[0])
        self._scalar = None
        return self

    # -- prediction --------------------------------------------------------------------------------
    def _require_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise DataError("dynamics model is not fitted; train one (dough train) or load a model file")

    def predict_delta(self, states, actions) -> np.ndarray:
        """Shape (N, 3): predicted change of (l, w, h) in metres for states (N, 3), actions (N, 2)."""
        self._require_fitted()
        x = np.concatenate([np.asarray(states, dtype=float), np.asarray(actions, dtype=float)], axis=1)
        if x.shape[1] != len(INPUT_NAMES):
            raise ValueError(f"predict expects states (N, 3) and actions (N, 2), got {x.shape[1]} columns")
        z = (x - self.input_mean_) / self.input_scale_
        return polynomial_features(z, self.degree) @ self.coef_.T + self.intercept_

    def predict(self, states, actions) -> np.ndarray:
        """Shape (N, 3): predicted next (l, w, h) in metres. Vectorised; planners call it on (K, 3)
        batches thousands of times per step, so it builds the features with numpy, not scikit-learn."""
        s = np.asarray(states, dtype=float)
        return s + self.predict_delta(s, actions)

    def scalar_predictor(self) -> Callable[[Any, Any], tuple[float, float, float]]:
        """predict() for one state (l, w, h) and one action (ell, delta), in Python floats (m), as a
        plain function of (state, action) built once per fit (`_compile_scalar_predictor`).

        Powell evaluates one sequence at a time, and on 1-row arrays numpy spends most of its time
        in per-call overhead. Same arithmetic as predict() except the order of the final sums, so the
        two agree to rounding (tests/test_dynamics.py)."""
        if self._scalar is None:
            self._require_fitted()
            monomials = [
                tuple(int(i) for i in row)
                for d in range(2, self.degree + 1)
                for row in _monomial_index(len(INPUT_NAMES), d)
            ]
            self._scalar = _compile_scalar_predictor(
                self.input_mean_.tolist(), self.input_scale_.tolist(), monomials,
                self.coef_.tolist(), self.intercept_.tolist(),
            )  # fmt: skip
        return self._scalar

    # -- persistence -------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        self._require_fitted()
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "kind": "polynomial",
            "degree": self.degree,
            "inputs": list(INPUT_NAMES),
            "outputs": list(OUTPUT_NAMES),
            "units": "metres for every input, output, mean, scale and the intercept",
            "equation": "next_state = state + intercept + coef @ features((x - input_mean) / input_scale); "
            "x = [l, w, h, ell, delta]; features = all monomials of degree 1..degree, named in feature_names",
            "input_mean": self.input_mean_.tolist(),
            "input_scale": self.input_scale_.tolist(),
            "feature_names": list(self.feature_names_),
            "coef": self.coef_.tolist(),
            "intercept": self.intercept_.tolist(),
            "n_samples": self.n_samples_,
            "data_hash": self.data_hash_,
        }

    def to_json(self, extra: dict[str, Any] | None = None) -> str:
        """JSON text; floats are written with Python's repr, so a round trip is exact. `extra`
        fields (the zoo's training record) are appended after the model's own."""
        data = self.to_dict() if not extra else {**self.to_dict(), **extra}
        return json.dumps(data, indent=2)

    def save(self, path: Path | str, extra: dict[str, Any] | None = None) -> Path:
        """Write the model as JSON, atomically (`runs.write_atomic`: a crash, a full disk or a
        read-only folder never leaves half a model behind). A model that `load` would refuse (a
        number out of its physical range: the data did not determine the fit) is a DataError, and
        nothing is written."""
        path = Path(path)
        text = self.to_json(extra)
        try:
            type(self).from_dict(json.loads(text), source="the fitted model")
        except DataError as exc:
            raise DataError(
                f"{path}: not written: {exc}".replace(
                    "; re-train the model (dough train) or use another file",
                    "; the training data do not determine the model: collect more, or more varied, rolls",
                )
            ) from None
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text + "\n")
        return path

    @classmethod
    def from_dict(cls, data: Any, source: str = "model") -> PolynomialDynamics:
        """Rebuild a fitted model from `to_dict` output; DataError names `source` and the bad field."""

        def fail(problem: str) -> DataError:
            return DataError(f"{source}: {problem}; re-train the model (dough train) or use another file")

        if not isinstance(data, dict):
            raise fail(f"expected a JSON object, found {type(data).__name__}")
        if data.get("format") != MODEL_FORMAT:
            raise fail(f"not a dough dynamics model (format is {short_repr(data.get('format'))})")
        if data.get("version") != MODEL_VERSION:
            raise fail(
                f"model version {short_repr(data.get('version'))} is not supported (expected {MODEL_VERSION})"
            )
        if data.get("kind") != "polynomial":
            raise fail(f"kind {short_repr(data.get('kind'))} is not a polynomial model")
        required = ("degree", "inputs", "outputs", "input_mean", "input_scale", "feature_names", "coef",
                    "intercept", "n_samples", "data_hash")
        missing = [k for k in required if k not in data]
        if missing:
            raise fail(f"missing field(s) {', '.join(missing)}")
        degree = data["degree"]
        if not isinstance(degree, int) or isinstance(degree, bool) or not 1 <= degree <= 4:
            raise fail(f"degree must be an integer 1..4, got {short_repr(degree)}")
        if data["inputs"] != list(INPUT_NAMES) or data["outputs"] != list(OUTPUT_NAMES):
            raise fail(f"inputs/outputs must be {list(INPUT_NAMES)} -> {list(OUTPUT_NAMES)}")
        expected_names = [_monomial_name(m, INPUT_NAMES) for m in _monomials(len(INPUT_NAMES), degree)]
        if data["feature_names"] != expected_names:
            raise fail(f"feature_names do not match a degree-{degree} model of {list(INPUT_NAMES)}")
        n_feat = len(expected_names)
        arrays = {}
        shapes = {"input_mean": (5,), "input_scale": (5,), "coef": (3, n_feat), "intercept": (3,)}
        for key, shape in shapes.items():
            try:
                arr = np.array(data[key], dtype=float)
            except (TypeError, ValueError):
                raise fail(f"{key} is not an array of numbers") from None
            if arr.shape != shape:
                raise fail(f"{key} has shape {arr.shape}, expected {shape}")
            if not np.isfinite(arr).all():
                raise fail(f"{key} holds a non-finite number")
            if (np.abs(arr) > MAX_MODEL_VALUE_M).any():
                worst = float(np.abs(arr).max())
                raise fail(
                    f"{key} holds {worst:.3g} m, beyond the physical range (+-{MAX_MODEL_VALUE_M:g} m)"
                )
            arrays[key] = arr
        if (arrays["input_scale"] <= 0).any():
            raise fail("input_scale must be positive")
        if (arrays["input_mean"] <= 0).any():
            raise fail("input_mean must be positive: the inputs are lengths")
        n = data["n_samples"]
        if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 10**12:
            raise fail(f"n_samples must be a positive integer, got {short_repr(n)}")
        if (
            not isinstance(data["data_hash"], str)
            or not data["data_hash"].startswith("sha256:")
            or len(data["data_hash"]) > 100
        ):
            raise fail("data_hash must be a 'sha256:...' string")

        model = cls(degree=degree)
        model.input_mean_ = arrays["input_mean"]
        model.input_scale_ = arrays["input_scale"]
        model.coef_ = arrays["coef"]
        model.intercept_ = arrays["intercept"]
        model.feature_names_ = list(expected_names)
        model.data_hash_ = data["data_hash"]
        model.n_samples_ = n
        return model

    @classmethod
    def load(cls, path: Path | str) -> PolynomialDynamics:
        """Read a model saved by `save`. A missing, unreadable or malformed file raises DataError."""
        return cls.from_dict(read_model_file(Path(path)), source=str(path))


def read_model_file(path: Path) -> Any:
    """The parsed JSON of a model file of any kind; DataError for a missing, unreadable, oversized
    or malformed file (the kinds' `from_dict` check the fields)."""
    if not path.is_file():
        raise DataError(f"{path}: model file not found; train one with dough train or check the path")
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_MODEL_FILE_BYTES + 1)
    except OSError as exc:
        raise DataError(f"{path}: cannot read the model file ({exc.strerror or exc})") from None
    if len(raw) > MAX_MODEL_FILE_BYTES:
        raise DataError(f"{path}: larger than {MAX_MODEL_FILE_BYTES >> 20} MiB; not a model file")
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte {exc.start}); the file is damaged") from None
    except json.JSONDecodeError as exc:
        raise DataError(
            f"{path}: not valid JSON (line {exc.lineno}: {exc.msg}); re-train the model"
        ) from None
    except (ValueError, RecursionError) as exc:  # a 5000-digit number, nesting past the stack
        raise DataError(
            f"{path}: not a usable model file ({short_repr(str(exc))}); re-train the model"
        ) from None


def beta_from_stiffness(sigma: float, sigma_hydrated: float, sigma_dry: float) -> float:
    """Blend weight of the dry model (paper eq. 4.1, eq:blenddynamics):
    beta = (sigma - sigma_hydrated) / (sigma_dry - sigma_hydrated), with sigma clipped to the range
    the two doughs span, so beta lies in [0, 1]: 0 at the hydrated dough's stiffness, 1 at the dry
    dough's. Any consistent stiffness unit."""
    values = {"sigma": sigma, "sigma_hydrated": sigma_hydrated, "sigma_dry": sigma_dry}
    for name, v in values.items():
        if not math.isfinite(v) or v <= 0:
            raise ConfigError(f"stiffness {name} = {v!r} must be a positive number")
    if sigma_dry == sigma_hydrated:
        raise ConfigError(
            f"stiffness: the hydrated and dry doughs both have stiffness {sigma_dry}; blending needs two "
            "doughs of different stiffness"
        )
    lo, hi = sorted((sigma_hydrated, sigma_dry))
    clipped = min(max(sigma, lo), hi)
    return (clipped - sigma_hydrated) / (sigma_dry - sigma_hydrated)


class BlendedDynamics:
    """Paper eq. 4.1 (eq:blenddynamics): s_{t+1} = (1 - beta) f_hydrated(s_t, a_t) + beta f_dry(s_t, a_t).

    A prediction-only model for initialising a dough no model was trained on. It has no `fit`: it
    holds neither component's training data, so the MPC loop decides what a refit means (e.g. fit
    a PolynomialDynamics on the on-policy data).
    """

    def __init__(self, hydrated: Predictor, dry: Predictor, beta: float):
        if not (math.isfinite(beta) and 0.0 <= beta <= 1.0):
            raise ConfigError(f"blend beta = {beta!r} must lie in [0, 1]; use beta_from_stiffness")
        self.hydrated = hydrated
        self.dry = dry
        self.beta = float(beta)

    def predict(self, states, actions) -> np.ndarray:
        """Shape (N, 3): the blended next (l, w, h) in metres."""
        return (1.0 - self.beta) * self.hydrated.predict(states, actions) + self.beta * self.dry.predict(
            states, actions
        )

    def scalar_predictor(self) -> Callable[[Any, Any], tuple[float, float, float]]:
        """predict() for one state and action, in Python floats, over the components' own fast
        paths (see PolynomialDynamics.scalar_predictor)."""
        hydrated, dry = one_step(self.hydrated), one_step(self.dry)
        keep, beta = 1.0 - self.beta, self.beta

        def predict_one(state, action) -> tuple[float, float, float]:
            al, aw, ah = hydrated(state, action)
            bl, bw, bh = dry(state, action)
            return keep * al + beta * bl, keep * aw + beta * bw, keep * ah + beta * bh

        return predict_one
