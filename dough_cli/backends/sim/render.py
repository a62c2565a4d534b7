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

_UINT16_MAX = 65535
# Noise comes from a table of the 2^16 equiprobable quantiles of N(0, 1), indexed by random uint16:
# five times faster than drawing float normals, exact to 1.5e-5 sigma in the body, tails cut at 4.3 sigma.
_NOISE_LEVELS = 65536
_RAW_QUARTERS = sys.byteorder == "little" and _NOISE_LEVELS == 1 << 16  # see _noise_levels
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
        occupied = field.z > 0
        if not occupied.any():
            return None
        rows = np.flatnonzero(occupied.any(axis=1))
        cols = np.flatnonzero(occupied.any(axis=0))
        # Crop to the dough with one cell around it (zero: the grid's own cells, or past its edge), so
        # every ray enters and leaves at height 0.
        r0, r1 = max(rows[0] - 1, 0), min(rows[-1] + 2, field.z.shape[0])
        c0, c1 = max(cols[0] - 1, 0), min(cols[-1] + 2, field.z.shape[1])
        z = np.zeros((rows[-1] - rows[0] + 3, cols[-1] - cols[0] + 3), dtype=np.float32)
        z[r0 - rows[0] + 1 : r1 - rows[0] + 1, c0 - cols[0] + 1 : c1 - cols[0] + 1] = field.z[r0:r1, c0:c1]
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
        # Ray in grid units: column gx, row gy, height above the table gh, as functions of t.
        box = (self.table_z + z_top - oz, self.table_z - oz, x_a - ox, x_b - ox, y_a - oy, y_b - oy)
        grid = ((ox - x_a) / res, (oy - y_a) / res, oz - self.table_z, res)
        kept, t_in, dt, sx, sy, dz, march = _enter_box(rays, *box, *grid)
        if kept.size == 0:
            return None
        padded = np.zeros((ny + 1, nx + 1), dtype=np.float32)  # zero past the grid's edge
        padded[:ny, :nx] = z
        bracket = _bracket(padded, *march)
        slope = self.camera.edge_invalid_slope
        found, depth, steep = _refine(z, *bracket, t_in, dt, sx, sy, dz, *grid, slope)
        return pix[kept[found]], depth, steep

    def _candidate_pixels(self, block_max, x_a, y_a, res, nx, ny) -> np.ndarray:
        """Flat indices of the pixels whose rays cross the 3-D box of at least one block holding
        dough: the union of the boxes' projected bounding rectangles (`_covered_pixels`)."""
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


@jit
def _enter_box(rays, top, table, x_lo, x_hi, y_lo, y_hi, gx0, gy0, gh0, res):
    """The rays (R, 3) (world directions from the camera) that cross the crop's box on their way
    down: from the dough's top (`top`: its height minus the camera's, m) to the table (`table`),
    between x_lo .. x_hi and y_lo .. y_hi (m from the camera). Returns their indices (K,), where each
    enters the box (t_in), its samples' spacing dt, its steps in grid units (sx, sy) and dz per unit
    t, and its samples for `_bracket` (float32 starts and steps, sample counts) on the grid whose
    cell [0, 0] the camera sees at (gx0, gy0) cells, gh0 above the table. Every float operation is
    the vectorised slab test's, in its order and with numpy's NaN rules (np.maximum at the top,
    NaN-ignoring np.fmin / np.fmax at the sides): the committed frames hold these bits."""
    rays_n = rays.shape[0]
    kept, t_a, t_b = np.empty(rays_n, np.intp), np.empty(rays_n), np.empty(rays_n)
    count = 0
    for i in range(rays_n):
        dz = rays[i, 2]
        t_in = top / dz
        if not (t_in != t_in or t_in >= 0.0):
            t_in = 0.0
        t_out = table / dz
        for lo, hi, d in ((x_lo, x_hi, rays[i, 0]), (y_lo, y_hi, rays[i, 1])):
            t1, t2 = lo / d, hi / d
            t_in = _fmax(t_in, _fmin(t1, t2))
            t_out = _fmin(t_out, _fmax(t1, t2))
        if dz < 0 and t_in < t_out:
            kept[count], t_a[count], t_b[count] = i, t_in, t_out
            count += 1
    f32 = np.float32
    dt, sx, sy, dz = np.empty(count), np.empty(count), np.empty(count), np.empty(count)
    gx_a, gx_d, gy_a = np.empty(count, f32), np.empty(count, f32), np.empty(count, f32)
    gy_d, gh_a, gh_d = np.empty(count, f32), np.empty(count, f32), np.empty(count, f32)
    n = np.empty(count, np.intp)
    for j in range(count):
        i = kept[j]
        t_in, span = t_a[j], t_b[j] - t_a[j]
        sx[j], sy[j], dz[j] = rays[i, 0] / res, rays[i, 1] / res, rays[i, 2]
        n[j] = max(np.intp(np.ceil(span * np.hypot(sx[j], sy[j]) / _MARCH_STEP_CELLS)) + 1, 2)
        dt[j] = span / (n[j] - 1)
        # Sample k of a ray sits at grid (gx_a + k gx_d, gy_a + k gy_d), height gh_a + k gh_d.
        gx_a[j], gx_d[j] = f32(gx0 + t_in * sx[j]), f32(dt[j] * sx[j])
        gy_a[j], gy_d[j] = f32(gy0 + t_in * sy[j]), f32(dt[j] * sy[j])
        gh_a[j], gh_d[j] = f32(gh0 + t_in * dz[j]), f32(dt[j] * dz[j])
    return kept[:count], t_a[:count], dt, sx, sy, dz, (gx_a, gx_d, gy_a, gy_d, gh_a, gh_d, n)


@jit
def _fmin(a, b):
    """np.fmin: the smaller, or the one that is not NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a <= b else b


@jit
def _fmax(a, b):
    """np.fmax: the larger, or the one that is not NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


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
            row, col = np.intp(y_floor), np.intp(x_floor)
            if not (0 <= col < nx and 0 <= row < ny):  # numpy's flat indexing, wrapped; rare
                cell = row * nx + col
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


@jit
def _refine(z, hit, k_hit, f_lo, f_hi, t_in, dt, sx, sy, dz, gx0, gy0, gh0, res, max_slope):
    """The crossings `_bracket` found (hit, k_hit, f_lo, f_hi of rays t_in, dt, sx, sy, dz as
    `_enter_box` gives them), refined by regula falsi in float64 on the exact bilinear surface of
    `z` ((ny, nx) float32): which of the rays end at a finite t, that t as depth (float32, m), and
    whether the surface there is steeper than max_slope (m/m). Each float operation is the
    vectorised refinement's, in its order: the committed frames hold these bits."""
    nx, ny = z.shape[1], z.shape[0]
    zf = z.ravel()
    rays = hit.size
    found, depth, steep = np.empty(rays, np.intp), np.empty(rays, np.float32), np.empty(rays, np.bool_)
    count = 0
    for i in range(rays):
        if not hit[i]:
            continue
        k = k_hit[i]
        t_lo, t_hi = t_in[i] + dt[i] * max(k - 1, 0), t_in[i] + dt[i] * k
        fl, fh = np.float64(f_lo[i]) if k > 0 else 0.0, np.float64(f_hi[i])
        for _ in range(_REFINE_STEPS):
            t_mid = _secant(t_lo, t_hi, fl, fh)
            height, _, _ = _bilinear(zf, nx, ny, gx0 + t_mid * sx[i], gy0 + t_mid * sy[i])
            f_mid = (gh0 + t_mid * dz[i]) - height
            if f_mid >= 0:
                t_lo, fl = t_mid, f_mid
            else:
                t_hi, fh = t_mid, f_mid
        t = _secant(t_lo, t_hi, fl, fh)
        if not np.isfinite(t):
            continue
        _, gradx, grady = _bilinear(zf, nx, ny, gx0 + t * sx[i], gy0 + t * sy[i])
        found[count], depth[count] = i, np.float32(t)
        steep[count] = np.hypot(gradx, grady) / res > max_slope
        count += 1
    return found[:count], depth[:count], steep[:count]


@jit
def _secant(t_lo, t_hi, f_lo, f_hi):
    """Where the chord of a bracket crosses zero (t_lo where f_lo - f_hi is not positive)."""
    gap = f_lo - f_hi
    return t_lo + (t_hi - t_lo) * (f_lo / gap if gap > 0 else 0.0)


@jit
def _bilinear(zf, nx, ny, gx, gy):
    """Bilinear surface height at grid coordinates (gx, gy) of the flat (ny nx) float32 grid zf, and
    its gradient (height per cell along columns, rows); float32 differences of the corners, the
    rest in float64."""
    ix = min(max(np.intp(np.floor(gx)), 0), nx - 2)
    iy = min(max(np.intp(np.floor(gy)), 0), ny - 2)
    fx, fy = gx - ix, gy - iy
    i00 = iy * nx + ix
    z00, z10 = zf[i00], zf[i00 + 1]
    z01, z11 = zf[i00 + nx], zf[i00 + nx + 1]
    near = z00 + (z10 - z00) * fx
    far = z01 + (z11 - z01) * fx
    height = near + (far - near) * fy
    gradx = (z10 - z00) * (1 - fy) + (z11 - z01) * fy
    return height, gradx, far - near
