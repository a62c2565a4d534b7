"""Every compiled kernel of the simulator and of perception loaded before the first roll needs it.

The kernels are cached on disk (dough_cli.compiled.jit): a new process loads them in about a
quarter of a second instead of compiling them again (several seconds); editing a kernel's module
invalidates its cache. `make install` calls `warm_up` so that the first `dough` commands (three at
once in `make figures`) do not each compile them.
"""

from __future__ import annotations

import time

import numpy as np

from ...compiled import f64
from ...config import BandConfig, DoughConfig, SimNumerics
from ...config.camera import CameraConfig
from ...perception.features import Perceiver
from . import section
from .indenter import indenter_force
from .physics import cylinder_log
from .render import DepthRenderer, HeightField


def warm_up() -> float:
    """Load (or compile) every kernel on a small log, through the calls a roll, a frame and the
    indenter make, so that each is compiled for the argument types they pass; returns the seconds
    it took."""
    start = time.perf_counter()
    band, numerics = BandConfig(), SimNumerics(n_slices=16, n_angles=16)
    log = cylinder_log(DoughConfig(name="warm-up", water_g=0.0), band, numerics, 0.06)
    _, _, height, s_h, _ = log.local_state()
    log.roll(s_h, 0.4 * height, 0.06, 1, 0.01, 0.03)  # deep enough to cut
    edges = np.linspace(0.0, log.length, len(log.ds) + 1)  # remesh's, which this roll may not reach
    section.reslice(log.r, log.ds, edges, edges, np.diff(edges))
    prof, t_max = log.top_profiles(1e-3)
    # The backend's sampling of the surface onto the world grid, as heightfield and palpation call it.
    origin, centre, yaw = (-0.01, -0.04), (0.0, 0.0), (0.0, 1.0)
    s_loc, t_loc = section.grid_local(origin, (4, 4), 1e-3, centre, yaw)
    section.surface_grid(prof, f64(log.s_edges()), t_max, 1e-3, s_loc, t_loc)
    section.to_local(0.0, 0.0, *yaw)
    indenter_force(band, 0.015, 0.06, 0.002, numerics.min_span)
    camera = CameraConfig()
    # A 4 cm dome: the rays, the noise, and perception's pixel groups and highest window.
    r = np.hypot(*np.meshgrid(np.arange(-20, 21), np.arange(-20, 21))) * 1e-3
    x0, y0 = camera.look_at[0] - 0.02, camera.look_at[1] - 0.02
    dome = HeightField(z=np.sqrt(np.clip(0.02**2 - r**2, 0.0, None)), x0=x0, y0=y0, res=1e-3)
    Perceiver()(DepthRenderer(camera, camera.look_at[2]).render(dome, np.random.default_rng(0)))
    return time.perf_counter() - start
