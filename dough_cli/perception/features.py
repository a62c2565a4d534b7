"""Depth frame -> dough state, the paper's featurisation (Sec. IV-A), as pure functions (and a
`Perceiver`, which only carries the table plane from one frame of an episode to the next).

depth image -> points (intrinsics, depth scale) -> world frame (extrinsics) -> table plane fitted and
removed -> highest point (x_h, y_h) and its height h above the plane -> l, w from the minimum-area
rectangle of the dough points projected into the table plane.

Choices, and why:
- The table is fitted, never taken from a config (table.py): to every frame by `extract_features`,
  or once per episode by a `Perceiver`, which carries the plane over to the next frame while it
  still fits (a bolted camera sees the same table; the check costs a tenth of a fit).
- A pixel is dough when it stands more than max(margin_floor, margin_k * noise(depth)) above the
  plane. With margin_k = 4 about 10 table pixels in 300 000 pass by chance; they are isolated, and
  connected pixel groups smaller than `min_cluster_px` are dropped, so they never widen l or w.
  Connected means neighbours in the image and close in space, so that such a pixel right behind
  the dough's far edge (or a flying pixel of a real sensor) does not join the dough. The floor
  keeps a noiseless or very flat table from letting sub-millimetre bumps count as dough.
- The highest point is robust to noise: heights are averaged over a small pixel window first (one
  noisy pixel moves the window's mean by 1/25 of its error); h is the highest window mean, and
  (x_h, y_h) is, by default (`top_point: highest`, the paper's "highest point"), the centre of that
  highest window. On a dome this is the apex; on a flat top or the ridge of a uniform log, where
  the highest point is not unique, it is wherever along the ridge the noise happened to peak, and
  a hair's change of the table plane can move it by centimetres (`dough replay` measures this).
  `top_point: plateau_centre` takes instead the centre of the minimum-area rectangle of the dough
  whose window means lie within a noise band of h (the "plateau"): the ridge's middle.
- The dough may be in several pieces (a steep crease returns no depth); every piece counts. Dough
  pixels within `border_px` of the image edge mean part of it is cut off: l, w would be wrong, so
  that is an error rather than a state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..compiled import jit
from ..errors import PerceptionError
from ..geometry import min_area_rectangle
from ..types import DepthFrame, DoughState
from .camera import deproject_pixels, transform
from .params import DEFAULT_PARAMS, PerceptionParams
from .table import TablePlane, fit_frame_plane, plane_still_fits

__all__ = [
    "Features",
    "PerceptionParams",
    "Perceiver",
    "extract_features",
    "extract_state",
]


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


@dataclass(eq=False)
class Perceiver:
    """Featurises the frames of one episode, in order, from a camera that stays where it is: the
    table plane fitted to the first frame is carried over to each next one while it still fits
    (a refit otherwise), so the state's h is measured from one table all episode. Make one per
    episode: the same frames then always give the same states, however episodes are scheduled."""

    table: TablePlane | None = None

    def features(self, frame: DepthFrame) -> Features:
        found = extract_features(frame, table=self.table)
        self.table = found.plane
        return found

    def __call__(self, frame: DepthFrame) -> DoughState:
        return self.features(frame).state


def _grow_rectangle(corners: np.ndarray, centre: np.ndarray, margin: float) -> np.ndarray:
    """Corners (4, 2) of a rectangle moved out by `margin` (m) along both of its sides."""
    e1 = corners[1] - corners[0]
    e2 = corners[3] - corners[0]
    e1 = e1 / max(np.linalg.norm(e1), 1e-12)
    e2 = e2 / max(np.linalg.norm(e2), 1e-12)
    out = corners - centre
    return corners + margin * (np.sign(out @ e1)[:, None] * e1 + np.sign(out @ e2)[:, None] * e2)


def extract_features(
    frame: DepthFrame,
    params: PerceptionParams = DEFAULT_PARAMS,
    rng: np.random.Generator | None = None,
    table: TablePlane | None = None,
) -> Features:
    """Featurise one depth frame. `table`: the plane of an earlier frame of this camera, used when it
    still fits this frame (`plane_still_fits`) instead of a new fit; a recorded frame that carries
    the plane it was read with (`frame.table`) is read with that one, unchecked. `rng` draws the
    hypotheses of a fit, None a fixed seed, so the same frame (and table) always gives the same
    state. Raises
    PerceptionError when there is no table plane, no dough on it, or dough cut off by the image
    border."""
    intr = frame.intrinsics
    raw = np.asarray(frame.depth)
    if raw.shape != (intr.height, intr.width):
        raise PerceptionError(
            f"depth frame is {raw.shape[::-1] if raw.ndim == 2 else raw.shape} pixels but its intrinsics say "
            f"{intr.width}x{intr.height}; the frame and its camera description do not belong together"
        )
    pose = np.asarray(frame.world_from_camera, dtype=float)
    scale = float(frame.depth_scale)
    if frame.table is not None:
        plane = TablePlane.from_record(frame.table)
    elif table is not None and plane_still_fits(table, raw, scale, intr, pose, params):
        plane = table
    else:
        # The fixed seed's generator made only here: a carried-over plane draws nothing.
        plane = fit_frame_plane(
            raw, scale, intr, pose, params, np.random.default_rng(0) if rng is None else rng
        )
    rows, cols, depth, heights, points = _dough_points(raw, scale, intr, pose, plane, params)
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

    axes = plane.in_plane_axes()
    origin = plane.offset * plane.normal
    length, width, centre, angle, corners_2d = min_area_rectangle((points - origin) @ axes.T)
    # Each point stands for a pixel's footprint on the dough, not a dimensionless sample: the
    # rectangle through the outermost pixel centres is short by half a footprint at each side.
    footprint = float(np.median(depth)) / intr.fx
    length, width = length + footprint, width + footprint
    corners_2d = _grow_rectangle(corners_2d, centre, footprint / 2)
    corners = origin + corners_2d @ axes
    h, top_idx, best = _highest(rows, cols, heights, depth, plane, params)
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


def _candidates(raw, scale, intr, pose, plane: TablePlane, params):
    """Rows, columns, depth and height above the plane (float32, m) of the valid pixels standing more
    than margin_floor above it. The plane's depth limit picks them out of the raw image in one
    comparison; their heights are then computed as a height image would give them, bit for bit."""
    limit = plane.depth_limit(intr, pose, scale, params.margin_floor)
    flat = np.flatnonzero(raw < limit)
    codes = raw.reshape(-1)[flat]
    flat, codes = flat[codes > 0], codes[codes > 0]
    rows, cols = np.divmod(flat, intr.width)
    depth = codes.astype(np.float32) * np.float32(scale)
    height = depth * plane.rise_per_depth(pose, intr, rows, cols)
    height += plane.height_coefficients(pose)[1]
    above = height > np.float32(params.margin_floor)
    return rows[above], cols[above], depth[above], height[above]


def _dough_points(raw, scale, intr, pose, plane: TablePlane, params):
    """Rows (N,), columns (N,), depth (N,) and height above the plane (N,) (m, float32 values as
    float64), and world points (N, 3) of the dough: pixels above the table margin that form groups
    of at least min_cluster_px.

    Two image neighbours are in one group when both stand clearly above the table (link_height
    margins), or when they are close in space (link_px pixel footprints at their depth). A table
    pixel that noise lifts just over the margin right behind the dough's far edge is the dough's
    neighbour in the image but several millimetres away, and must not widen l or w; the dough's
    own far flank, seen at grazing incidence, is as far from pixel to pixel but stands high."""
    rows, cols, depth, height = _candidates(raw, scale, intr, pose, plane, params)
    margin = np.maximum(params.margin_k * plane.noise_at(depth), params.margin_floor)
    above = height > margin
    rows, cols, depth, height, margin = rows[above], cols[above], depth[above], height[above], margin[above]
    if rows.size == 0:
        return rows, cols, depth, height, np.empty((0, 3))
    d = depth.astype(float)
    points = transform(pose, deproject_pixels(cols, rows, d, intr))
    high = height > params.link_height * margin
    reach_sq = (params.link_px * d / intr.fx) ** 2
    keep = _in_large_groups(rows * intr.width + cols, cols, intr.width, points, high, reach_sq,
                            params.min_cluster_px)  # fmt: skip
    return rows[keep], cols[keep], d[keep], height[keep].astype(float), points[keep]


@jit
def _in_large_groups(flat, cols, width, points, high, reach_sq, min_size):
    """Whether each dough pixel (flat index (N,), sorted; its column; the image's width) lies in a
    connected group of at least min_size pixels, a pixel linked to its right and three lower
    neighbours when both are `high` or their points (N, 3) are closer than sqrt(reach_sq) of the
    first. Union-find over the links, a pointer per neighbour direction walking the sorted flat
    indices: a tenth of the cost of scipy's sparse graph for the few thousand pixels of a frame. The
    squared distance adds x^2 + z^2, then y^2, as numpy's einsum does for three terms with the pinned
    kernels (AVX2), so each link is decided on the same bits."""
    n = flat.size
    parent = np.arange(n)
    for dr, dc in ((0, 1), (1, -1), (1, 0), (1, 1)):
        offset = dr * width + dc
        j = 0
        for i in range(n):
            target = flat[i] + offset
            while j < n - 1 and flat[j] < target:
                j += 1
            if flat[j] != target or not 0 <= cols[i] + dc < width:
                continue
            if not (high[i] and high[j]):
                gx, gy = points[i, 0] - points[j, 0], points[i, 1] - points[j, 1]
                gz = points[i, 2] - points[j, 2]
                if not (gx * gx + gz * gz) + gy * gy < reach_sq[i]:
                    continue
            a, b = _root(parent, i), _root(parent, j)
            if a != b:
                parent[max(a, b)] = min(a, b)
    size = np.zeros(n, np.intp)
    root = np.empty(n, np.intp)
    for i in range(n):
        root[i] = _root(parent, i)
        size[root[i]] += 1
    keep = np.empty(n, np.bool_)
    for i in range(n):
        keep[i] = size[root[i]] >= min_size
    return keep


def _highest(rows, cols, heights, depth, plane: TablePlane, params) -> tuple[float, np.ndarray, int]:
    """h (m), the indices of the dough points that make up the top plateau (see module doc), and
    the index of the point at the centre of the highest window."""
    win = params.top_window_px
    value, count, r0, c0 = _dough_images(rows, cols, heights, win // 2 + 1)
    mean, share = _means_at(rows - r0, cols - c0, _window_mean(value, win), _window_mean(count, win))
    best = int(np.argmax(mean))
    h = float(mean[best])
    # The band: how far below the highest window mean a plateau's window means reach by noise alone,
    # i.e. the expected maximum of n Gaussian means (sqrt(2 ln n) sigmas) plus top_band_k sigmas.
    n_window = share[best] * win * win
    sigma_mean = float(plane.noise_at(depth[best])) / np.sqrt(n_window)
    n_means = max(int(np.isfinite(mean).sum()), 2)
    band = max(params.top_band_floor, (np.sqrt(2 * np.log(n_means)) + params.top_band_k) * sigma_mean)
    return h, np.flatnonzero(mean >= h - band), best


@jit
def _dough_images(rows, cols, heights, pad):
    """The dough's heights (N,) at its pixels, 0 elsewhere, and 1 at its pixels, on the bounding
    box of rows and columns widened by `pad` pixels (float64 images), and the box's first row and
    column."""
    r0, c0 = rows.min() - pad, cols.min() - pad
    value = np.zeros((rows.max() - r0 + pad + 1, cols.max() - c0 + pad + 1))
    count = np.zeros_like(value)
    for k in range(rows.size):
        value[rows[k] - r0, cols[k] - c0] = heights[k]
        count[rows[k] - r0, cols[k] - c0] = 1.0
    return value, count, r0, c0


@jit
def _means_at(rows, cols, total, share):
    """At each dough pixel (rows, cols on the images): its window's mean height, total / share,
    where the dough fills at least half of the window (-inf elsewhere: the flank's few pixels would
    be noisy averages), and the share it fills."""
    mean, filled = np.empty(rows.size), np.empty(rows.size)
    for k in range(rows.size):
        filled[k] = share[rows[k], cols[k]]
        mean[k] = total[rows[k], cols[k]] / max(filled[k], 1e-12) if filled[k] >= 0.5 else -np.inf
    return mean, filled


@jit
def _root(parent, a):
    """The root of a's group in the union-find forest `parent`, halving the path on the way."""
    while parent[a] != a:
        parent[a] = parent[parent[a]]
        a = parent[a]
    return a


@jit
def _window_mean(image, size):
    """ndimage.uniform_filter(image, size, mode="constant") of a 2-D float64 image, bit for bit:
    scipy's running mean along the rows' axis, then along the columns' on its result, each line
    padded with zeros, its first window summed from the left, every next window's sum the last plus
    (entering - leaving), each mean its sum / size. Compiled, without scipy's per-call overhead
    (the image is the dough's few thousand pixels)."""
    if size <= 1:  # scipy copies the image: no window to average
        return image.copy()
    left = size // 2
    out = np.empty_like(image)
    line = np.zeros(max(image.shape[0], image.shape[1]) + size - 1)
    for axis in range(2):
        source = image if axis == 0 else out
        length, lines = source.shape[axis], source.shape[1 - axis]
        for k in range(lines):
            line[:] = 0.0
            for i in range(length):
                line[left + i] = source[i, k] if axis == 0 else source[k, i]
            total = 0.0
            for i in range(size):
                total += line[i]
            for i in range(length):
                if i > 0:
                    total += line[i + size - 1] - line[i - 1]
                if axis == 0:
                    out[i, k] = total / size
                else:
                    out[k, i] = total / size
    return out
