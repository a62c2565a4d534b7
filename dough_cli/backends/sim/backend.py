"""The simulator as a Backend: a DoughLog on a table, seen through an SR305-like depth camera."""

from __future__ import annotations

import math

import numpy as np

from ...compiled import f64, from_kernel, keeps_interrupts
from ...config import ActionBounds, DoughConfig, SimBackendConfig, WorkspaceConfig
from ...errors import ActionError, SafetyError
from ...geometry import min_area_rectangle
from ...types import DepthFrame, DoughState, RollMotion
from ..base import Lifecycle, check_action
from . import section
from .indenter import ForceSensor, indenter_force
from .physics import DoughLog
from .render import DepthRenderer, HeightField

# The paper rolls along world x, "approximately perpendicular to the length of the dough", so the
# log's axis lies along world y.
AXIS_YAW = math.pi / 2


class SimBackend(Lifecycle):
    """Embedded dough world. `reset(seed)` places a fresh hand-rolled ball; every roll goes through
    the same checks a real rig applies, then the physics, then the camera."""

    name = "sim"

    def __init__(
        self, cfg: SimBackendConfig, dough: DoughConfig | None, bounds: ActionBounds,
        workspace: WorkspaceConfig,
    ) -> None:  # fmt: skip
        self.cfg, self.dough, self.bounds, self.workspace = cfg, dough, bounds, workspace
        self._renderer: DepthRenderer | None = None
        self._log: DoughLog | None = None
        self.clock = 0.0
        self._sensor = ForceSensor(cfg.force_sensor_noise)

    # ------------------------------------------------------------------ Backend protocol
    def reset(self, seed: int) -> DepthFrame:
        dough = self._check_dough()
        physics_seed, camera_seed = np.random.SeedSequence(seed).spawn(2)
        # Separate streams: looking at the dough more often must not change what it does.
        self._rng = np.random.default_rng(physics_seed)
        self._camera_rng = np.random.default_rng(camera_seed)
        var = self.cfg.variation
        self._log = DoughLog(dough, self.cfg.band, self.cfg.numerics, self._rng, var.initial_shape_std)
        self._log.settle()  # a ball set down on the table rolls onto its most stable side first
        self._center = np.asarray(self.workspace.center, float) + self._rng.normal(0.0, var.initial_offset, 2)
        self._yaw = AXIS_YAW + self._rng.normal(0.0, math.radians(var.yaw_std_deg))
        self.clock = 0.0
        return self.observe()

    def observe(self) -> DepthFrame:
        self._started(self._log)
        return self._render().render(self.heightfield(), self._camera_rng, timestamp=self.clock)

    def execute(self, motion: RollMotion) -> DepthFrame:
        log = self._started(self._log)
        check_action(motion.action, motion.state, self.bounds)
        self._check_envelope(motion)
        var, act = self.cfg.variation, motion.action
        hand = np.array([motion.x, motion.y]) + self._rng.normal(0.0, var.placement_std, 2)
        s_band = float(self._to_local(*hand)[0])  # where the hand meets the log's axis
        z_f = motion.z_tip - self.workspace.table_z
        log.flow_scale = float(math.exp(self._rng.normal(0.0, var.flow_stress_log_std)))
        height = log.height()
        log.roll(s_band, z_f, act.ell, motion.alpha, self.cfg.press_speed, self.cfg.roll_speed)
        press = max(height - z_f, 0.0) / self.cfg.press_speed
        self.clock = self.clock + 2.0 * press + 2.0 * act.ell / self.cfg.roll_speed
        self._yaw += self._rng.normal(0.0, math.radians(var.yaw_std_deg))
        return self.observe()

    # ------------------------------------------------------------------ stiffness (paper Sec. IV-G)
    def press_indenter(self, ell: float, delta: float) -> float:
        """Force sensor reading (N) with the band pressed `delta` (m) onto the rigid 30 mm indenter."""
        self._check_open()
        if not 0.0 < ell <= self.bounds.ell_max:
            raise ActionError(f"indenter press: ell = {ell * 1e3:.1f} mm must lie in (0, ell_max]")
        radius = self.cfg.indenter_radius
        force = indenter_force(self.cfg.band, radius, ell, delta, self.cfg.numerics.min_span)
        return self._sensor.read(force)

    def palpate(self, x: float, y: float, z_tip: float, ell: float) -> DepthFrame:
        """Press the band straight down at (x, y) to fingertip height z_tip (m, world) and return the
        camera frame while it is pressed; on release the plastic part of the dent stays."""
        log = self._started(self._log)
        ws = self.workspace
        if not ws.contains(x, y):
            raise SafetyError(f"palpation point ({x:.3f}, {y:.3f}) m is outside the workspace")
        if z_tip < ws.table_z or not 0.0 < ell <= self.bounds.ell_max:
            raise ActionError("palpation: the fingertips must stay above the table and ell within ell_max")
        s_band = float(self._to_local(x, y)[0])
        z_f = z_tip - ws.table_z
        depth = max(log.height() - z_f, 0.0)
        contact = log.press(s_band, z_f, ell, max(depth / self.cfg.press_speed, 1e-3), iterations=3)
        field = self.heightfield()
        if contact is not None:
            field = self._under_band(field, s_band, contact)
        self.clock += 2.0 * depth / self.cfg.press_speed
        frame = self._render().render(field, self._camera_rng, timestamp=self.clock)
        log.settle()
        return frame

    @keeps_interrupts
    def _under_band(self, field: HeightField, s_band: float, contact) -> HeightField:
        """The surface the camera sees while the band presses: the dough, but no higher than the band
        (its arc of the contact's radius around its apex, across the band's width)."""
        s_loc, t_loc = section.grid_local((field.x0, field.y0), field.z.shape, field.res, *self._frame())
        s_loc, t_loc = from_kernel(s_loc), from_kernel(t_loc)
        under = np.abs(s_loc - s_band) <= self.cfg.band.width / 2
        r = max(contact.next_radius, 1e-4)
        # The band is centred on the log's axis (t = 0), where palpation presses the crest.
        drop = r - np.sqrt(np.maximum(r * r - np.minimum(t_loc**2, r * r), 0.0))
        band = contact.apex - drop
        z = np.where(under, np.minimum(field.z, np.maximum(band, 0.0)), field.z)
        return HeightField(z=z, x0=field.x0, y0=field.y0, res=field.res)

    def close(self) -> None:
        super().close()
        self._log = None

    # ------------------------------------------------------------------ sim only (tests, reports)
    def ground_truth(self, min_height: float = 0.0) -> DoughState:
        """The true [l, w, h, x_h, y_h] of the simulated dough, defined as perception defines them:
        l, w the minimum-area rectangle of the dough's footprint where it stands more than
        `min_height` (m) above the table, h and (x_h, y_h) its highest point (the crest of the highest
        slice; on a uniform log any point of the ridge is as high). Never for planning."""
        log = self._started(self._log)
        field = self.heightfield()
        gx, gy = field.cell_centres()
        mask = field.z > min_height
        xs, ys = np.meshgrid(gx, gy)
        length, width, _, _, _ = min_area_rectangle(np.stack([xs[mask], ys[mask]], axis=1))
        height, _, _, crest = log.dims()
        top = int(np.argmax(height))
        x, y = self._to_world(float(log.s_centers()[top]), float(crest[top]))
        return DoughState(float(length), float(width), float(height.max()), x, y)

    @keeps_interrupts
    def heightfield(self) -> HeightField:
        """The dough's upper surface on a world-aligned grid (heights above the table, m)."""
        log = self._started(self._log)
        res = self.cfg.numerics.heightmap_resolution
        prof, t_max = log.top_profiles(res)
        edges = log.s_edges()
        corners = [self._to_world(s, t) for s in (edges[0], edges[-1]) for t in (-t_max, t_max)]
        xs, ys = [c[0] for c in corners], [c[1] for c in corners]
        x0, y0 = min(xs) - res, min(ys) - res
        nx = int(math.ceil((max(xs) + res - x0) / res)) + 1
        ny = int(math.ceil((max(ys) + res - y0) / res)) + 1
        s_loc, t_loc = section.grid_local((float(x0), float(y0)), (ny, nx), float(res), *self._frame())
        z = from_kernel(section.surface_grid(prof, f64(edges), t_max, float(res), s_loc, t_loc))
        return HeightField(z=z, x0=float(x0), y0=float(y0), res=res)

    # ------------------------------------------------------------------ internals
    @keeps_interrupts
    def _to_local(self, x: float, y: float) -> tuple[float, float]:
        """World (x, y) (m) -> the log's (s along, t across)."""
        (cx, cy), yaw = self._frame()
        return section.to_local(float(x) - cx, float(y) - cy, *yaw)

    def _frame(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The log's centre (x, y) (m, world) and its yaw's (cos, sin), as the kernels take them."""
        centre = (float(self._center[0]), float(self._center[1]))
        return centre, (math.cos(self._yaw), math.sin(self._yaw))

    def _to_world(self, s: float, t: float) -> tuple[float, float]:
        ca, sa = math.cos(self._yaw), math.sin(self._yaw)
        return (float(self._center[0] + s * ca - t * sa), float(self._center[1] + s * sa + t * ca))

    def _render(self) -> DepthRenderer:
        if self._renderer is None:
            self._renderer = DepthRenderer(self.cfg.camera, self.workspace.table_z)
        return self._renderer

    def _check_envelope(self, motion: RollMotion) -> None:
        ws = self.workspace
        for x, y, z in motion.waypoints():
            if not ws.contains(x, y):
                raise SafetyError(
                    f"roll waypoint ({x:.3f}, {y:.3f}) m leaves the workspace {ws.describe()}; "
                    "re-centre the dough"
                )
            if z < ws.table_z - 1e-9 or z > ws.table_z + ws.z_clearance:
                raise SafetyError(
                    f"roll height z = {z:.4f} m is outside [table, table + {ws.z_clearance:.3f}] m"
                )
