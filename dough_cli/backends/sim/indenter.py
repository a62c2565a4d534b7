"""The paper's Fig. 5 rig in the simulator: the band pressed onto a rigid hemisphere on a force sensor.

The indenter is rigid, so the band simply wraps its cross-section under the band's centre line (a
semicircle of radius R standing on the sensor): each straight span runs from its fingertip to its
tangent point, the band's tension follows from its length, and the sensor reads the vertical force
T (sin theta_l + sin theta_r) plus noise. The same band model presses the dough (contact.py), which
is what makes the fitted force model transferable from the indenter to palpation.
"""

from __future__ import annotations

import numpy as np

from ...config import BandConfig
from .band import band_over

N_PROFILE = 181  # points on the indenter's cross-section


def indenter_force(band: BandConfig, radius: float, ell: float, delta: float, min_span: float) -> float:
    """Vertical force (N) of the band pressed `delta` (m) past first contact onto a rigid
    hemisphere of `radius` (m), fingertips `ell` (m) apart; min_span as for band.span_runs (m)."""
    if delta <= 0.0:
        return 0.0
    phi = np.linspace(0.0, np.pi, N_PROFILE)
    tt, zz = radius * np.cos(phi), radius * np.sin(phi)
    stiffness, rest = band.stiffness_n_per_m, band.rest_length
    return band_over(radius, np.zeros_like(tt), tt, zz, radius - delta, ell, stiffness, rest, min_span).force


class ForceSensor:
    """An ATI Axia80-like reading: the true force plus Gaussian noise (`noise_std`, N), seeded."""

    def __init__(self, noise_std: float) -> None:
        self.noise_std = noise_std
        self._rng = np.random.default_rng(np.random.SeedSequence(0))

    def read(self, force: float) -> float:
        return float(force + self._rng.normal(0.0, self.noise_std))
