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

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtri

from ...compiled import jit, keeps_interrupts
from ...config.camera import CameraConfig
from ...errors import ConfigError
from ...perception.camera import intrinsics, invert_rigid, pixel_rays, project, transform, world_from_camera
from ...types import DepthFrame

_UINT16_MAX = 65535
# Noise comes from a table of the 2^16 equiprobable quantiles of N(0, 1), indexed by random uint16:
# five times faster than drawing float normals, exact to 1.5e-5 sigma in the body, tails cut at 4.3 sigma.
_NOISE_LEVELS = 65536
_MARCH_STEP_CELLS = 0.5  # horizontal spacing of samples along a ray, in height-field cells
_CULL_BLOCK_CELLS = 4  # blocks of cells whose projected boxes select the rays worth casting
_REFINE_STEPS = 2  # regula-falsi steps on the bilinear surface after the bracket is found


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
        levels = rng.integers(0, _NOISE_LEVELS, size=self._table_depth.size, dtype=np.uint16)
        pix, hit_depth, steep = hits if hits is not None else (_NO_PIXELS, _NO_DEPTHS, _NO_STEEP)
        raw = _sensor_raw(
            levels, self._quantiles, self._table_std.ravel(), self._table_depth.ravel(), pix, hit_depth,
            self._noise_coef, *(np.float32(x) for x in (cam.min_range, cam.max_range, 1.0 / cam.depth_scale)),
        ).reshape(self._table_depth.shape)  # fmt: skip
        raw.flat[pix[steep]] = 0
        n_drop = rng.binomial(raw.size, cam.invalid_fraction) if cam.invalid_fraction > 0 else 0
        if n_drop:
            raw.flat[rng.integers(0, raw.size, size=n_drop)] = 0
        return DepthFrame(
            raw, float(cam.depth_scale), self.intrinsics, self.world_from_camera.copy(), float(timestamp)
        )

    def _cast(self, field: HeightField) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Rays that meet the dough: flat pixel indices (K,), depth (K,) float32 in m, and whether
        the surface there is too steep to return depth (K,) bool. None if no ray meets it."""
        occupied = field.z > 0
        if not occupied.any():
            return None
        rows = np.flatnonzero(occupied.any(axis=1))
        cols = np.flatnonzero(occupied.any(axis=0))
        # Crop to the dough with one zero cell around it, so every ray enters and leaves at height 0.
        padded = np.pad(field.z, 1)
        z = np.ascontiguousarray(padded[rows[0] : rows[-1] + 3, cols[0] : cols[-1] + 3], dtype=np.float32)
        res = field.res
        x_a = field.x0 + (cols[0] - 1) * res
        y_a = field.y0 + (rows[0] - 1) * res
        ny, nx = z.shape
        x_b, y_b = x_a + (nx - 1) * res, y_a + (ny - 1) * res
        z_top = float(z.max())
        block_max = _block_max(z)

        pix = self._candidate_pixels(block_max, x_a, y_a, res, nx, ny)
        if pix.size == 0:
            return None
        rays = self._rays.reshape(-1, 3)[pix]
        ox, oy, oz = self._origin
        dx, dy, dz = rays[:, 0], rays[:, 1], rays[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t_in = np.maximum((self.table_z + z_top - oz) / dz, 0.0)
            t_out = (self.table_z - oz) / dz
            for o, d, lo, hi in ((ox, dx, x_a, x_b), (oy, dy, y_a, y_b)):
                t1, t2 = (lo - o) / d, (hi - o) / d
                t_in = np.fmax(t_in, np.fmin(t1, t2))
                t_out = np.fmin(t_out, np.fmax(t1, t2))
        keep = (dz < 0) & (t_in < t_out)

        if not keep.any():
            return None
        # Ray in grid units: column gx, row gy, height above the table gh, as functions of t.
        gx0, gy0 = (ox - x_a) / res, (oy - y_a) / res
        sx, sy = dx[keep] / res, dy[keep] / res
        pix, dz, t_in, t_out = pix[keep], dz[keep], t_in[keep], t_out[keep]
        t_hit, slope = _march(z, t_in, t_out, gx0, gy0, sx, sy, oz - self.table_z, dz)
        found = np.isfinite(t_hit)
        steep = slope[found] / res > self.camera.edge_invalid_slope
        return pix[found], t_hit[found].astype(np.float32), steep

    def _candidate_pixels(self, block_max, x_a, y_a, res, nx, ny) -> np.ndarray:
        """Flat indices of the pixels whose rays cross the 3-D box of at least one block holding
        dough: the union of the boxes' projected bounding rectangles, drawn with a summed-area trick."""
        intr = self.intrinsics
        b = _CULL_BLOCK_CELLS
        by, bx = np.nonzero(block_max > 0)
        x_lo, x_hi = x_a + bx * b * res, x_a + np.minimum((bx + 1) * b, nx - 1) * res
        y_lo, y_hi = y_a + by * b * res, y_a + np.minimum((by + 1) * b, ny - 1) * res
        top = self.table_z + block_max[by, bx].astype(float)
        corners = np.empty((bx.size, 8, 3))
        for i, (xs, ys, zs) in enumerate(
            (xs, ys, zs) for xs in (x_lo, x_hi) for ys in (y_lo, y_hi) for zs in (self.table_z, top)
        ):
            corners[:, i, 0], corners[:, i, 1], corners[:, i, 2] = xs, ys, zs
        cam = transform(self._camera_from_world, corners.reshape(-1, 3))
        if (cam[:, 2] <= 1e-6).any():  # dough behind or beside the camera: no shortcut
            return np.arange(intr.width * intr.height)
        u, v, _ = project(cam, intr)
        u, v = u.reshape(-1, 8), v.reshape(-1, 8)
        u0 = np.clip(np.floor(u.min(axis=1)).astype(np.intp), 0, intr.width)
        u1 = np.clip(np.ceil(u.max(axis=1)).astype(np.intp) + 1, 0, intr.width)
        v0 = np.clip(np.floor(v.min(axis=1)).astype(np.intp), 0, intr.height)
        v1 = np.clip(np.ceil(v.max(axis=1)).astype(np.intp) + 1, 0, intr.height)
        inside = (u0 < u1) & (v0 < v1)
        if not inside.any():
            return np.empty(0, dtype=np.intp)
        u0, u1, v0, v1 = u0[inside], u1[inside], v0[inside], v1[inside]
        cu, cv = u0.min(), v0.min()
        shape = (v1.max() - cv + 1, u1.max() - cu + 1)
        # +1 at each rectangle's top-left and bottom-right, -1 at the other two corners; the 2-D
        # running sum is then the number of rectangles covering each pixel.
        rectangle_corners = ((v0, u0), (v1, u1), (v0, u1), (v1, u0))
        corner_idx = np.concatenate([(v - cv) * shape[1] + (u - cu) for v, u in rectangle_corners])
        sign = np.repeat(np.array([1.0, 1.0, -1.0, -1.0]), u0.size)
        marks = np.bincount(corner_idx, weights=sign, minlength=shape[0] * shape[1]).reshape(shape)
        covered = np.cumsum(np.cumsum(marks, axis=0), axis=1)[:-1, :-1] > 0.5
        rr, cc = np.nonzero(covered)
        return (rr + cv) * intr.width + (cc + cu)


_NO_PIXELS, _NO_DEPTHS, _NO_STEEP = np.empty(0, np.intp), np.empty(0, np.float32), np.empty(0, bool)


@jit
def _sensor_raw(levels, quantiles, table_std, table_depth, pix, hit_depth, noise_coef, lo, hi, per_unit):
    """The sensor's uint16 frame, flat (H W,): the true depth (the table's, table_depth; at the
    pixels `pix` that see dough, hit_depth) plus N(0, 1) quantile x std (noise_coef depth^2 where
    dough is seen, table_std elsewhere), 0 outside [lo, hi] (m), else rounded to `per_unit` depth
    units per metre; all in float32, in the order the operations are written. levels: (H W,) uint16
    indices into `quantiles`."""
    depth = np.empty(levels.size, np.float32)
    for i in range(levels.size):
        depth[i] = quantiles[levels[i]] * table_std[i] + table_depth[i]
    for j in range(pix.size):
        d = hit_depth[j]
        depth[pix[j]] = quantiles[levels[pix[j]]] * (noise_coef * d * d) + d
    raw = np.empty(levels.size, np.uint16)
    half = np.float32(0.5)  # round to the nearest depth unit when truncating below
    for i in range(levels.size):
        d = depth[i]
        raw[i] = 0 if not d >= lo or d > hi else np.uint16(d * per_unit + half)
    return raw


def _block_max(z: np.ndarray) -> np.ndarray:
    """Highest bilinear surface point in each block of _CULL_BLOCK_CELLS^2 cell squares: block
    (I, J) holds the squares between cell centres (i, j) and (i + 1, j + 1) with i // b = I,
    j // b = J, so it spans the cells b I .. b I + b (strided maxima: a reshape-max is 15x slower)."""
    b = _CULL_BLOCK_CELLS
    ny, nx = z.shape[0] - 1, z.shape[1] - 1
    nby, nbx = -(-ny // b), -(-nx // b)
    padded = np.zeros((nby * b + 1, nbx * b + 1), dtype=np.float32)
    padded[: ny + 1, : nx + 1] = z
    rows = padded[0 : nby * b : b].copy()
    for i in range(1, b + 1):
        np.maximum(rows, padded[i::b][:nby], out=rows)
    out = rows[:, 0 : nbx * b : b].copy()
    for i in range(1, b + 1):
        np.maximum(out, rows[:, i::b][:, :nbx], out=out)
    return out


def _bilinear(zf: np.ndarray, nx: int, ny: int, gx: np.ndarray, gy: np.ndarray, with_slope: bool = False):
    """Bilinear surface height at grid coordinates (gx, gy); optionally its slope |grad z| in
    height per cell (divide by res for m/m)."""
    ix = np.clip(np.floor(gx).astype(np.intp), 0, nx - 2)
    iy = np.clip(np.floor(gy).astype(np.intp), 0, ny - 2)
    fx = gx - ix
    fy = gy - iy
    i00 = iy * nx + ix
    z00, z10 = zf[i00], zf[i00 + 1]
    z01, z11 = zf[i00 + nx], zf[i00 + nx + 1]
    near = z00 + (z10 - z00) * fx
    far = z01 + (z11 - z01) * fx
    height = near + (far - near) * fy
    if not with_slope:
        return height
    gradx = (z10 - z00) * (1 - fy) + (z11 - z01) * fy
    grady = far - near
    return height, np.hypot(gradx, grady)


def _march(z, t_in, t_out, gx0, gy0, sx, sy, gh0, dz) -> tuple[np.ndarray, np.ndarray]:
    """First crossing of each ray with the surface in [t_in, t_out]: t (NaN where the ray reaches
    the table) and the surface slope there (m per cell).

    Samples at most half a cell apart, in float32, compiled: a ray stops at its first sample below
    the surface or at t_out. Each bracket is then refined in float64 on the exact bilinear surface."""
    ny, nx = z.shape
    padded = np.zeros((ny + 1, nx + 1), dtype=np.float32)  # zero past the grid's edge
    padded[:ny, :nx] = z
    f32 = np.float32
    n = np.maximum(np.ceil((t_out - t_in) * np.hypot(sx, sy) / _MARCH_STEP_CELLS).astype(np.intp) + 1, 2)
    dt = (t_out - t_in) / (n - 1)
    # Sample k of a ray sits at grid (gx_a + k gx_d, gy_a + k gy_d), height gh_a + k gh_d.
    gx_a, gx_d = (gx0 + t_in * sx).astype(f32), (dt * sx).astype(f32)
    gy_a, gy_d = (gy0 + t_in * sy).astype(f32), (dt * sy).astype(f32)
    gh_a, gh_d = (gh0 + t_in * dz).astype(f32), (dt * dz).astype(f32)
    hit, k_hit, f_lo, f_hi = _bracket(padded, gx_a, gx_d, gy_a, gy_d, gh_a, gh_d, n)
    t_hit = np.full(t_in.size, np.nan)
    found = np.flatnonzero(hit)
    slope = np.zeros(t_in.size)
    if found.size:
        k = k_hit[found]
        t_up = t_in[found] + dt[found] * np.maximum(k - 1, 0)
        t_down = t_in[found] + dt[found] * k
        bracket = (t_up, t_down, np.where(k > 0, f_lo[found], 0.0), f_hi[found])
        th = _regula_falsi(z.ravel(), nx, ny, *bracket, gx0, gy0, gh0, sx[found], sy[found], dz[found])
        t_hit[found] = th
        gx, gy = gx0 + th * sx[found], gy0 + th * sy[found]
        _, slope[found] = _bilinear(z.ravel(), nx, ny, gx, gy, with_slope=True)
    return t_hit, slope


@jit
def _bracket(padded, gx_a, gx_d, gy_a, gy_d, gh_a, gh_d, n):
    """March each ray i over its samples k = 0 .. n_i - 1, at grid (gx_a + k gx_d, gy_a + k gy_d) and
    height gh_a + k gh_d (float32, (R,) each), to the first sample below the bilinear surface of
    `padded` ((ny + 1, nx + 1) float32: the grid's heights, zero in its last row and column). A
    sample's cell is its flat index row nx + column, one below zero counting from the end of the
    ny nx cells, as numpy's indexing does. Returns per ray whether it hit, the hit sample, the ray's
    height above the surface at the sample before it (inf for the first) and at the hit (float32)."""
    rays = gx_a.size
    hit, k_hit = np.zeros(rays, np.bool_), np.zeros(rays, np.intp)
    f_lo, f_hi = np.zeros(rays, np.float32), np.zeros(rays, np.float32)
    ny, nx = padded.shape[0] - 1, padded.shape[1] - 1
    cells = ny * nx
    for i in range(rays):
        f_prev = np.float32(np.inf)
        for k_int in range(n[i]):
            k = np.float32(k_int)
            gx, gy = gx_a[i] + gx_d[i] * k, gy_a[i] + gy_d[i] * k
            x_floor, y_floor = np.floor(gx), np.floor(gy)
            cell = np.intp(y_floor) * nx + np.intp(x_floor)
            if cell < 0:
                cell += cells
            row, col = cell // nx, cell % nx
            z00, z01 = padded[row, col], padded[row, col + 1]
            z10, z11 = padded[row + 1, col], padded[row + 1, col + 1]
            gx, gy = gx - x_floor, gy - y_floor
            near = z00 + (z01 - z00) * gx
            far = z10 + (z11 - z10) * gx
            f = gh_a[i] + gh_d[i] * k
            f -= near + (far - near) * gy
            if f < 0:
                hit[i], k_hit[i], f_lo[i], f_hi[i] = True, k_int, f_prev, f
                break
            f_prev = f
    return hit, k_hit, f_lo, f_hi


def _regula_falsi(zf, nx, ny, t_lo, t_hi, f_lo, f_hi, gx0, gy0, gh0, sx, sy, dz) -> np.ndarray:
    """Refine crossings bracketed by f(t_lo) >= 0 > f(t_hi) on the exact bilinear surface."""
    t_lo, t_hi, f_lo, f_hi = (np.asarray(a, dtype=float) for a in (t_lo, t_hi, f_lo, f_hi))

    def secant(t_lo, t_hi, f_lo, f_hi):
        gap = f_lo - f_hi
        return t_lo + (t_hi - t_lo) * np.divide(f_lo, gap, out=np.zeros_like(gap), where=gap > 0)

    for _ in range(_REFINE_STEPS):
        t_mid = secant(t_lo, t_hi, f_lo, f_hi)
        f_mid = (gh0 + t_mid * dz) - _bilinear(zf, nx, ny, gx0 + t_mid * sx, gy0 + t_mid * sy)
        above = f_mid >= 0
        t_lo, f_lo = np.where(above, t_mid, t_lo), np.where(above, f_mid, f_lo)
        t_hi, f_hi = np.where(above, t_hi, t_mid), np.where(above, f_hi, f_mid)
    return secant(t_lo, t_hi, f_lo, f_hi)
