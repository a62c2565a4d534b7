"""An SR305-like depth renderer: ray casting a tilted pinhole camera through a dough height field.

The scene is an infinite table plane at z = table_z (world frame, z up) with the dough on top, given
as a height field. Every pixel's ray is cast exactly through the bilinear height-field surface, so
occlusion is right: the table behind the dough is hidden and the camera sees the dough's near side.
The sensor model on top of the geometry follows the SR305 (Z16, 0.125 mm depth unit):

- depth is z along the optical axis, with Gaussian noise of std `noise_std * (depth / 0.5 m)^2`
  (structured light: the error grows with the square of the distance);
- quantised to `depth_scale` into uint16, 0 = no depth;
- no depth where the surface is steeper than `edge_invalid_slope` (the SR305 drops the steep flanks
  of objects), outside [min_range, max_range], and at a random `invalid_fraction` of the pixels.

Speed: what is fixed for a camera (rays, the table's depth and noise level) is computed once; a frame
only marches the rays that can meet the dough, each until it hits.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

from ...compiled import jit, keeps_interrupts
from ...config.camera import CameraConfig
from ...errors import ConfigError
from ...perception.camera import intrinsics, invert_rigid, pixel_rays, project, transform, world_from_camera
from ...types import DepthFrame
from .march import bracket, enter_box, refine

_UINT16_MAX = 65535
# Noise comes from a table of the 2^16 equiprobable quantiles of N(0, 1), indexed by random uint16:
# five times faster than drawing float normals, exact to 1.5e-5 sigma in the body, tails cut at 4.3 sigma.
_NOISE_LEVELS = 65536
_RAW_QUARTERS = sys.byteorder == "little" and _NOISE_LEVELS == 1 << 16  # see _noise_levels
_CULL_BLOCK_CELLS = 4  # blocks of cells whose projected boxes select the rays worth casting


@dataclass(frozen=True, eq=False)
class HeightField:
    """The dough's upper surface on a regular grid, axis-aligned with the world.

    z: shape (ny, nx), height of the surface above the table (m), 0 where there is no dough; rows go
       along +y, columns along +x. Between cell centres the surface is bilinear; outside the grid, 0.
    x0, y0: world x, y (m) of the centre of cell [0, 0].
    res: cell size (m).
    """

    z: np.ndarray
    x0: float
    y0: float
    res: float

    def __post_init__(self) -> None:
        z = np.asarray(self.z, dtype=float)
        if z.ndim != 2 or z.size == 0:
            raise ValueError(f"HeightField.z must be a non-empty 2-D array, got shape {z.shape}")
        if not self.res > 0:
            raise ValueError(f"HeightField.res must be positive, got {self.res}")
        if not np.isfinite(z).all() or (z < 0).any():
            raise ValueError("HeightField.z must be finite and >= 0 (heights above the table, m)")
        object.__setattr__(self, "z", z)

    @classmethod
    def from_function(
        cls, height: Callable[[np.ndarray, np.ndarray], np.ndarray], x_range: tuple[float, float],
        y_range: tuple[float, float], res: float,
    ) -> HeightField:  # fmt: skip
        """Sample `height(x, y)` (world m -> m above the table; NaN or negative = no dough) at the
        cell centres of a grid covering `x_range` x `y_range`."""
        xs = np.arange(x_range[0], x_range[1] + 0.5 * res, res)
        ys = np.arange(y_range[0], y_range[1] + 0.5 * res, res)
        gx, gy = np.meshgrid(xs, ys)
        z = np.nan_to_num(np.asarray(height(gx, gy), dtype=float), nan=0.0)
        return cls(z=np.clip(z, 0.0, None), x0=float(xs[0]), y0=float(ys[0]), res=float(res))

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World x of the columns (nx,) and y of the rows (ny,), metres."""
        ny, nx = self.z.shape
        return self.x0 + self.res * np.arange(nx), self.y0 + self.res * np.arange(ny)


class DepthRenderer:
    """Renders depth frames of `camera` looking at a table at height `table_z` (m) with dough on it."""

    def __init__(self, camera: CameraConfig, table_z: float):
        self.camera = camera
        self.table_z = float(table_z)
        self.intrinsics = intrinsics(camera)
        self.world_from_camera = world_from_camera(camera)
        self._camera_from_world = invert_rigid(self.world_from_camera)
        if camera.max_range / camera.depth_scale > _UINT16_MAX:
            raise ConfigError(
                f"camera.max_range = {camera.max_range} m does not fit uint16 at depth_scale = "
                f"{camera.depth_scale} m; lower max_range or raise depth_scale"
            )
        self._origin = self.world_from_camera[:3, 3].copy()
        rays = pixel_rays(self.intrinsics) @ self.world_from_camera[:3, :3].T
        self._rays = np.ascontiguousarray(rays)  # (H, W, 3) world directions, camera z = 1
        with np.errstate(divide="ignore", invalid="ignore"):
            t_table = (self.table_z - self._origin[2]) / rays[:, :, 2]
        t_table[~(t_table > 0) | ~np.isfinite(t_table)] = np.inf
        self._table_depth = t_table.astype(np.float32)
        self._noise_coef = np.float32(camera.noise_std / 0.5**2)
        seen = np.where(np.isfinite(t_table), t_table, 0.0)
        self._table_std = (self._noise_coef * seen**2).astype(np.float32)
        self._quantiles = ndtri((np.arange(_NOISE_LEVELS) + 0.5) / _NOISE_LEVELS).astype(np.float32)

    @property
    def table_depth(self) -> np.ndarray:
        """Shape (H, W) float32: the noiseless depth of the bare table (m); inf where not seen."""
        return self._table_depth.copy()

    @keeps_interrupts
    def render(
        self, field: HeightField | None, rng: np.random.Generator, timestamp: float = 0.0
    ) -> DepthFrame:
        """One depth frame of the table with `field` on it (None: the bare table). Same rng state,
        same frame, byte for byte."""
        cam = self.camera
        hits = self._cast(field) if field is not None else None
        levels = _noise_levels(rng, self._table_depth.size)
        pix, hit_depth, steep = hits if hits is not None else (_NO_PIXELS, _NO_DEPTHS, _NO_STEEP)
        raw = _sensor_raw(
            levels, self._quantiles, self._table_std.ravel(), self._table_depth.ravel(), pix, hit_depth,
            steep, self._noise_coef,
            *(np.float32(x) for x in (cam.min_range, cam.max_range, 1.0 / cam.depth_scale)),
        ).reshape(self._table_depth.shape)  # fmt: skip
        n_drop = rng.binomial(raw.size, cam.invalid_fraction) if cam.invalid_fraction > 0 else 0
        if n_drop:
            raw.flat[rng.integers(0, raw.size, size=n_drop)] = 0
        return DepthFrame(
            raw, float(cam.depth_scale), self.intrinsics, self.world_from_camera.copy(), float(timestamp)
        )

    def _cast(self, field: HeightField) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Rays that meet the dough: flat pixel indices (K,), depth (K,) float32 in m, and whether
        the surface there is too steep to return depth (K,) bool. None if no ray meets it."""
        # Cropped to the dough with one cell around it (zero: the grid's own cells, or past its edge),
        # so that every ray enters and leaves at height 0.
        z, padded, block_max, z_top, row0, col0 = _crop(field.z)
        if z.size == 0:
            return None
        res = field.res
        x_a = field.x0 + (col0 - 1) * res
        y_a = field.y0 + (row0 - 1) * res
        ny, nx = z.shape
        x_b, y_b = x_a + (nx - 1) * res, y_a + (ny - 1) * res
        z_top = float(z_top)

        pix = self._candidate_pixels(block_max, x_a, y_a, res, nx, ny)
        if pix.size == 0:
            return None
        rays = self._rays.reshape(-1, 3)[pix]
        ox, oy, oz = self._origin
        # Ray in grid units: column gx, row gy, height above the table gh, as functions of t.
        box = (self.table_z + z_top - oz, self.table_z - oz, x_a - ox, x_b - ox, y_a - oy, y_b - oy)
        grid = ((ox - x_a) / res, (oy - y_a) / res, oz - self.table_z, res)
        kept, t_in, dt, sx, sy, dz, samples = enter_box(rays, *box, *grid)
        if kept.size == 0:
            return None
        bracketed = bracket(padded, *samples)
        slope = self.camera.edge_invalid_slope
        found, depth, steep = refine(z, *bracketed, t_in, dt, sx, sy, dz, *grid, slope)
        return pix[kept[found]], depth, steep

    def _candidate_pixels(self, block_max, x_a, y_a, res, nx, ny) -> np.ndarray:
        """Flat indices of the pixels whose rays cross the 3-D box of at least one block holding
        dough: the union of the boxes' projected bounding rectangles (`_covered_pixels`)."""
        intr = self.intrinsics
        corners = _block_corners(block_max, float(x_a), float(y_a), float(res), nx, ny, self.table_z)
        cam = transform(self._camera_from_world, corners)
        if (cam[:, 2] <= 1e-6).any():  # dough behind or beside the camera: no shortcut
            return np.arange(intr.width * intr.height)
        u, v, _ = project(cam, intr)
        return _covered_pixels(u.reshape(-1, 8), v.reshape(-1, 8), intr.width, intr.height)


def _noise_levels(rng: np.random.Generator, size: int) -> np.ndarray:
    """rng.integers(0, 2^16, size, dtype=np.uint16), and the same draws after it, twice as fast where
    that is exact. numpy draws them from 32-bit halves, two 16-bit integers each, low bits first; a
    PCG64 gives a 64-bit output's low half, keeps its high half back for the next 32-bit draw, and
    gives that kept half first. So the integers are the little-endian 16-bit quarters of the next
    size / 4 raw outputs, after the kept half where there is one (the last output's high half is
    then kept back in turn)."""
    bits = rng.bit_generator
    if not (_RAW_QUARTERS and type(bits) is np.random.PCG64 and size % 4 == 0):
        return rng.integers(0, _NOISE_LEVELS, size=size, dtype=np.uint16)
    state = bits.state
    raw = bits.random_raw(size // 4)
    if not state["has_uint32"]:
        return raw.view(np.uint16)
    kept = np.array([state["uinteger"]], dtype=np.uint32).view(np.uint16)
    state = bits.state
    state["uinteger"] = int(raw[-1] >> np.uint64(32))  # has_uint32 stays set
    bits.state = state
    return np.concatenate([kept, raw.view(np.uint16)[:-2]])


@jit
def _covered_pixels(u, v, width, height):
    """Flat indices, row-major, of the pixels of a width x height image inside at least one of the
    bounding rectangles of B projected boxes (u, v: (B, 8) pixel coordinates of their corners),
    each widened to whole pixels and one more: columns floor(min u) .. ceil(max u), rows likewise.
    Each row of the rectangles' span gets +1 where a rectangle starts and -1 past its end; the
    running sum along the row is then the number of rectangles covering a pixel."""
    boxes = u.shape[0]
    u0, u1 = np.empty(boxes, np.intp), np.empty(boxes, np.intp)
    v0, v1 = np.empty(boxes, np.intp), np.empty(boxes, np.intp)
    for b in range(boxes):
        u0[b] = min(max(np.intp(np.floor(u[b].min())), 0), width)
        u1[b] = min(max(np.intp(np.ceil(u[b].max())) + 1, 0), width)
        v0[b] = min(max(np.intp(np.floor(v[b].min())), 0), height)
        v1[b] = min(max(np.intp(np.ceil(v[b].max())) + 1, 0), height)
    inside = (u0 < u1) & (v0 < v1)
    if not inside.any():
        return np.empty(0, np.intp)
    u0, u1, v0, v1 = u0[inside], u1[inside], v0[inside], v1[inside]
    cu, cv = u0.min(), v0.min()
    rows, cols = v1.max() - cv, u1.max() - cu
    marks = np.zeros((rows, cols + 1), np.int32)
    for b in range(u0.size):
        for r in range(v0[b] - cv, v1[b] - cv):
            marks[r, u0[b] - cu] += 1
            marks[r, u1[b] - cu] -= 1
    out = np.empty(rows * cols, np.intp)
    n = 0
    for r in range(rows):
        covering = 0
        for c in range(cols):
            covering += marks[r, c]
            if covering > 0:
                out[n] = (r + cv) * width + c + cu
                n += 1
    return out[:n].copy()


@jit
def _block_corners(block_max, x_a, y_a, res, nx, ny, table_z):
    """The 8 corners (B 8, 3) (world m) of the 3-D box of each block holding dough (block_max > 0,
    row-major): x from the block's first cell to its last (the grid's last at its edge), likewise
    y, z from the table to its highest point; corner k at x_hi if k & 4, y_hi if k & 2, top if k & 1.
    Each coordinate as numpy gives it: the cell index times the block (integers), times res, plus
    the grid's origin."""
    b = _CULL_BLOCK_CELLS
    blocks = np.flatnonzero(block_max.ravel() > 0)
    corners = np.empty((blocks.size * 8, 3))
    for j in range(blocks.size):
        by, bx = blocks[j] // block_max.shape[1], blocks[j] % block_max.shape[1]
        xs = (x_a + bx * b * res, x_a + min((bx + 1) * b, nx - 1) * res)
        ys = (y_a + by * b * res, y_a + min((by + 1) * b, ny - 1) * res)
        zs = (table_z, table_z + np.float64(block_max[by, bx]))
        for k in range(8):
            corners[8 * j + k, 0] = xs[k >> 2]
            corners[8 * j + k, 1] = ys[(k >> 1) & 1]
            corners[8 * j + k, 2] = zs[k & 1]
    return corners


_NO_PIXELS, _NO_DEPTHS, _NO_STEEP = np.empty(0, np.intp), np.empty(0, np.float32), np.empty(0, bool)


@jit
def _sensor_raw(levels, quantiles, table_std, table_depth, pix, hit_depth, steep, noise_coef, lo, hi,
                per_unit):  # fmt: skip
    """The sensor's uint16 frame, flat (H W,): the true depth (the table's, table_depth; at the
    pixels `pix` that see dough, hit_depth) plus N(0, 1) quantile x std (noise_coef depth^2 where
    dough is seen, table_std elsewhere), 0 outside [lo, hi] (m), else rounded to `per_unit` depth
    units per metre; all in float32, in the order the operations are written; 0 where `steep`
    (per pixel of pix). levels: (H W,) uint16 indices into `quantiles`. Every pixel gets the table's
    value first and the dough's pixels theirs after, in one pass each: a pixel's value depends on
    nothing else."""
    raw = np.empty(levels.size, np.uint16)
    for i in range(levels.size):
        raw[i] = _code(quantiles[levels[i]] * table_std[i] + table_depth[i], lo, hi, per_unit)
    for j in range(pix.size):
        d = hit_depth[j]
        p = pix[j]
        raw[p] = 0 if steep[j] else _code(quantiles[levels[p]] * (noise_coef * d * d) + d, lo, hi, per_unit)
    return raw


@jit
def _code(d, lo, hi, per_unit):
    """The uint16 code of depth d (float32, m): 0 outside [lo, hi], else d rounded to the nearest of
    `per_unit` units per metre (truncating d per_unit + 0.5)."""
    return np.uint16(0) if not d >= lo or d > hi else np.uint16(d * per_unit + np.float32(0.5))


@jit
def _crop(field):
    """The dough's heights (float64 field) in float32 from a cell before its first row and column
    with a height > 0 to one after its last (the field's own cells, signed zeros kept; 0 past its
    edge), the same with a zero row and column more (the march's cells past the edge), the highest
    surface point of each block of _CULL_BLOCK_CELLS^2 cell squares (block (I, J) spans the cells
    b I .. b I + b each way), the highest height, the first row and column (empty: no dough)."""
    r_lo, r_hi, c_lo, c_hi = field.shape[0], -1, field.shape[1], -1
    for r in range(field.shape[0]):
        for c in range(field.shape[1]):
            if field[r, c] > 0:
                r_lo, r_hi, c_lo, c_hi = min(r_lo, r), max(r_hi, r), min(c_lo, c), max(c_hi, c)
    if r_hi < 0:
        empty = np.zeros((0, 0), np.float32)
        return empty, empty, empty, np.float32(0), 0, 0
    ny, nx = r_hi - r_lo + 3, c_hi - c_lo + 3
    padded = np.zeros((ny + 1, nx + 1), np.float32)
    for i in range(ny):
        r = r_lo - 1 + i
        if 0 <= r < field.shape[0]:
            for j in range(nx):
                c = c_lo - 1 + j
                if 0 <= c < field.shape[1]:
                    padded[i, j] = np.float32(field[r, c])
    z = padded[:ny, :nx].copy()
    b = _CULL_BLOCK_CELLS
    blocks = np.zeros((-(-(ny - 1) // b), -(-(nx - 1) // b)), np.float32)
    for bi in range(blocks.shape[0]):
        for bj in range(blocks.shape[1]):
            top = np.float32(0)
            for i in range(b * bi, min(b * bi + b, ny - 1) + 1):
                for j in range(b * bj, min(b * bj + b, nx - 1) + 1):
                    top = max(top, z[i, j])
            blocks[bi, bj] = top
    return z, padded, blocks, z.max(), r_lo, c_lo
