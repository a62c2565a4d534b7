"""Pure geometry: the goal cylinder, the minimum-area rectangle. Metres throughout."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .compiled import jit
from .types import DoughState


def cylinder_diameter(length: float, volume: float) -> float:
    """Diameter (m) of a uniform cylinder of `length` (m) holding `volume` (m^3)."""
    if length <= 0 or volume <= 0:
        raise ValueError("length and volume must be positive")
    return 2.0 * math.sqrt(volume / (math.pi * length))


def goal_state(length: float, volume: float) -> DoughState:
    """The goal: a uniform cylinder of `length` with the dough's volume, lying on the table.

    Its bounding rectangle is length x diameter and its height the diameter. The position of the
    highest point is not part of the goal (NaN) and distances use (l, w, h) only.
    """
    d = cylinder_diameter(length, volume)
    return DoughState(l=length, w=d, h=d, x_h=math.nan, y_h=math.nan)


def min_area_rectangle(points_xy) -> tuple[float, float, np.ndarray, float, np.ndarray]:
    """The minimum-area rectangle enclosing 2-D points, by rotating calipers on the convex hull.

    points_xy: shape (N, 2), any length unit (the outputs share it). The optimal rectangle has a side
    on a hull edge (Freeman & Shapira 1975), so every hull edge direction is tried at once in numpy.

    Returns (length, width, center, angle, corners):
      length >= width: the side lengths;
      center: shape (2,), the rectangle's centre;
      angle: direction of the long side in radians, in (-pi/2, pi/2], from +x towards +y
        (derived from the corners, so it does not depend on the hull's vertex order);
      corners: shape (4, 2), counter-clockwise, corners[0] -> corners[1] along the long side.
    Fewer than three distinct points, or collinear ones, give width 0 along their principal line.
    """
    pts = np.asarray(points_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
        raise ValueError(f"points_xy must have shape (N, 2) with N >= 1, got {pts.shape}")
    if not np.isfinite(pts).all():
        raise ValueError("points_xy must be finite")
    origin = pts.mean(axis=0)  # centring keeps the projections well conditioned far from 0
    local = pts - origin
    try:
        outer = _not_inside_extremes(local)
        if outer is None:  # two candidate vertices at one point: qhull sees every point
            outer = np.arange(local.shape[0])
        hull = local[outer[ConvexHull(local[outer]).vertices]]
        edges = np.roll(hull, -1, axis=0) - hull
        lengths = np.hypot(edges[:, 0], edges[:, 1])
        axes = edges[lengths > 0] / lengths[lengths > 0, None]
    except QhullError:  # collinear or repeated points: no area, fall back to the principal axis
        hull = local
        _, _, vt = np.linalg.svd(local, full_matrices=False)
        axes = vt[:1] if np.linalg.norm(local) > 0 else np.array([[1.0, 0.0]])
    normals = np.stack([-axes[:, 1], axes[:, 0]], axis=1)
    along, across = hull @ axes.T, hull @ normals.T  # (M, E): every hull point on every edge frame
    lo_a, hi_a = along.min(axis=0), along.max(axis=0)
    lo_n, hi_n = across.min(axis=0), across.max(axis=0)
    best = int(np.argmin((hi_a - lo_a) * (hi_n - lo_n)))
    u, n = axes[best], normals[best]
    a0, a1, n0, n1 = lo_a[best], hi_a[best], lo_n[best], hi_n[best]
    corners = np.array([a0 * u + n0 * n, a1 * u + n0 * n, a1 * u + n1 * n, a0 * u + n1 * n])
    if (a1 - a0) < (n1 - n0):  # make corners[0] -> corners[1] the long side, still counter-clockwise
        corners = np.roll(corners, -1, axis=0)
    corners = corners + origin
    side_long = corners[1] - corners[0]
    side_short = corners[2] - corners[1]
    length, width = float(np.hypot(*side_long)), float(np.hypot(*side_short))
    angle = math.atan2(side_long[1], side_long[0])
    if angle <= -math.pi / 2:
        angle += math.pi
    elif angle > math.pi / 2:
        angle -= math.pi
    return length, width, corners.mean(axis=0), angle, corners


@jit
def _not_inside_extremes(local):
    """Indices, ascending, of the points (N, 2) that may be vertices of their convex hull: all but
    those inside the octagon of the points furthest along x, x + y, y, y - x, -x ... (each edge's
    left, by more than 1e-9 of the points' extent). Those lie strictly inside the hull, so qhull
    neither picks them (a hull vertex is always further from a facet) nor counts them in its
    tolerances (which come from the coordinates' extremes): it builds the same hull from the rest,
    vertex for vertex in the same order, at a fraction of the cost. None where two of the rest are
    the same point: which of the two qhull makes a vertex, and where it starts the hull, then
    depends on the points it saw."""
    n = local.shape[0]
    ext = np.zeros(8, np.intp)  # counter-clockwise round the hull, from the furthest along +x
    best = np.full(8, -np.inf)
    for i in range(n):
        x, y = local[i, 0], local[i, 1]
        for k, along in enumerate((x, x + y, y, y - x, -x, -x - y, -y, x - y)):
            if along > best[k]:
                best[k], ext[k] = along, i
    corners = 0  # the octagon without repeated corners (a point furthest along two directions)
    for k in range(8):
        if ext[k] != ext[corners - 1 if corners else 7]:
            ext[corners] = ext[k]
            corners += 1
    extent = max(best[0] + best[4], best[2] + best[6])
    edges = np.empty((corners, 5))  # start x, y, direction x, y, the margin times its length
    for e in range(corners):
        a, b = ext[e], ext[e + 1 if e + 1 < corners else 0]
        ex, ey = local[b, 0] - local[a, 0], local[b, 1] - local[a, 1]
        edges[e] = local[a, 0], local[a, 1], ex, ey, 1e-9 * extent * np.hypot(ex, ey)
    keep = np.empty(n, np.intp)
    count = 0
    for i in range(n):
        inside = corners >= 3
        for e in range(corners if inside else 0):
            ax, ay, ex, ey, margin = edges[e]
            if not ex * (local[i, 1] - ay) - ey * (local[i, 0] - ax) > margin:
                inside = False
                break
        if not inside:
            keep[count] = i
            count += 1
    keep = keep[:count].copy()
    order = keep[np.argsort(local[keep, 0])]
    for j in range(1, count):  # a repeat: the same x as one of the run of equal x before it, and y
        i = j - 1
        while i >= 0 and local[order[i], 0] == local[order[j], 0]:
            if local[order[i], 1] == local[order[j], 1]:
                return None
            i -= 1
    return keep
