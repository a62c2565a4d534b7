"""Models made of other models: the stiffness blend of two doughs' models (paper eq. 4.1) and the
clip the MPC loop puts around a zoo model. Both predict with the kernel's mixture and clip
(models/kernel.py), and so have a kernel form wherever their parts do.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..units import MAX_LENGTH_M
from .base import Predictor
from .kernel import bounded_form, combine, form_of, mixture_form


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
        self._weights = np.array([1.0 - self.beta, self.beta])

    def kernel_form(self) -> tuple | None:
        return mixture_form([form_of(self.hydrated), form_of(self.dry)], self._weights)

    def predict(self, states, actions) -> np.ndarray:
        """Shape (N, 3): the blended next (l, w, h) in metres."""
        parts = np.stack([self.hydrated.predict(states, actions), self.dry.predict(states, actions)])
        return combine(parts, self._weights)


class BoundedPredictor:
    """A zoo model in the MPC loop: its next states clipped to [0, MAX_LENGTH_M] (10 m), NaN to the
    top. A model that runs away when chained (poly3, or poly2 on 50 rolls) would otherwise overflow
    a planner's arithmetic; the clip changes nothing within the physical range. The paper's model
    files (A.json, C.json) are never wrapped."""

    def __init__(self, model):
        self.model = model

    def kernel_form(self) -> tuple | None:
        return bounded_form(form_of(self.model), MAX_LENGTH_M)

    def predict(self, states, actions) -> np.ndarray:
        with np.errstate(over="ignore", invalid="ignore"):
            out = self.model.predict(states, actions)
        return combine(out[None], np.ones(1), 1.0, MAX_LENGTH_M)
