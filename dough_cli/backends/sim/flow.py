"""Where squeezed dough goes: along the log (it lengthens) or sideways (it spreads).

Principle of least resistance (metal forming; e.g. Hosford & Caddell, *Metal Forming*, ch. 7): under
a contact patch each particle escapes towards the free edge it can reach at the lowest pressure.
With friction mu on the contact faces the pressure rises from the free edge inwards as
p(x) = p_c (1 + 2 mu x / h) (the "friction hill", x the distance to the edge, h the thickness).
Pushing material out of the ends of the patch also has to slide the rest of the log along the table,
a back-stress sigma_b on the end faces. A particle at axial distance x_a and lateral distance x_l
from the edges goes axially if

    x_a + x_b < x_l,    x_b = sigma_b h / (2 mu p_c)

so the axial share is the area of the patch for which that holds.
"""

from __future__ import annotations

import numpy as np

from . import kernels

_Y = (np.arange(32) + 0.5) / 32  # midpoint quadrature nodes on [0, 1]


def axial_share(axial_len: float, lateral_len: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """Share of the material under an `axial_len` x `lateral_len` patch that escapes through ONE axial
    end, per quadrant of the patch, given the friction offset `offset` (m) of that end.

    axial_len: float (m); lateral_len, offset: shape (n,) (m). Returns shape (n,), in [0, 1]: 1 means
    the whole quadrant flows axially. With offset 0 and a square patch it is 1/2.
    """
    half_a = max(axial_len, 1e-9) / 2.0
    half_c = np.maximum(lateral_len, 1e-9)[:, None] / 2.0
    y = _Y[None, :] * half_c  # lateral distance from the centre line
    x0 = half_a - half_c + np.asarray(offset, dtype=float)[:, None]  # axial region: x - y > x0
    lower = np.clip(x0 + y, 0.0, half_a)
    area = np.mean(half_a - lower, axis=1) * half_c[:, 0]
    return np.clip(area / (half_a * half_c[:, 0]), 0.0, 1.0)


def friction_offset(
    back_stress: np.ndarray, thickness: np.ndarray, mu: float, pressure: np.ndarray
) -> np.ndarray:
    """The extra path x_b = sigma_b h / (2 mu p_c) (m) that a back-stress sigma_b (Pa) on an end face
    adds to the axial escape route, for a layer of thickness h (m) under contact pressure p_c (Pa).

    Shapes broadcast. Without friction any back-stress at all shuts the axial route: mu is floored at
    1e-6, which makes the path very long.
    """
    mu = max(mu, 1e-6)
    return np.asarray(back_stress) * np.asarray(thickness) / (2.0 * mu * np.maximum(pressure, 1e-9))


def two_end_share(
    axial_len: float,
    lateral_len: np.ndarray,
    thickness: np.ndarray,
    pressure: np.ndarray,
    back_stress: np.ndarray,
    mu: float,
) -> np.ndarray:
    """Axial share per slice of an `axial_len` (m) long patch, both of its ends averaged: for each
    end, `friction_offset` of its back-stress, then `axial_share` through it.

    lateral_len (contact chord, m), thickness (squeezed layer, m), pressure (Pa): shape (p,);
    back_stress: shape (2, p) (Pa), one row per end; mu: the contact friction. Returns shape (p,),
    in [0, 1]. The compiled kernel or this numpy code, as kernels.compiled_enabled() says.
    """
    if kernels.compiled_enabled():
        f64 = kernels.f64
        return kernels.two_end_share(
            float(axial_len), f64(lateral_len), f64(thickness), f64(pressure), f64(back_stress), float(mu), _Y
        )
    offset = friction_offset(np.ravel(back_stress), np.tile(thickness, 2), mu, np.tile(pressure, 2))
    return axial_share(axial_len, np.tile(lateral_len, 2), offset).reshape(2, -1).mean(axis=0)
