"""The table plane under the dough: fitted robustly to a depth frame, or carried over from an earlier
frame of the same camera while it still fits (pure functions; world frame, metres).

The fit is least-median-of-squares over random 3-point planes on a strided pixel subsample (robust
to the dough, which is well under half of the view), then two least-squares (SVD) refits on the
inliers. Residuals are divided by (depth / 0.5 m)^2 first, because structured-light depth error
grows with the square of the distance; their median gives `noise_ref`, the measured noise at 0.5 m.
A "table" that leaves more than `max_noise` of scatter, or explains less than `plane_min_inliers` of
the view, is no table.

A camera bolted above a table sees the same plane in every frame, so the frames of one episode need
one fit: `plane_still_fits` checks a known plane against a new frame for a tenth of the cost of a
fit (1000 points, one median) and says no once the scatter about it grows past
`plane_recheck_ratio` times the noise it was fitted with: the table or the camera moved, by more
than about 0.5 mm with the sim's camera (its noise is 0.4 mm at 0.5 m). A smaller move biases h by
less than the depth noise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..compiled import jit
from ..errors import PerceptionError
from ..types import CameraIntrinsics
from .camera import deproject_pixels, transform
from .params import DEFAULT_PARAMS, PerceptionParams

_NOISE_REF_DEPTH = 0.5  # m: noise_ref is the depth noise at this distance
_MAD_TO_STD = 1.4826  # median absolute deviation -> standard deviation for Gaussian noise
_MIN_FIT_PIXELS = 50  # valid pixels the fit subsample needs
_UINT16_MAX = 65535
_MAX_CAMERAS = 4  # depth limits a plane keeps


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
    _limits: dict = field(default_factory=dict, init=False, repr=False)  # depth_limit per camera
    _axes: list = field(default_factory=list, init=False, repr=False)  # in_plane_axes, once made

    def as_record(self) -> np.ndarray:
        """Shape (6,) float64: normal (3,), offset, noise_ref, inlier_fraction (`DepthFrame.table`)."""
        return np.array([*self.normal, self.offset, self.noise_ref, self.inlier_fraction], dtype=np.float64)

    @classmethod
    def from_record(cls, record: np.ndarray) -> TablePlane:
        """The plane `as_record` wrote, bit for bit."""
        r = np.asarray(record, dtype=np.float64)
        return cls(r[:3].copy(), float(r[3]), noise_ref=float(r[4]), inlier_fraction=float(r[5]))

    def in_plane_axes(self) -> np.ndarray:
        """Shape (2, 3): orthonormal in-plane axes, the first as close to world +x as the plane allows
        (on a level table they are world x and y). Made once per plane: a plane carried over an
        episode gives every frame the same."""
        if not self._axes:
            normal = self.normal
            x = np.array([1.0, 0.0, 0.0])
            if abs(normal @ x) > 0.9:
                x = np.array([0.0, 1.0, 0.0])
            e1 = x - (x @ normal) * normal
            e1 /= np.linalg.norm(e1)
            self._axes.append(np.stack([e1, np.cross(normal, e1)]))
        return self._axes[0].copy()

    def noise_at(self, depth: np.ndarray | float) -> np.ndarray | float:
        """Noise std (m) at `depth` (m), from the measured noise and the depth-squared law."""
        return self.noise_ref * (np.asarray(depth) / _NOISE_REF_DEPTH) ** 2

    def height_coefficients(self, pose: np.ndarray) -> tuple[np.ndarray, np.float32]:
        """(m (3,), c), float32: the point at depth d (m) on the pixel ray (u', v', 1) of a camera at
        `pose` (4, 4) stands d (m . (u', v', 1)) + c above the plane; m = R^T n is the normal in the
        camera frame, c the camera's own height above the plane (m)."""
        m = (pose[:3, :3].T @ self.normal).astype(np.float32)
        return m, np.float32(float(self.normal @ pose[:3, 3] - self.offset))

    def rise_per_depth(self, pose: np.ndarray, intr: CameraIntrinsics, rows, cols) -> np.ndarray:
        """m . (u', v', 1), float32, for pixels (rows, cols) (integer arrays, broadcast together):
        the change of a pixel's height above the plane per metre of depth (negative where the ray
        sinks towards the table). One expression for the depth limit and for the heights it lets
        through, so that the two agree bit for bit."""
        m, _ = self.height_coefficients(pose)
        ray_u = ((cols - intr.cx) / intr.fx).astype(np.float32)
        ray_v = ((rows - intr.cy) / intr.fy).astype(np.float32)
        return m[0] * ray_u + (m[1] * ray_v + m[2])

    def depth_limit(
        self, intr: CameraIntrinsics, pose: np.ndarray, depth_scale: float, floor: float
    ) -> np.ndarray:
        """Shape (H, W) uint16: per pixel, a raw depth code below which its point may stand more than
        `floor` (m) above the plane. Never too low (two codes generous, 65535 where any depth may),
        so that it only picks the pixels an exact test of their heights then decides on. Kept per
        camera: a plane carried over an episode sees the same one every frame."""
        key = (intr, pose.tobytes(), float(depth_scale), float(floor))
        if key not in self._limits:
            if len(self._limits) >= _MAX_CAMERAS:  # cropped frames each have their own intrinsics
                self._limits.clear()
            _, c = self.height_coefficients(pose)
            along = self.rise_per_depth(
                pose, intr, np.arange(intr.height)[:, None], np.arange(intr.width)[None, :]
            )
            # height = depth * along + c > floor  <=>  depth < (floor - c) / along  where along < 0.
            with np.errstate(divide="ignore", invalid="ignore"):
                codes = np.float32((floor - float(c)) / depth_scale) / along
            codes[~(codes > 0)] = _UINT16_MAX  # rays that never sink below the floor: no limit
            np.add(codes, 2.0, out=codes)
            np.minimum(codes, _UINT16_MAX, out=codes)
            self._limits[key] = codes.astype(np.uint16)
        return self._limits[key]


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
    for refits in range(3):  # two refits; the third pass measures the noise and inliers of the second
        scaled = np.abs(points @ normal - offset) * weight
        noise = max(_MAD_TO_STD * float(np.median(scaled)), params.min_noise)
        inliers = scaled < params.plane_inlier_k * noise
        if refits == 2 or inliers.sum() < 3:
            break
        chosen = points[inliers]
        centre = chosen.mean(axis=0)
        spread = chosen - centre
        _, vectors = np.linalg.eigh(spread.T @ spread)  # least-squares normal: smallest eigenvector
        normal = vectors[:, 0]
        offset = float(normal @ centre)
    return normal, offset, noise, inliers


def fit_frame_plane(raw, depth_scale, intr, pose, params, rng) -> TablePlane:
    """The table plane from a strided subsample of the frame's valid pixels, its normal towards the
    camera. raw: (H, W) uint16 depth codes (0 = none) of depth_scale m; pose: (4, 4) world from
    camera."""
    rows, cols, d = _subsample(raw, depth_scale, params)
    if rows.size < _MIN_FIT_PIXELS:
        raise PerceptionError(
            f"no table plane found: only {rows.size} valid depth pixels in the fit subsample (need "
            f"{_MIN_FIT_PIXELS}); the camera sees nothing in range; check the camera pose and "
            "min_range/max_range"
        )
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


def plane_still_fits(table: TablePlane, raw, depth_scale, intr, pose, params: PerceptionParams) -> bool:
    """Whether `table`, fitted to an earlier frame of this camera, still fits this frame: the robust
    scatter of `plane_score_points` subsample points about it is within `plane_recheck_ratio` times
    its noise_ref, and it explains at least `plane_min_inliers` of them. Arguments as for
    `fit_frame_plane`."""
    valid, rows, cols, d = _strided_valid(
        raw, params.plane_stride, np.float32(depth_scale), params.plane_score_points
    )
    if valid < _MIN_FIT_PIXELS:
        return False
    points = transform(pose, deproject_pixels(cols, rows, d, intr))
    scaled = np.abs(points @ table.normal - table.offset) / (d / _NOISE_REF_DEPTH) ** 2
    noise = max(_MAD_TO_STD * float(np.median(scaled)), params.min_noise)
    explained = float(np.mean(scaled < params.plane_inlier_k * table.noise_ref))
    return noise <= params.plane_recheck_ratio * table.noise_ref and explained >= params.plane_min_inliers


def _subsample(raw: np.ndarray, depth_scale: float, params: PerceptionParams):
    """Rows (n,), columns (n,) and depth (n,) (m, float32 values as float64) of the valid pixels on
    the strided grid the plane is fitted on, in row-major order."""
    return _strided_valid(raw, params.plane_stride, np.float32(depth_scale), -1)[1:]


@jit
def _strided_valid(raw, stride, scale, picks):
    """The count of the valid pixels (code > 0) of raw (H, W) on the grid of every stride-th row and
    column, and the rows, columns and depth (code x scale in float32, as float64) of `picks` of them
    spread evenly in row-major order (np.linspace(0, count - 1, picks) truncated, operation for
    operation), or of all of them where picks < 0."""
    cells = -(-raw.shape[0] // stride) * -(-raw.shape[1] // stride)
    rows, cols, depth = np.empty(cells, np.intp), np.empty(cells, np.intp), np.empty(cells)
    n = 0
    for r in range(0, raw.shape[0], stride):
        for c in range(0, raw.shape[1], stride):
            if raw[r, c] > 0:
                rows[n], cols[n], depth[n] = r, c, np.float64(np.float32(raw[r, c]) * scale)
                n += 1
    if picks < 0:
        return n, rows[:n].copy(), cols[:n].copy(), depth[:n].copy()
    m = min(picks, n)
    pick = np.zeros(m, np.intp)
    step = (n - 1.0) / (m - 1) if m > 1 else 0.0
    for i in range(m):  # numpy's linspace: i * step + start, the last one exactly the stop
        pick[i] = np.intp(i * step + 0.0) if step != 0.0 else 0
    if m > 1:
        pick[m - 1] = n - 1
    return n, rows[pick], cols[pick], depth[pick]
