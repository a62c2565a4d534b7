"""Reduced-order elasto-viscoplastic dough log, rolled by an elastic band. SI units throughout.

The dough is `n` slices along the log axis s. Slice i has thickness ds_i and a star-shaped
cross-section r_i(phi_k) on K polar angles; the whole log carries one roll angle theta (lab angle
psi = phi + theta) and every slice rests on the table. Every plastic step keeps A_i ds_i constant,
and re-meshing moves the integral of r^2 exactly, so the volume is conserved to round-off.
The band's force balance is in contact.py (geometry in band.py), the cut of a section in
section.py, where the cut dough goes in flow.py. Equations, parameters and their sources:
docs/simulator.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...compiled import f64, from_kernel, keeps_interrupts
from ...config import BandConfig, DoughConfig, SimNumerics
from . import section
from .contact import Contact, solver_args
from .press import centroid_terms, cubes, press_log, reached
from .sums import areas, centres_and_weights

GRAVITY = 9.81
TIP_RAMP = 0.3  # width of the roll/no-roll transition, as a share of the tipping limit
SHEAR_TURN = 0.5  # a section that shears turns at half a rolling log's rate (simple shear's vorticity)
LATERAL_POWER = 2.0  # sideways flow fills the free boundary with weight |cos psi|^p


def _unit(x: float) -> float:
    """x clipped to [0, 1] (nan stays nan), as np.clip does it, without its cost on a scalar."""
    return min(max(x, 0.0), 1.0)


@dataclass(frozen=True)
class RollReport:
    """What one roll did: peak band force (N), how much the log turned (rad), the mean axial share of
    the plastic flow, and the number of sub-steps."""

    peak_force: float
    rotation: float
    mean_axial_share: float
    substeps: int


class DoughLog:
    """The dough's shape and the mechanics that change it. Local frame: s along the axis (m, centred
    on the volume centroid), t across it, z up from the table."""

    def __init__(
        self,
        dough: DoughConfig,
        band: BandConfig,
        numerics: SimNumerics,
        rng: np.random.Generator,
        shape_std: float = 0.0,
    ) -> None:
        self.dough, self.band, self.numerics = dough, band, numerics
        mat = dough.material
        radius = dough.ball_radius_m
        self.volume0 = dough.volume_m3
        # A rigid-plastic ball squeezed between flats needs F = c_p sigma_y pi R0 e; simulated
        # palpation reads kappa times that, so the proxy stiffness k it is built to read (Table I's)
        # fixes the yield stress: sigma_y = k / (kappa c_p pi R0).
        k_proxy = mat.design_stiffness_n_per_mm * 1e3  # N/m
        self.sigma_y = k_proxy / (mat.palpation_factor * mat.contact_factor * math.pi * radius)
        self.flow_scale = 1.0
        n, k = numerics.n_slices, numerics.n_angles
        edges = np.linspace(-radius, radius, n + 1)
        self.ds = np.diff(edges)
        seg_volume = math.pi * (radius**2 * self.ds - (edges[1:] ** 3 - edges[:-1] ** 3) / 3.0)
        self.phi = np.arange(k) * 2.0 * math.pi / k
        self.dphi = 2.0 * math.pi / k
        r = np.repeat(np.sqrt(seg_volume / (math.pi * self.ds))[:, None], k, axis=1)
        if shape_std > 0:
            # A hand-rolled ball is never round: a random ellipticity and an egg-shaped taper.
            ell, egg = rng.normal(0.0, shape_std, 2)
            phase = rng.uniform(0.0, math.pi)
            s_rel = (edges[:-1] + edges[1:]) / (2 * radius)
            r *= (1.0 + ell * np.cos(2.0 * (self.phi[None, :] - phase))) * (1.0 + egg * s_rel[:, None])
            r *= math.sqrt(self.volume0 / float(np.sum(0.5 * np.sum(r * r, axis=1) * self.dphi * self.ds)))
        self.r = r
        self._area = self.area(r)
        self._s: np.ndarray | None = None  # s_centers, kept until the shape changes
        self._trig_at: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None  # theta, its trig
        self._args_at: tuple[tuple, tuple] | None = None  # press_log's settings and what they depend on
        self.theta = 0.0
        self.band_radius = radius  # the membrane radius carried from one sub-step to the next (m)
        self._strip = np.zeros(n)  # table contact strip widths for this roll (m)

    # ------------------------------------------------------------------ geometry
    def area(self, r: np.ndarray | None = None) -> np.ndarray:
        """Cross-section areas, shape (n,) (m^2)."""
        if r is None:
            return self._area
        return from_kernel(areas(f64(r), self.dphi))

    def volume(self) -> float:
        """Dough volume (m^3)."""
        return float(np.dot(self._area, self.ds))

    @property
    def length(self) -> float:
        return float(self.ds.sum())

    def set_shape(self, r: np.ndarray, ds: np.ndarray) -> None:
        """Replace the shape: radii r (n, K) and slice thicknesses ds (n,) (m), e.g. for a study."""
        r, ds = np.array(r, dtype=float), np.array(ds, dtype=float)
        if r.shape != self.r.shape or ds.shape != self.ds.shape or (r <= 0).any() or (ds <= 0).any():
            raise ValueError(f"set_shape needs positive r {self.r.shape} and ds {self.ds.shape}")
        self.r, self.ds = r, ds
        self._area = self.area(r)
        self._s = None

    def s_centers(self) -> np.ndarray:
        """Slice centres along the axis, shape (n,) (m), origin at the volume centroid."""
        if self._s is None:
            s, weight, total = centres_and_weights(f64(self.ds), f64(self._area))
            # numpy's dot (its BLAS) decides these bits: it stays numpy's
            self._s = from_kernel(s - np.dot(weight, s) / total)
        return self._s

    def s_edges(self) -> np.ndarray:
        """Slice boundaries along the axis, shape (n + 1,) (m)."""
        s = self.s_centers()
        return np.concatenate([[s[0] - self.ds[0] / 2], s + self.ds / 2])

    def _trig(self, lateral: bool = False) -> tuple[np.ndarray, ...]:
        """cos and sin of the lab angles psi = phi + theta, shapes (K,), and with `lateral` the free
        boundary's weights |cos psi|^p (section.cut): kept for the last theta (a sub-step asks
        several times for the same one). Callers must not write to them."""
        theta = self.theta
        if self._trig_at is None or self._trig_at[0] != theta:
            psi = self.phi + theta
            cs = np.cos(psi)
            self._trig_at = (theta, cs, np.sin(psi), np.abs(cs) ** LATERAL_POWER)
        return self._trig_at[1:] if lateral else self._trig_at[1:3]

    @keeps_interrupts
    def lab(self, idx=slice(None)) -> tuple[np.ndarray, np.ndarray]:
        """Boundary points (t, z) of slices `idx` in the lab frame, each slice resting on the table;
        shapes (m, K) (m)."""
        t, z = section.lab(f64(self.r[idx]), *self._trig())
        return from_kernel(t), from_kernel(z)

    def dims(self, idx=slice(None)) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per slice: height, lateral min t, lateral max t, and t of the crest; shapes (m,) (m)."""
        t, z = self.lab(idx)
        top = np.argmax(z, axis=1)
        return z.max(axis=1), t.min(axis=1), t.max(axis=1), t[np.arange(len(t)), top]

    def height(self) -> float:
        """The log's height (m): its highest boundary point above the table (local_state's h)."""
        return float(self.lab()[1].max())

    def local_state(self) -> tuple[float, float, float, float, float]:
        """Ground truth (l, w, h, s_h, t_h): bounding extents and the local position of the top."""
        height, t_min, t_max, t_crest = self.dims()
        i = int(np.argmax(height))
        return (
            self.length,
            float(t_max.max() - t_min.min()),
            float(height[i]),
            float(self.s_centers()[i]),
            float(t_crest[i]),
        )

    @keeps_interrupts
    def flats(self, idx=slice(None)) -> np.ndarray:
        """Width of each slice's flat on the table, shape (m,) (m)."""
        return from_kernel(section.flat_widths(*self.lab(idx), float(self.numerics.flat_tol)))

    # ------------------------------------------------------------------ the press
    @keeps_interrupts
    def press(self, s_band: float, z_f: float, ell: float, dt: float, iterations: int = 1) -> Contact | None:
        """One quasi-static press of the band centred at s_band with fingertips at height z_f (m) for
        dt (s): solve the force balance (`iterations` times, each with the membrane radius the one
        before handed on), cut the plastic part of the indentation, redistribute it (press.py).
        Returns the contact (with the height and bottom flat under the band after the cut), or None
        where the band does not touch the dough."""
        if iterations < 1:
            raise ValueError(f"press needs iterations >= 1, got {iterations}")
        band = self.band
        # press_log cuts these in place: they must be the arrays themselves.
        self.r, self.ds, self._area = f64(self.r), f64(self.ds), f64(self._area)
        i0, i1, rel = reached(self.s_centers(), float(s_band), band.width / 2 + 2.5 * band.edge_radius)
        if i1 <= i0:
            return None
        centre = self.arc_centre(slice(i0, i1))
        cap, solver, share, cut, flat_tol = self._press_args()
        found, self.band_radius, settled, balance, axial, height, flat = press_log(
            (self.r, self.ds, self._area, f64(self._strip)), i0, rel, self._trig(True),
            (float(z_f), float(ell), float(dt)), (float(self.band_radius), cap, centre), int(iterations),
            solver, share, cut, flat_tol,
        )  # fmt: skip
        if not found:
            return None
        contact = Contact.of_balance(balance, self.band_radius, settled)
        if contact.plastic.size:
            self._s = None
        contact.axial_share, contact.near_height, contact.near_flat = axial, height, flat
        return contact

    def _press_args(self) -> tuple:
        """press_log's (cap, solver, share, cut, flat_tol) for this dough, band, numerics and flow
        stress: kept while these stay (the configs are frozen; a roll's sub-steps share them)."""
        key = (self.band, self.dough, self.numerics, self.sigma_y, self.flow_scale)
        if self._args_at is None or self._args_at[0] != key:
            self._args_at = (key, self._make_press_args())
        return self._args_at[1]

    def _make_press_args(self) -> tuple:
        band, mat, numerics = self.band, self.dough.material, self.numerics
        # Sliding the log beyond the patch: Coulomb friction on its weight plus, where the dough
        # sticks (friction factor m), the shear m k of its contact strip, k = sigma_y / sqrt(3).
        share = (mat.table_friction, self.dough.density_kg_m3 * GRAVITY,
                 mat.table_friction_factor * self.sigma_y * self.flow_scale / math.sqrt(3.0),
                 mat.table_friction_factor > 0)  # fmt: skip
        guards = (float(numerics.max_cut_share), float(numerics.min_radius))
        return (
            numerics.radius_cap * self.dough.ball_radius_m,
            solver_args(band, mat, self.sigma_y * self.flow_scale, numerics), share, (self.dphi, guards),
            float(numerics.flat_tol),
        )  # fmt: skip

    def arc_centre(self, idx: slice) -> float:
        """The lateral position (m, lab t) the band's arc is centred on: the centroid of slices `idx`,
        per slice sum_k r^3 cos(psi) dphi / 3 over its area, weighted by A ds."""
        cs, _ = self._trig()
        i0, i1, _ = idx.indices(len(self.ds))
        # numpy's matrix-vector product and dot (its BLAS) decide these bits: they stay numpy's.
        moments = cubes(f64(self.r), i0, i1) @ cs
        t_c, weight, total = centroid_terms(moments, f64(self._area), f64(self.ds), i0, self.dphi / 3.0)
        return float(np.dot(weight, t_c) / total)

    # ------------------------------------------------------------------ rolling
    def rolling_fraction(
        self, flat: float, height: float, theta: float, force: float = 0.0, length: float = 0.0
    ) -> float:
        """Share of the hand's travel that turns the log (1 rolls, 0 drags a slab), from statics.

        The band is a belt over the dough: by the capstan law its leading span pulls up to
        exp(2 mu theta) times the trailing one, a horizontal pull P = F tanh(mu theta) / tan(theta)
        (F the band's vertical force) at the height H. Tipping the section over the edge of its flat
        against F needs flat <= 2 H tanh(mu theta) / tan(theta) (-> 2 mu H for a flat band).
        Dough is not rigid: a section stuck to the table that cannot tip still turns by plastic shear
        once P beats the shear yield force of its flat, k flat L (k = sigma_y / sqrt 3, L the contact's
        axial `length`, m), rolled as clay is between two hands; simple shear turns the material at
        half a rolling log's rate (its vorticity is half the shear rate).
        """
        mu = self.band.friction
        grip = mu if theta < 1e-6 else math.tanh(mu * theta) / math.tan(theta)
        limit = 2.0 * height * grip
        tips = _unit((limit - flat) / (TIP_RAMP * limit))
        pull, resist = force * grip, self.sigma_y * self.flow_scale / math.sqrt(3.0) * flat * length
        shears = 0.0 if pull <= 0 else SHEAR_TURN * _unit((pull - resist) / (TIP_RAMP * pull))
        return max(tips, shears)

    @keeps_interrupts
    def roll(
        self, s_band: float, z_f: float, ell: float, alpha: int, press_speed: float, roll_speed: float
    ) -> RollReport:
        """The paper's roll: press to z_f, travel +alpha*ell/2, -alpha*ell, +alpha*ell/2, release."""
        # The strips the log sticks to the table with, for this roll, and its height, from one lab frame.
        t, z = self.lab()
        self._strip = from_kernel(section.flat_widths(t, z, float(self.numerics.flat_tol)))
        height = float(z.max())
        first = self.press(s_band, z_f, ell, max(max(height - z_f, 0.0) / press_speed, 1e-3), iterations=3)
        peak = first.force if first else 0.0
        shares = [first.axial_share] if first else []
        h_near = first.near_height if first else height
        turned, substeps = 0.0, 0
        max_turn = math.radians(self.numerics.max_rotation_per_substep_deg)
        still = False  # a sub-step that neither turned nor cut the log: the rest of the roll repeats it
        for leg in (0.5 * alpha * ell, -alpha * ell, 0.5 * alpha * ell):
            left, sign = abs(leg), math.copysign(1.0, leg)
            while left > 1e-7 and not still:
                radius_roll = max(h_near / 2.0, 5e-4)
                step = min(left, max_turn * 2.0 * radius_roll)
                contact = self.press(s_band, z_f, ell, step / roll_speed)
                substeps += 1
                left -= step
                if contact is None:
                    still = True  # the band has lost the dough: nothing turns it
                    break
                shares.append(contact.axial_share)
                peak = max(peak, contact.force)
                h_near = contact.near_height
                rolls = self.rolling_fraction(
                    contact.near_flat, h_near, contact.band_theta, contact.force, contact.length
                )
                d_theta = sign * rolls * step / (2.0 * radius_roll)
                self.theta += d_theta
                turned += abs(d_theta)
                # The band slides over a slab that does not tip: once it stops cutting (and its arc has
                # settled), every further sub-step would repeat this one.
                still = rolls == 0.0 and contact.plastic.size == 0 and contact.settled
        self.settle(alpha)  # the last leg turns the log the way alpha does
        self.remesh()
        return RollReport(peak, turned, float(np.mean(shares)) if shares else 0.0, substeps)

    @keeps_interrupts
    def _potential(self, theta: float, weight: np.ndarray) -> float:
        """The log's potential energy at roll angle theta over g rho: the slices' centre heights (m)
        weighted by `weight`, their volumes A ds (m^3)."""
        # numpy's sin and dot (its BLAS) decide these bits: they stay numpy's.
        return float(np.dot(weight, section.centre_heights(f64(self.r), np.sin(self.phi + theta))))

    def settle(self, turning: float = 1.0) -> None:
        """After release gravity rolls the log to the nearest stable orientation, trying first the way
        it was `turning` (a log let go on a crest rolls on): a roll and its mirror settle alike."""
        weight = self._area * self.ds
        e0 = self._potential(self.theta, weight)
        step = math.radians(self.numerics.settle_step_deg)
        first = math.copysign(1.0, turning)
        for sign in (first, -first):
            theta, energy = self.theta, e0
            while True:
                e1 = self._potential(theta + sign * step, weight)
                if e1 >= energy - 1e-15:
                    break
                theta, energy = theta + sign * step, e1
            if theta != self.theta:
                self.theta = theta
                return

    @keeps_interrupts
    def remesh(self) -> None:
        """Back to equal slices once some are much longer than the mean, so the band keeps its
        resolution on a lengthening log. r^2 is averaged over the overlap at each angle, which moves
        the integral of A ds exactly (volume to round-off) at the cost of a little axial smoothing."""
        n = len(self.ds)
        mean = self.length / n
        if self.ds.max() < self.numerics.remesh_ratio * mean:
            return
        edges = np.concatenate([[0.0], np.cumsum(self.ds)])
        even = np.linspace(0.0, edges[-1], n + 1)
        ds = np.diff(even)
        self.r = from_kernel(section.reslice(f64(self.r), f64(self.ds), edges, even, ds))
        self.ds = ds
        self._area = self.area(self.r)
        self._s = None

    # ------------------------------------------------------------------ for rendering
    @keeps_interrupts
    def top_profiles(self, res: float, upsample: int = 4) -> tuple[np.ndarray, float]:
        """Upper surface per slice on a lateral grid: heights (n, nb) (m), and the grid's half-width.

        Each edge of a slice's boundary polygon is sampled at least every res / 2 (and `upsample`
        times), so no grid bin under a long edge stays empty: a flat, wide section has long edges,
        and holes there would render as stripes."""
        t, z = self.lab()
        t_max = float(np.abs(t).max()) + res
        return from_kernel(section.upper_profiles(t, z, float(res), int(upsample), t_max)), t_max


def cylinder_log(
    dough: DoughConfig, band: BandConfig, numerics: SimNumerics, length: float, flat: float = 0.0
) -> DoughLog:
    """A uniform log of the dough's volume and `length` (m) lying on the table, round apart from an
    optional bottom `flat` (m, chord width): a reproducible start for studies and tests."""
    log = DoughLog(dough, band, numerics, np.random.default_rng(0))
    n = len(log.ds)
    ds = np.full(n, length / n)
    radius = math.sqrt(log.volume0 / (math.pi * length))
    r = np.full(log.r.shape, radius)
    if flat > 0:
        sn = np.sin(log.phi)
        floor = -math.sqrt(max(radius**2 - (flat / 2) ** 2, 0.0))
        r = np.minimum(r, np.where(sn < -1e-6, floor / np.where(sn < -1e-6, sn, -1.0), np.inf))
    r *= math.sqrt(log.volume0 / float(np.dot(log.area(r), ds)))
    log.set_shape(r, ds)
    return log
