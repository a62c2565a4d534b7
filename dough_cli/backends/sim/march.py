"""The ray march of the depth renderer (render.py): each ray that can meet the dough is sampled
through the cropped height field until it passes below the bilinear surface, then the crossing is
refined on that surface. The float operations and their order are fixed (NaN handled as numpy's
np.maximum, np.fmin and np.fmax do): the committed frames hold their bits."""

from __future__ import annotations

import numpy as np

from ...compiled import jit

_STEP_CELLS = 0.5  # horizontal spacing of samples along a ray, in height-field cells
_REFINE_STEPS = 2  # regula-falsi steps on the bilinear surface after the bracket is found


@jit
def enter_box(rays, top, table, x_lo, x_hi, y_lo, y_hi, gx0, gy0, gh0, res):
    """The rays (R, 3) (world directions from the camera) that cross the crop's box on their way
    down: from the dough's top (`top`: its height minus the camera's, m) to the table (`table`),
    between x_lo .. x_hi and y_lo .. y_hi (m from the camera). Returns their indices (K,), where each
    enters the box (t_in), its samples' spacing dt, its steps in grid units (sx, sy) and dz per unit
    t, and its samples for `bracket` (float32 starts and steps, sample counts) on the grid whose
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
        n[j] = max(np.intp(np.ceil(span * np.hypot(sx[j], sy[j]) / _STEP_CELLS)) + 1, 2)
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
def bracket(padded, gx_a, gx_d, gy_a, gy_d, gh_a, gh_d, n):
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
def refine(z, hit, k_hit, f_lo, f_hi, t_in, dt, sx, sy, dz, gx0, gy0, gh0, res, max_slope):
    """The crossings `bracket` found (hit, k_hit, f_lo, f_hi of rays t_in, dt, sx, sy, dz as
    `enter_box` gives them), refined by regula falsi in float64 on the exact bilinear surface of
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
