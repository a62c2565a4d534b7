"""The model zoo: every dynamics model behind the planners' one interface (`dynamics.Predictor`).

- `poly2`, `poly3`: `PolynomialDynamics` of degree 2 (the paper's) or 3; saved as its coefficients
  (JSON, kind "polynomial").
- `gp`: one Gaussian process per output (scikit-learn), ConstantKernel * RBF with one length scale
  per standardised input + WhiteKernel; saved as the fitted hyper-parameters, the standardised
  training inputs and the dual weights `alpha_` (JSON, kind "gp"), predicted with our own kernel
  evaluation.
- `mlp`: scikit-learn's `MLPRegressor` (tanh, L-BFGS) on standardised inputs and outputs; saved as
  its weights and biases (JSON, kind "mlp"), predicted with our own forward pass.
- `ensemble` (`ensemble-<base>`): a bootstrap ensemble of 5 members of `base` (default poly2), each
  fitted on rows drawn with replacement; saved as the members' own dicts (JSON, kind "ensemble").

Every model learns the change of state, as the paper's does, and `predict` returns the next state.
No model is pickled, and none is refitted on load: every kind's fitted numbers are in its JSON, and
our own numpy evaluation of them is tested equal to scikit-learn's predict (tests/test_models.py).

The ensemble's `predict` is the members' mean; `predict_spread` their standard deviation. The
planners (CEM, Powell) use `predict` only, so they plan on the mean: neither uses the spread (a
risk-aware cost would need a change to dough_cli/planning/).
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..dynamics import (
    INPUT_NAMES,
    MODEL_FORMAT,
    MODEL_VERSION,
    OUTPUT_NAMES,
    PolynomialDynamics,
    _check_training_arrays,
    read_model_file,
    training_data_hash,
)
from ..errors import ConfigError, DataError
from ..runs import write_atomic
from ..units import MAX_LENGTH_M, short_repr

MODEL_KINDS = ("poly2", "poly3", "gp", "mlp", "ensemble")
ENSEMBLE_MEMBERS = 5
MAX_GP_ROWS = 5000  # a GP's fit is cubic in its rows: past this it takes minutes and gigabytes
GP_HYPER_ROWS = 200  # rows the GP's hyper-parameters are fitted on (all rows give its weights)


def make_model(name: str, seed: int = 0):
    """An unfitted model of zoo name `name` (see MODEL_KINDS; `ensemble-<base>` for another base)."""
    if name == "poly2":
        return PolynomialDynamics(2)
    if name == "poly3":
        return PolynomialDynamics(3)
    if name == "gp":
        return GaussianProcessDynamics(seed=seed)
    if name == "mlp":
        return MLPDynamics(seed=seed)
    if name == "ensemble" or name.startswith("ensemble-"):
        base = name.partition("-")[2] or "poly2"
        if base not in ("poly2", "poly3", "gp", "mlp"):
            raise ConfigError(f"model {name!r}: an ensemble's base must be poly2, poly3, gp or mlp")
        return BootstrapEnsemble(base=base, seed=seed)
    raise ConfigError(f"model {name!r} is not known; use one of {', '.join(MODEL_KINDS)} (or all)")


def model_name(model) -> str:
    """The zoo name of a fitted or unfitted model."""
    if isinstance(model, PolynomialDynamics):
        return f"poly{model.degree}"
    if isinstance(model, BootstrapEnsemble):
        return "ensemble" if model.base == "poly2" else f"ensemble-{model.base}"
    return model.kind


# ------------------------------------------------------------------------------------------ helpers
def _standardise(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = x.mean(axis=0)
    scale = x.std(axis=0)
    return mean, np.where(scale > 1e-12, scale, 1.0)


def _array(data: dict, key: str, shape: tuple, fail: Callable[[str], DataError]) -> np.ndarray:
    """data[key] as a finite float array of `shape` (-1: any length)."""
    try:
        arr = np.array(data[key], dtype=float)
    except KeyError:
        raise fail(f"missing field {key}") from None
    except (TypeError, ValueError):
        raise fail(f"{key} is not an array of numbers") from None
    if arr.ndim != len(shape) or any(s not in (-1, n) for s, n in zip(shape, arr.shape, strict=True)):
        raise fail(f"{key} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise fail(f"{key} holds a non-finite number")
    return arr


def _header(kind: str) -> dict[str, Any]:
    return {
        "format": MODEL_FORMAT,
        "version": MODEL_VERSION,
        "kind": kind,
        "inputs": list(INPUT_NAMES),
        "outputs": list(OUTPUT_NAMES),
    }


def _failer(source: str) -> Callable[[str], DataError]:
    def fail(problem: str) -> DataError:
        return DataError(f"{source}: {problem}; re-train the model (dough train) or use another file")

    return fail


class _ZooModel:
    """What the non-polynomial kinds share: the standardisation, predict from predict_delta, save."""

    kind = ""

    def _require_fitted(self) -> None:
        if not hasattr(self, "input_mean_"):
            raise DataError("dynamics model is not fitted; train one (dough train) or load a model file")

    def _inputs(self, states, actions) -> np.ndarray:
        x = np.concatenate([np.asarray(states, dtype=float), np.asarray(actions, dtype=float)], axis=1)
        if x.shape[1] != len(INPUT_NAMES):
            raise ValueError(f"predict expects states (N, 3) and actions (N, 2), got {x.shape[1]} columns")
        return (x - self.input_mean_) / self.input_scale_

    def predict(self, states, actions) -> np.ndarray:
        """Shape (N, 3): predicted next (l, w, h) in metres."""
        s = np.asarray(states, dtype=float)
        return s + self.predict_delta(s, actions)

    def to_json(self, extra: dict | None = None) -> str:
        return json.dumps({**self.to_dict(), **(extra or {})}, indent=2)

    def save(self, path: Path | str, extra: dict | None = None) -> Path:
        path = Path(path)
        text = self.to_json(extra)
        model_from_dict(json.loads(text), source="the fitted model")  # what load would refuse, refuse now
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text + "\n")
        return path

    def _fit_common(self, states, actions, next_states) -> tuple[np.ndarray, np.ndarray]:
        s, a, s1, w = _check_training_arrays(states, actions, next_states, None)
        x = np.concatenate([s, a], axis=1)
        self.input_mean_, self.input_scale_ = _standardise(x)
        dy = s1 - s
        self.output_mean_, self.output_scale_ = _standardise(dy)
        self.data_hash_ = training_data_hash(s, a, s1, w)
        self.n_samples_ = int(s.shape[0])
        return (x - self.input_mean_) / self.input_scale_, (dy - self.output_mean_) / self.output_scale_

    def _common_dict(self) -> dict[str, Any]:
        return {
            "input_mean": self.input_mean_.tolist(),
            "input_scale": self.input_scale_.tolist(),
            "output_mean": self.output_mean_.tolist(),
            "output_scale": self.output_scale_.tolist(),
            "n_samples": self.n_samples_,
            "data_hash": self.data_hash_,
        }

    def _read_common(self, data: dict, fail) -> None:
        self.input_mean_ = _array(data, "input_mean", (5,), fail)
        self.input_scale_ = _array(data, "input_scale", (5,), fail)
        self.output_mean_ = _array(data, "output_mean", (3,), fail)
        self.output_scale_ = _array(data, "output_scale", (3,), fail)
        if (self.input_scale_ <= 0).any() or (self.output_scale_ <= 0).any():
            raise fail("input_scale and output_scale must be positive")
        n = data.get("n_samples")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise fail(f"n_samples must be a positive integer, got {short_repr(n)}")
        self.n_samples_ = n
        self.data_hash_ = str(data.get("data_hash", ""))


# ------------------------------------------------------------------------------------------ GP
class GaussianProcessDynamics(_ZooModel):
    """One Gaussian process per output of the standardised change of state, on standardised inputs:
    kernel c * RBF(length scale per input) + white noise, hyper-parameters by maximum marginal
    likelihood (scikit-learn's L-BFGS, no restarts: reproducible). The mean prediction is
    c * exp(-|(z - X)/ls|^2 / 2) @ alpha (the white kernel adds nothing off the training points)."""

    kind = "gp"

    def __init__(self, seed: int = 0):
        self.seed = int(seed)

    def fit(self, states, actions, next_states, sample_weight=None) -> GaussianProcessDynamics:
        if sample_weight is not None:
            raise DataError("a Gaussian process fits no sample weights; refits in MPC use poly2")
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        z, y = self._fit_common(states, actions, next_states)
        if len(z) > MAX_GP_ROWS:
            raise DataError(f"a Gaussian process on {len(z)} rows is too slow; at most {MAX_GP_ROWS}")
        self.x_train_ = z
        self.constant_, self.length_scale_, self.noise_, self.alpha_ = [], [], [], []
        self.sklearn_ = []  # the fitted regressors, for tests; never saved
        # Maximising the marginal likelihood on every row costs minutes (cubic, 7 parameters, per
        # output); on GP_HYPER_ROWS rows drawn by the seed it takes a second, and the weights are
        # then solved on all rows with those hyper-parameters fixed.
        rng = np.random.default_rng(self.seed)
        sub = np.sort(rng.permutation(len(z))[:GP_HYPER_ROWS])
        for j in range(len(OUTPUT_NAMES)):
            kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(5), (1e-2, 1e3)) + WhiteKernel(
                1e-2, (1e-8, 1.0)
            )
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a hyper-parameter at its bound is a result, not an error
                hyper = GaussianProcessRegressor(kernel, normalize_y=False, random_state=self.seed)
                hyper.fit(z[sub], y[sub, j])
                gp = GaussianProcessRegressor(hyper.kernel_, optimizer=None, normalize_y=False)
                gp.fit(z, y[:, j])
            k = gp.kernel_
            self.constant_.append(float(k.k1.k1.constant_value))
            self.length_scale_.append(np.atleast_1d(k.k1.k2.length_scale).astype(float))
            self.noise_.append(float(k.k2.noise_level))
            self.alpha_.append(np.asarray(gp.alpha_, dtype=float).reshape(-1))
            self.sklearn_.append(gp)
        self.length_scale_ = np.array(self.length_scale_)
        self.alpha_ = np.array(self.alpha_)
        self.constant_ = np.array(self.constant_)
        self.noise_ = np.array(self.noise_)
        return self

    def predict_delta(self, states, actions) -> np.ndarray:
        self._require_fitted()
        z = self._inputs(states, actions)
        out = np.empty((z.shape[0], len(OUTPUT_NAMES)))
        for j in range(len(OUTPUT_NAMES)):
            a = z / self.length_scale_[j]
            b = self.x_train_ / self.length_scale_[j]
            d2 = (a * a).sum(1)[:, None] - 2.0 * (a @ b.T) + (b * b).sum(1)[None, :]
            k = self.constant_[j] * np.exp(-0.5 * np.maximum(d2, 0.0))
            out[:, j] = k @ self.alpha_[j]
        return out * self.output_scale_ + self.output_mean_

    def to_dict(self) -> dict[str, Any]:
        self._require_fitted()
        return {
            **_header("gp"),
            "equation": "next_state = state + output_mean + output_scale * (constant * exp(-|(z - x_train) / "
            "length_scale|^2 / 2) @ alpha), z = (x - input_mean) / input_scale, one GP per output",
            **self._common_dict(),
            "seed": self.seed,
            "constant": self.constant_.tolist(),
            "length_scale": self.length_scale_.tolist(),
            "noise_level": self.noise_.tolist(),
            "x_train": self.x_train_.tolist(),
            "alpha": self.alpha_.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "model") -> GaussianProcessDynamics:
        fail = _failer(source)
        m = cls(seed=int(data.get("seed", 0)))
        m._read_common(data, fail)
        m.x_train_ = _array(data, "x_train", (-1, 5), fail)
        n = m.x_train_.shape[0]
        m.alpha_ = _array(data, "alpha", (3, n), fail)
        m.length_scale_ = _array(data, "length_scale", (3, 5), fail)
        m.constant_ = _array(data, "constant", (3,), fail)
        m.noise_ = _array(data, "noise_level", (3,), fail)
        if (m.length_scale_ <= 0).any() or (m.constant_ <= 0).any():
            raise fail("length_scale and constant must be positive")
        return m


# ------------------------------------------------------------------------------------------ MLP
class MLPDynamics(_ZooModel):
    """scikit-learn's MLPRegressor (two tanh layers of 32, L-BFGS for at most 300 iterations, L2
    1e-3) on standardised inputs and standardised changes of state; predicted with our own forward
    pass of the saved weights."""

    kind = "mlp"
    HIDDEN = (32, 32)

    def __init__(self, seed: int = 0):
        self.seed = int(seed)

    def fit(self, states, actions, next_states, sample_weight=None) -> MLPDynamics:
        if sample_weight is not None:
            raise DataError("the MLP fits no sample weights here; refits in MPC use poly2")
        from sklearn.neural_network import MLPRegressor

        z, y = self._fit_common(states, actions, next_states)
        net = MLPRegressor(
            hidden_layer_sizes=self.HIDDEN,
            activation="tanh",
            solver="lbfgs",
            alpha=1e-3,
            max_iter=300,
            random_state=self.seed,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning at max_iter: the fit is still usable
            net.fit(z, y)
        self.coefs_ = [np.asarray(c, dtype=float) for c in net.coefs_]
        self.intercepts_ = [np.asarray(b, dtype=float) for b in net.intercepts_]
        self.sklearn_ = net  # for tests; never saved
        return self

    def _forward(self, z: np.ndarray) -> np.ndarray:
        h = z
        last = len(self.coefs_) - 1
        for i, (w, b) in enumerate(zip(self.coefs_, self.intercepts_, strict=True)):
            h = h @ w + b
            if i < last:
                h = np.tanh(h)
        return h

    def predict_delta(self, states, actions) -> np.ndarray:
        self._require_fitted()
        return self._forward(self._inputs(states, actions)) * self.output_scale_ + self.output_mean_

    def to_dict(self) -> dict[str, Any]:
        self._require_fitted()
        return {
            **_header("mlp"),
            "equation": "next_state = state + output_mean + output_scale * net(z), z = (x - input_mean) / "
            "input_scale, net: h = tanh(h @ W + b) for each hidden layer, then h @ W + b",
            **self._common_dict(),
            "seed": self.seed,
            "activation": "tanh",
            "weights": [w.tolist() for w in self.coefs_],
            "biases": [b.tolist() for b in self.intercepts_],
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "model") -> MLPDynamics:
        fail = _failer(source)
        m = cls(seed=int(data.get("seed", 0)))
        m._read_common(data, fail)
        weights, biases = data.get("weights"), data.get("biases")
        if not isinstance(weights, list) or not isinstance(biases, list) or len(weights) != len(biases):
            raise fail("weights and biases must be lists of the same length")
        if not 1 <= len(weights) <= 10:
            raise fail(f"{len(weights)} layers; expected 1 to 10")
        m.coefs_, m.intercepts_ = [], []
        width = 5
        for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
            wa = _array({"w": w}, "w", (width, -1), fail)
            ba = _array({"b": b}, "b", (wa.shape[1],), fail)
            m.coefs_.append(wa)
            m.intercepts_.append(ba)
            width = wa.shape[1]
            del i
        if width != 3:
            raise fail(f"the last layer has {width} outputs, expected 3")
        return m


# ------------------------------------------------------------------------------------------ ensemble
class BootstrapEnsemble(_ZooModel):
    """ENSEMBLE_MEMBERS models of zoo kind `base`, member i fitted on N rows drawn with replacement
    by numpy's default_rng(SeedSequence(seed, spawn_key=(i,))). predict: the members' mean;
    predict_spread: their standard deviation (the planners use the mean only)."""

    kind = "ensemble"

    def __init__(self, base: str = "poly2", n_members: int = ENSEMBLE_MEMBERS, seed: int = 0):
        self.base, self.n_members, self.seed = base, int(n_members), int(seed)

    def _require_fitted(self) -> None:
        if not hasattr(self, "members_"):
            raise DataError("dynamics model is not fitted; train one (dough train) or load a model file")

    def fit(self, states, actions, next_states, sample_weight=None) -> BootstrapEnsemble:
        s, a, s1, w = _check_training_arrays(states, actions, next_states, sample_weight)
        n = s.shape[0]
        self.members_ = []
        for i in range(self.n_members):
            rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(i,)))
            rows = rng.integers(0, n, n)
            member = make_model(self.base, seed=self.seed + i)
            weights = None if sample_weight is None else w[rows]
            self.members_.append(member.fit(s[rows], a[rows], s1[rows], weights))
        self.data_hash_ = training_data_hash(s, a, s1, w)
        self.n_samples_ = int(n)
        return self

    def _all(self, states, actions) -> np.ndarray:
        self._require_fitted()
        return np.stack([m.predict(states, actions) for m in self.members_])

    def predict(self, states, actions) -> np.ndarray:
        return self._all(states, actions).mean(axis=0)

    def predict_delta(self, states, actions) -> np.ndarray:
        return self.predict(states, actions) - np.asarray(states, dtype=float)

    def predict_spread(self, states, actions) -> np.ndarray:
        """Shape (N, 3): the members' standard deviation of the next (l, w, h), in metres."""
        return self._all(states, actions).std(axis=0)

    def scalar_predictor(self) -> Callable[[Any, Any], tuple[float, float, float]]:
        from ..dynamics import one_step

        steps = [one_step(m) for m in self.members_]
        k = float(len(steps))

        def predict_one(state, action) -> tuple[float, float, float]:
            sl = sw = sh = 0.0
            for f in steps:
                pl, pw, ph = f(state, action)
                sl, sw, sh = sl + pl, sw + pw, sh + ph
            return sl / k, sw / k, sh / k

        return predict_one

    def to_dict(self) -> dict[str, Any]:
        self._require_fitted()
        return {
            **_header("ensemble"),
            "equation": "next_state = mean over members of member.predict; spread = their standard deviation",
            "base": self.base,
            "seed": self.seed,
            "members": [m.to_dict() for m in self.members_],
            "n_samples": self.n_samples_,
            "data_hash": self.data_hash_,
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "model") -> BootstrapEnsemble:
        fail = _failer(source)
        members = data.get("members")
        if not isinstance(members, list) or not 1 <= len(members) <= 100:
            raise fail("members must be a list of 1 to 100 models")
        base = data.get("base")
        if base not in ("poly2", "poly3", "gp", "mlp"):
            raise fail(f"base {short_repr(base)} is not poly2, poly3, gp or mlp")
        m = cls(base=base, n_members=len(members), seed=int(data.get("seed", 0)))
        m.members_ = []
        for i, d in enumerate(members):
            if isinstance(d, dict) and d.get("kind") == "ensemble":
                raise fail(f"member {i} is an ensemble")
            m.members_.append(model_from_dict(d, source=f"{source}: member {i}"))
        m.n_samples_ = data.get("n_samples", 1)
        m.data_hash_ = str(data.get("data_hash", ""))
        return m


# ------------------------------------------------------------------------------------------ loading
_KINDS = {"gp": GaussianProcessDynamics, "mlp": MLPDynamics, "ensemble": BootstrapEnsemble}


def model_from_dict(data: Any, source: str = "model"):
    """Any zoo model from its JSON dict, dispatching on `kind`; DataError names `source`."""
    fail = _failer(source)
    if not isinstance(data, dict):
        raise fail(f"expected a JSON object, found {type(data).__name__}")
    kind = data.get("kind")
    if kind == "polynomial":
        return PolynomialDynamics.from_dict(data, source=source)
    if data.get("format") != MODEL_FORMAT:
        raise fail(f"not a dough dynamics model (format is {short_repr(data.get('format'))})")
    if data.get("version") != MODEL_VERSION:
        raise fail(
            f"model version {short_repr(data.get('version'))} is not supported (expected {MODEL_VERSION})"
        )
    if data.get("inputs") != list(INPUT_NAMES) or data.get("outputs") != list(OUTPUT_NAMES):
        raise fail(f"inputs/outputs must be {list(INPUT_NAMES)} -> {list(OUTPUT_NAMES)}")
    if kind not in _KINDS:
        raise fail(f"kind {short_repr(kind)} is not one of polynomial, {', '.join(_KINDS)}")
    return _KINDS[kind].from_dict(data, source=source)


def load_model_with_record(path: Path | str) -> tuple[Any, dict]:
    """(model, its file's `training` record: {dough, rows} where `dough train` wrote one, else {})."""
    data = read_model_file(Path(path))
    model = model_from_dict(data, source=str(path))
    record = data.get("training") if isinstance(data, dict) else None
    return model, record if isinstance(record, dict) else {}


def load_model(path: Path | str):
    """Any saved zoo model (kind polynomial, gp, mlp or ensemble). DataError for a bad file."""
    return load_model_with_record(path)[0]


def save_model(model, path: Path | str, extra: dict | None = None) -> Path:
    """Save any zoo model as JSON; `extra` fields (e.g. the training record) are added to its dict."""
    return model.save(path, extra=extra)


class BoundedPredictor:
    """A zoo model in the MPC loop: its next states clipped to [0, MAX_LENGTH_M] (10 m). A model that
    runs away when chained (poly3, or poly2 on 50 rolls) would otherwise overflow Powell's float
    arithmetic (`(l - goal) ** 2` past 1e154); the clip changes nothing within the physical range.
    The paper's model files (A.json, C.json) are never wrapped."""

    def __init__(self, model):
        self.model = model

    def predict(self, states, actions) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            out = self.model.predict(states, actions)
        return np.clip(np.nan_to_num(out, nan=MAX_LENGTH_M), 0.0, MAX_LENGTH_M)

    def scalar_predictor(self) -> Callable[[Any, Any], tuple[float, float, float]]:
        from ..dynamics import one_step

        inner, top = one_step(self.model), MAX_LENGTH_M

        def clip(v: float) -> float:
            return v if 0.0 <= v <= top else (0.0 if v < 0.0 else top)  # nan -> top

        def predict_one(state, action) -> tuple[float, float, float]:
            try:
                l, w, h = inner(state, action)
            except OverflowError:
                return top, top, top
            return clip(l), clip(w), clip(h)

        return predict_one
