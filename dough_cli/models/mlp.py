"""`mlp`: scikit-learn's `MLPRegressor` (tanh, L-BFGS) on standardised inputs and outputs; saved as
its weights and biases (JSON, kind "mlp"), and predicted by our own forward pass of them
(models/kernel.py, compiled, the planners' too), tested against scikit-learn's predict
(tests/test_models.py)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..compiled import f64
from .base import StandardisedModel
from .io import read_array
from .kernel import MLPForm


class MLPDynamics(StandardisedModel):
    """scikit-learn's MLPRegressor (two tanh layers of 32, L-BFGS for at most 300 iterations, L2
    1e-3) on standardised inputs and standardised changes of state; predicted with our own forward
    pass of the saved weights."""

    kind = "mlp"
    HIDDEN = (32, 32)
    UNWEIGHTED = "the MLP fits no sample weights here"
    EQUATION = (
        "next_state = state + output_mean + output_scale * net(z), z = (x - input_mean) / "
        "input_scale, net: h = tanh(h @ W + b) for each hidden layer, then h @ W + b"
    )

    def fit(self, states, actions, next_states, sample_weight=None) -> MLPDynamics:
        from sklearn.neural_network import MLPRegressor

        z, y = self._fit_common(states, actions, next_states, sample_weight)
        net = MLPRegressor(
            hidden_layer_sizes=self.HIDDEN, activation="tanh", solver="lbfgs", alpha=1e-3, max_iter=300,
            random_state=self.seed,
        )  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ConvergenceWarning at max_iter: the fit is still usable
            net.fit(z, y)
        self.coefs_ = [np.asarray(c, dtype=float) for c in net.coefs_]
        self.intercepts_ = [np.asarray(b, dtype=float) for b in net.intercepts_]
        self.sklearn_ = net  # for tests; never saved
        return self

    def kernel_form(self) -> MLPForm:
        self._require_fitted()
        return MLPForm(
            **self._scales(), weights=tuple(f64(w.T) for w in self.coefs_),
            biases=tuple(f64(b) for b in self.intercepts_),
            width=max(5, *(w.shape[1] for w in self.coefs_)),
        )  # fmt: skip

    def _numbers(self) -> dict[str, Any]:
        return {
            "activation": "tanh",
            "weights": [w.tolist() for w in self.coefs_],
            "biases": [b.tolist() for b in self.intercepts_],
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "model") -> MLPDynamics:
        m, fail = cls._read_common(data, source)
        weights, biases = data.get("weights"), data.get("biases")
        if not isinstance(weights, list) or not isinstance(biases, list) or len(weights) != len(biases):
            raise fail("weights and biases must be lists of the same length")
        if not 1 <= len(weights) <= 10:
            raise fail(f"{len(weights)} layers; expected 1 to 10")
        m.coefs_, m.intercepts_ = [], []
        width = 5
        for w, b in zip(weights, biases, strict=True):
            wa = read_array({"w": w}, "w", (width, -1), fail)
            m.coefs_.append(wa)
            m.intercepts_.append(read_array({"b": b}, "b", (wa.shape[1],), fail))
            width = wa.shape[1]
        if width != 3:
            raise fail(f"the last layer has {width} outputs, expected 3")
        m.check_predictions(fail)
        return m
