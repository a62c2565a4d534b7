"""Depth frame -> dough state, the paper's featurisation (Sec. IV-A), as pure functions.

depth image -> points (intrinsics, depth scale) -> world frame (extrinsics) -> table plane fitted and
removed -> highest point (x_h, y_h) and its height h above the plane -> l, w from the minimum-area
rectangle of the dough points projected into the table plane.

Choices, and why:
- The table is fitted, never taken from a config: least-median-of-squares over random 3-point
  planes on a strided pixel subsample (robust to the dough, which is well under half of the view),
  then two least-squares (SVD) refits on the inliers. Residuals are divided by (depth / 0.5 m)^2
  first, because structured-light depth error grows with the square of the distance; their median
  gives `noise_ref`, the measured noise at 0.5 m. A "table" that leaves more than `max_noise` of
  scatter, or explains less than `plane_min_inliers` of the view, is no table.
- A pixel is dough when it stands more than max(margin_floor, margin_k * noise(depth)) above the
  plane. With margin_k = 4 about 10 table pixels in 300 000 pass by chance; they are isolated, and
  connected pixel groups smaller than `min_cluster_px` are dropped, so they never widen l or w.
  Connected means neighbours in the image and close in space, so that such a pixel right behind
  the dough's far edge (or a flying pixel of a real sensor) does not join the dough. The floor
  keeps a noiseless or very flat table from letting sub-millimetre bumps count as dough.
- The highest point is robust to noise: heights are averaged over a small pixel window first (one
  noisy pixel moves the window's mean by 1/25 of its error); h is the highest window mean, and
  (x_h, y_h) is the centre of the minimum-area rectangle of the dough whose window means lie within
  a noise band of h (the "plateau"). On a dome this is the apex; on a flat top or the ridge of a
  uniform log, where "the highest point" is not unique, it is the plateau's or ridge's middle
  rather than wherever the noise happened to peak (two hills of equal height: the point between).
- The dough may be in several pieces (a steep crease returns no depth); every piece counts. Dough
  pixels within `border_px` of the image edge mean part of it is cut off: l, w would be wrong, so
  that is an error rather than a state.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..errors import PerceptionError
from ..geometry import min_area_rectangle
from ..types import DepthFrame, DoughState
from .camera import deproject_pixels, transform

_NOISE_REF_DEPTH = 0.5  # m: noise_ref is the depth noise at this distance
_MAD_TO_STD = 1.4826  # median absolute deviation -> standard deviation for Gaussian noise


@dataclass(frozen=True)
class PerceptionParams:
    """Tuning of the featurisation; the defaults suit an SR305 at 0.4-0.8 m (lengths in m)."""

    plane_stride: int = 8  # pixel stride of the subsample the table plane is fitted on
    plane_hypotheses: int = 32  # random 3-point planes scored by their median residual
    plane_score_points: int = 1000  # subsample points each hypothesis is scored on
    plane_inlier_k: float = 3.0  # refit on points within k noise sigmas of the plane
    plane_min_inliers: float = 0.3  # share of the subsample the table must explain
    margin_k: float = 4.0  # dough: more than margin_k noise sigmas above the table
    margin_floor: float = 0.0015  # ... and more than this (m)
    min_noise: float = 0.00005  # lower bound on the measured noise (m at 0.5 m): quantisation
    max_noise: float = 0.003  # a "table" scattering more than this (m at 0.5 m) is not one
    min_cluster_px: int = 20  # smaller connected groups of dough pixels are noise
    link_px: float = 5.0  # neighbouring pixels are connected within this many footprints in space,
    link_height: float = 3.0  # ... or when both stand this many margins above the table
    border_px: int = 2  # dough this close to the image edge is cut off
    top_window_px: int = 5  # side of the pixel window heights are averaged over
    top_band_k: float = 3.0  # plateau: window means within sqrt(2 ln n) + k sigmas of the highest
    top_band_floor: float = 0.0003  # ... or within this (m)
    # (x_h, y_h): "highest" is the paper's highest point (the highest window's centre; on a uniform
    # log noise picks where along the ridge); "plateau_centre" the middle of the top plateau.
    top_point: Literal["highest", "plateau_centre"] = "highest"


DEFAULT_PARAMS = PerceptionParams()


@dataclass(frozen=True, eq=False)
class TablePlane:
    """The fitted table: points p on it satisfy normal . p = offset (world frame, m).

    normal: shape (3,), unit, pointing to the camera's side (up). noise_ref: robust std of the
    depth noise scaled to 0.5 m (m). inlier_fraction: share of the fit subsample on the plane.
    """

    normal: np.ndarray
    offset: float
    noise_ref: float
    inlier_fraction: float

    def noise_at(self, depth: np.ndarray | float) -> np.ndarray | float:
        """Noise std (m) at `depth` (m), from the measured noise and the depth-squared law."""
        return self.noise_ref * (np.asarray(depth) / _NOISE_REF_DEPTH) ** 2


@dataclass(frozen=True, eq=False)
class Features:
    """Everything the featurisation found, for tests, figures and debugging (world frame, m).

    state: the dough state. plane: the fitted table. points: (N, 3) dough points; heights: (N,)
    above the plane; pixels: (N, 2) their (row, column). plane_axes: (2, 3) in-plane unit vectors
    the rectangle is expressed in; corners: (4, 3) rectangle corners on the table plane,
    counter-clockwise seen from above, corners[0] -> corners[1] along the length; angle: the
    length's direction in the plane axes (rad). highest_point: (3,) the point (x_h, y_h) at
    height h above the plane.
    """

    state: DoughState
    plane: TablePlane
    points: np.ndarray
    heights: np.ndarray
    pixels: np.ndarray
    plane_axes: np.ndarray
    corners: np.ndarray
    angle: float
    highest_point: np.ndarray


def extract_state(
    frame: DepthFrame, params: PerceptionParams = DEFAULT_PARAMS, rng: np.random.Generator | None = None
) -> DoughState:
    """The dough state [l, w, h, x_h, y_h] (m) seen in `frame`; see `extract_features`."""
    return extract_features(frame, params, rng).state


def _grow_rectangle(corners: np.ndarray, centre: np.ndarray, margin: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle moved out by `margin` (m) along both of its sides."""
    e1 = corners[1] - corners[0]
    e2 = corners[3] - corners[0]
    e1 = e1 / max(np.linalg.norm(e1), 1e-12)
    e2 = e2 / max(np.linalg.norm(e2), 1e-12)
    out = corners - centre
    return corners + margin * (np.sign(out @ e1)[:, None] * e1 + np.sign(out @ e2)[:, None] * e2)


def extract_features(
    frame: DepthFrame, params: PerceptionParams = DEFAULT_PARAMS, rng: np.random.Generator | None = None
) -> Features:
    """Featurise one depth frame. `rng` draws the plane hypotheses; None uses a fixed seed, so the
    same frame always gives the same state. Raises PerceptionError when there is no table plane,
    no dough on it, or dough cut off by the image border."""
    intr = frame.intrinsics
    raw = np.asarray(frame.depth)
    if raw.shape != (intr.height, intr.width):
        raise PerceptionError(
            f"depth frame is {raw.shape[::-1] if raw.ndim == 2 else raw.shape} pixels but its intrinsics say "
            f"{intr.width}x{intr.height}; the frame and its camera description do not belong together"
        )
    rng = np.random.default_rng(0) if rng is None else rng
    pose = np.asarray(frame.world_from_camera, dtype=float)
    valid = raw > 0
    depth = raw.astype(np.float32) * np.float32(frame.depth_scale)
    ray_u = ((np.arange(intr.width) - intr.cx) / intr.fx).astype(np.float32)
    ray_v = ((np.arange(intr.height) - intr.cy) / intr.fy).astype(np.float32)

    plane = _fit_frame_plane(depth, valid, intr, pose, params, rng)
    height = _height_image(depth, ray_u, ray_v, pose, plane)
    rows, cols, points = _dough_points(height, depth, valid, intr, pose, plane, params)
    if rows.size == 0:
        raise PerceptionError(
            "no dough above the table in this frame (empty scene): put the dough on the table inside "
            "the camera's view, or check the camera pose"
        )
    b = params.border_px
    if rows.min() < b or cols.min() < b or rows.max() >= intr.height - b or cols.max() >= intr.width - b:
        raise PerceptionError(
            "the dough touches the image border (part of it is out of view): move it towards the "
            "centre of the workspace or widen the camera's view"
        )
    d = depth[rows, cols].astype(float)
    heights = height[rows, cols].astype(float)

    axes = _plane_axes(plane.normal)
    origin = plane.offset * plane.normal
    length, width, centre, angle, corners_2d = min_area_rectangle((points - origin) @ axes.T)
    # Each point stands for a pixel's footprint on the dough, not a dimensionless sample: the
    # rectangle through the outermost pixel centres is short by half a footprint at each side.
    footprint = float(np.median(d)) / intr.fx
    length, width = length + footprint, width + footprint
    corners_2d = _grow_rectangle(corners_2d, centre, footprint / 2)
    corners = origin + corners_2d @ axes
    h, top_idx, best = _highest(rows, cols, heights, d, plane, params)
    # The plateau's centre: the middle of its minimum-area rectangle. Its extreme points are what
    # fix it, not how densely each part is seen (the far end of a ridge gets fewer, noisier pixels).
    if params.top_point == "plateau_centre":
        top_centre = min_area_rectangle((points[top_idx] - origin) @ axes.T)[2]
    else:  # the paper's "highest point": the centre of the highest window
        top_centre = (points[best] - origin) @ axes.T
    top = origin + top_centre @ axes + h * plane.normal
    state = DoughState(l=length, w=width, h=h, x_h=float(top[0]), y_h=float(top[1]))
    return Features(
        state=state,
        plane=plane,
        points=points,
        heights=heights,
        pixels=np.stack([rows, cols], axis=1),
        plane_axes=axes,
        corners=corners,
        angle=angle,
        highest_point=top,
    )


def fit_plane(
    points: np.ndarray,
    depth: np.ndarray,
    rng: np.random.Generator,
    params: PerceptionParams = DEFAULT_PARAMS,
) -> tuple[np.ndarray, float, float, np.ndarray]:
    """Robust plane through `points` (N, 3), seen at `depth` (N,) m: least median of squares over
    random 3-point planes, then least-squares refits on the inliers (the
    smallest eigenvector of their scatter matrix, i.e. the SVD solution). Residuals are weighted by the noise
    law (depth / 0.5 m)^2. Returns (unit normal (3,), offset, noise_ref, inlier mask (N,));
    the normal's sign is arbitrary."""
    n_pts = points.shape[0]
    weight = 1.0 / (np.asarray(depth, dtype=float) / _NOISE_REF_DEPTH) ** 2
    score_idx = np.linspace(0, n_pts - 1, min(params.plane_score_points, n_pts)).astype(np.intp)
    triples = rng.integers(0, n_pts, size=(params.plane_hypotheses, 3))
    p0, p1, p2 = points[triples[:, 0]], points[triples[:, 1]], points[triples[:, 2]]
    normals = np.cross(p1 - p0, p2 - p0)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-12
    if not ok.any():
        raise PerceptionError("no table plane found: the valid depth points are all on one line")
    normals = normals[ok] / norms[ok, None]
    offsets = np.einsum("ij,ij->i", normals, p0[ok])
    residuals = np.abs(points[score_idx] @ normals.T - offsets) * weight[score_idx, None]
    half = score_idx.size // 2
    medians = np.partition(residuals, half, axis=0)[half]
    best = int(np.argmin(medians))
    normal, offset = normals[best], float(offsets[best])
    for _ in range(2):
        scaled = np.abs(points @ normal - offset) * weight
        noise = max(_MAD_TO_STD * float(np.median(scaled)), params.min_noise)
        inliers = scaled < params.plane_inlier_k * noise
        if inliers.sum() < 3:
            break
        chosen = points[inliers]
        centre = chosen.mean(axis=0)
        spread = chosen - centre
        _, vectors = np.linalg.eigh(spread.T @ spread)  # least-squares normal: smallest eigenvector
        normal = vectors[:, 0]
        offset = float(normal @ centre)
    scaled = np.abs(points @ normal - offset) * weight
    noise = max(_MAD_TO_STD * float(np.median(scaled)), params.min_noise)
    return normal, offset, noise, scaled < params.plane_inlier_k * noise


def _fit_frame_plane(depth, valid, intr, pose, params, rng) -> TablePlane:
    """The table plane from a strided subsample of the frame's valid pixels, normal to the camera."""
    s = params.plane_stride
    r, c = _nonzero(valid[::s, ::s])
    n_needed = 50
    if r.size < n_needed:
        raise PerceptionError(
            f"no table plane found: only {r.size} valid depth pixels in the fit subsample (need {n_needed}); "
            "the camera sees nothing in range; check the camera pose and min_range/max_range"
        )
    rows, cols = r * s, c * s
    d = depth[rows, cols].astype(float)
    points = transform(pose, deproject_pixels(cols, rows, d, intr))
    normal, offset, noise, inliers = fit_plane(points, d, rng, params)
    fraction = float(inliers.mean())
    if noise > params.max_noise:
        raise PerceptionError(
            f"no table plane found: the best plane leaves {noise * 1e3:.1f} mm of scatter at 0.5 m (a table "
            f"leaves under {params.max_noise * 1e3:.1f} mm); the table must be flat and fill most of the view"
        )
    if fraction < params.plane_min_inliers:
        raise PerceptionError(
            f"no table plane found: the best plane explains {fraction:.0%} of the view (need "
            f"{params.plane_min_inliers:.0%}); the table must fill most of the camera's view"
        )
    camera_centre = pose[:3, 3]
    if normal @ camera_centre - offset < 0:
        normal, offset = -normal, -offset
    return TablePlane(normal=normal, offset=offset, noise_ref=noise, inlier_fraction=fraction)


def _height_image(depth, ray_u, ray_v, pose, plane: TablePlane) -> np.ndarray:
    """Shape (H, W) float32: height of every pixel's point above the plane (m); meaningless where
    the depth is invalid. The point is depth * (u', v', 1) in the camera, so its height is
    depth * (m . (u', v', 1)) + c with m = R^T n: separable in rows and columns, no point cloud."""
    c = float(plane.normal @ pose[:3, 3] - plane.offset)
    height = depth * _along_ray(ray_u[None, :], ray_v[:, None], pose, plane)
    height += np.float32(c)
    return height


def _along_ray(ray_u, ray_v, pose, plane: TablePlane):
    """m . (u', v', 1) with m = R^T n, the plane normal in the camera frame: the change of a
    pixel's height above the plane per metre of depth (negative; broadcasts like its arguments)."""
    m = (pose[:3, :3].T @ plane.normal).astype(np.float32)
    return m[0] * ray_u + (m[1] * ray_v + m[2])


def _dough_points(height, depth, valid, intr, pose, plane: TablePlane, params):
    """Rows (N,), columns (N,) and world points (N, 3) of the dough: pixels above the table margin
    that form groups of at least min_cluster_px.

    Two image neighbours are in one group when both stand clearly above the table (link_height
    margins), or when they are close in space (link_px pixel footprints at their depth). A table
    pixel that noise lifts just over the margin right behind the dough's far edge is the dough's
    neighbour in the image but several millimetres away, and must not widen l or w; the dough's
    own far flank, seen at grazing incidence, is as far from pixel to pixel but stands high."""
    candidate = valid & (height > np.float32(params.margin_floor))
    rows, cols = _nonzero(candidate)
    margin = np.empty(0)
    if rows.size:
        margin = np.maximum(params.margin_k * plane.noise_at(depth[rows, cols]), params.margin_floor)
        above = height[rows, cols] > margin
        rows, cols, margin = rows[above], cols[above], margin[above]
    if rows.size == 0:
        return rows, cols, np.empty((0, 3))
    d = depth[rows, cols].astype(float)
    points = transform(pose, deproject_pixels(cols, rows, d, intr))
    high = height[rows, cols] > params.link_height * margin
    # Neighbours by binary search in the sorted flat pixel indices: no image-sized index array.
    flat = rows * intr.width + cols
    reach_sq = (params.link_px * d / intr.fx) ** 2
    src, dst = [], []
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        target = flat + (dr * intr.width + dc)
        j = np.minimum(np.searchsorted(flat, target), flat.size - 1)
        i = np.flatnonzero((flat[j] == target) & (cols + dc >= 0) & (cols + dc < intr.width))
        j = j[i]
        gap = points[i] - points[j]
        close = (high[i] & high[j]) | (np.einsum("ij,ij->i", gap, gap) < reach_sq[i])
        src.append(i[close])
        dst.append(j[close])
    src, dst = np.concatenate(src), np.concatenate(dst)
    graph = coo_matrix((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(rows.size, rows.size))
    _, labels = connected_components(graph, directed=False)
    keep = np.bincount(labels)[labels] >= params.min_cluster_px
    return rows[keep], cols[keep], points[keep]


def _highest(rows, cols, heights, depth, plane: TablePlane, params) -> tuple[float, np.ndarray, int]:
    """h (m), the indices of the dough points that make up the top plateau (see module doc), and
    the index of the point at the centre of the highest window."""
    win = params.top_window_px
    pad = win // 2 + 1
    r0, c0 = rows.min() - pad, cols.min() - pad
    shape = (rows.max() - r0 + pad + 1, cols.max() - c0 + pad + 1)
    rr, cc = rows - r0, cols - c0
    value = np.zeros(shape)
    count = np.zeros(shape)
    value[rr, cc] = heights
    count[rr, cc] = 1.0
    total = ndimage.uniform_filter(value, size=win, mode="constant")
    share = ndimage.uniform_filter(count, size=win, mode="constant")
    # Only windows at least half full of dough: the flank's few pixels would be noisy averages.
    mean = np.where(share[rr, cc] >= 0.5, total[rr, cc] / np.maximum(share[rr, cc], 1e-12), -np.inf)
    best = int(np.argmax(mean))
    h = float(mean[best])
    # The band: how far below the highest window mean a plateau's window means reach by noise alone,
    # i.e. the expected maximum of n Gaussian means (sqrt(2 ln n) sigmas) plus top_band_k sigmas.
    n_window = share[rr[best], cc[best]] * win * win
    sigma_mean = float(plane.noise_at(depth[best])) / np.sqrt(n_window)
    n_means = max(int(np.isfinite(mean).sum()), 2)
    band = max(params.top_band_floor, (np.sqrt(2 * np.log(n_means)) + params.top_band_k) * sigma_mean)
    return h, np.flatnonzero(mean >= h - band), best


def _plane_axes(normal: np.ndarray) -> np.ndarray:
    """Shape (2, 3): orthonormal in-plane axes, the first as close to world +x as the plane allows
    (on a level table they are world x and y)."""
    x = np.array([1.0, 0.0, 0.0])
    if abs(normal @ x) > 0.9:
        x = np.array([0.0, 1.0, 0.0])
    e1 = x - (x @ normal) * normal
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    return np.stack([e1, e2])


def _nonzero(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.nonzero of a 2-D mask, (rows, cols) in row-major order; 10x faster through the flat index."""
    return np.divmod(np.flatnonzero(mask), mask.shape[1])
