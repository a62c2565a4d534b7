"""`gp`: one Gaussian process per output of the standardised change of state (scikit-learn), kernel
ConstantKernel * RBF with one length scale per standardised input + WhiteKernel; saved as the fitted
hyper-parameters, the standardised training inputs and the dual weights `alpha_` (JSON, kind "gp"),
and predicted by our own evaluation of that kernel (models/kernel.py, compiled, the planners' too),
tested against scikit-learn's predict (tests/test_models.py)."""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from ..compiled import f64
from ..errors import DataError
from .base import StandardisedModel
from .io import OUTPUT_NAMES, read_array
from .kernel import GPForm

MAX_GP_ROWS = 5000  # a GP's fit is cubic in its rows: past this it takes minutes and gigabytes
GP_HYPER_ROWS = 200  # rows the GP's hyper-parameters are fitted on (all rows give its weights)


class GaussianProcessDynamics(StandardisedModel):
    """One Gaussian process per output of the standardised change of state, on standardised inputs:
    kernel c * RBF(length scale per input) + white noise, hyper-parameters by maximum marginal
    likelihood (scikit-learn's L-BFGS, no restarts: reproducible). The mean prediction is
    c * exp(-|(z - X)/ls|^2 / 2) @ alpha (the white kernel adds nothing off the training points)."""

    kind = "gp"
    UNWEIGHTED = "a Gaussian process fits no sample weights"
    EQUATION = (
        "next_state = state + output_mean + output_scale * (constant * exp(-|(z - x_train) / "
        "length_scale|^2 / 2) @ alpha), z = (x - input_mean) / input_scale, one GP per output"
    )

    def fit(self, states, actions, next_states, sample_weight=None) -> GaussianProcessDynamics:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        z, y = self._fit_common(states, actions, next_states, sample_weight)
        if len(z) > MAX_GP_ROWS:
            raise DataError(f"a Gaussian process on {len(z)} rows is too slow; at most {MAX_GP_ROWS}")
        self.x_train_ = z
        self.sklearn_ = []  # the fitted regressors, for tests; never saved
        # Maximising the marginal likelihood on every row costs minutes (cubic, 7 parameters, per
        # output); on GP_HYPER_ROWS rows drawn by the seed it takes a second, and the weights are
        # then solved on all rows with those hyper-parameters fixed.
        rng = np.random.default_rng(self.seed)
        sub = np.sort(rng.permutation(len(z))[:GP_HYPER_ROWS])
        for j in range(len(OUTPUT_NAMES)):
            signal = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(np.ones(5), (1e-2, 1e3))
            kernel = signal + WhiteKernel(1e-2, (1e-8, 1.0))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a hyper-parameter at its bound is a result, not an error
                hyper = GaussianProcessRegressor(kernel, normalize_y=False, random_state=self.seed)
                hyper.fit(z[sub], y[sub, j])
                gp = GaussianProcessRegressor(hyper.kernel_, optimizer=None, normalize_y=False)
                gp.fit(z, y[:, j])
            self.sklearn_.append(gp)
        kernels = [gp.kernel_ for gp in self.sklearn_]  # c * RBF + white
        self.constant_ = np.array([float(k.k1.k1.constant_value) for k in kernels])
        self.length_scale_ = np.array([np.atleast_1d(k.k1.k2.length_scale).astype(float) for k in kernels])
        self.noise_ = np.array([float(k.k2.noise_level) for k in kernels])
        self.alpha_ = np.array([np.asarray(gp.alpha_, dtype=float).reshape(-1) for gp in self.sklearn_])
        return self

    def kernel_form(self) -> GPForm:
        self._require_fitted()
        inverse = f64(1.0 / self.length_scale_)
        return GPForm(
            **self._scales(), scaled_train=f64(self.x_train_.T[None] * inverse[:, :, None]),
            inverse_length_scale=inverse, constant=f64(self.constant_), alpha=f64(self.alpha_),
        )  # fmt: skip

    def _numbers(self) -> dict[str, Any]:
        return {
            "constant": self.constant_.tolist(),
            "length_scale": self.length_scale_.tolist(),
            "noise_level": self.noise_.tolist(),
            "x_train": self.x_train_.tolist(),
            "alpha": self.alpha_.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict, source: str = "model") -> GaussianProcessDynamics:
        m, fail = cls._read_common(data, source)
        m.x_train_ = read_array(data, "x_train", (-1, 5), fail)
        n = m.x_train_.shape[0]
        m.alpha_ = read_array(data, "alpha", (3, n), fail)
        m.length_scale_ = read_array(data, "length_scale", (3, 5), fail)
        m.constant_ = read_array(data, "constant", (3,), fail)
        m.noise_ = read_array(data, "noise_level", (3,), fail)
        if (m.length_scale_ <= 0).any() or (m.constant_ <= 0).any():
            raise fail("length_scale and constant must be positive")
        m.check_predictions(fail)
        return m
