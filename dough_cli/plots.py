"""Figures a person looks at instead of reading logs. matplotlib with the Agg backend only.

A depth frame is drawn as what perception made of it: the height of every valid pixel above the
table plane fitted to that frame, on a regular world x-y grid (mm, seen from above: +x right, +y
up, so the camera at -y looks up the page), cropped to the dough, with a colour bar in mm, the
perceived minimum-area rectangle and the highest point on top. A grid cell shows the highest pixel
that falls in it, so the map's peak is the tallest dough pixel perception saw; cells no pixel falls
in (the shadow behind a tall dough, a crease with no depth) stay blank.

Each figure comes from a function that returns the matplotlib Figure (`episode_figure`,
`frame_check_figure`) and one that saves it as a PNG (`plot_episode`, `plot_frame_check`), so that
tests can check what is drawn, not only that a file was written.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from .errors import PerceptionError  # noqa: E402
from .perception.camera import deproject_pixels, transform  # noqa: E402
from .perception.features import Features, extract_features  # noqa: E402
from .perception.table import TablePlane  # noqa: E402
from .runs import atomic_file  # noqa: E402
from .types import STATE_FIELDS, DepthFrame, DoughState  # noqa: E402
from .units import METRES_PER  # noqa: E402

INCH = METRES_PER["in"]
MM = 1e3  # mm per m

PERCEIVED_COLOUR = "red"
RECORDED_COLOUR = "white"
_CROP_MARGIN = 0.01  # m of table shown around the dough, at least
_CROP_SHARE = 0.15  # ... or this share of the dough's larger extent
_CELL_PER_PIXEL = 2.0  # grid cell side in pixel footprints: hardly a cell falls between two pixels


@dataclass(frozen=True)
class HeightMap:
    """Heights above a table plane on a regular world x-y grid, in mm.

    heights_mm: (ny, nx), row 0 at y_mm[0] (the bottom of the picture), NaN where no valid pixel
    falls in a cell; each cell holds the highest pixel in it. x_mm, y_mm: (lo, hi), the grid's outer
    edges (world x and y, mm); cell_mm: the cells' side (mm).
    """

    heights_mm: np.ndarray
    x_mm: tuple[float, float]
    y_mm: tuple[float, float]
    cell_mm: float

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(left, right, bottom, top) for imshow(origin="lower")."""
        return (*self.x_mm, *self.y_mm)


def pixel_heights(frame: DepthFrame, plane: TablePlane) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) of the frame's valid pixels (row-major order) and their heights above
    `plane` (N,) in m, by the plane's own per-pixel expression (`TablePlane.rise_per_depth`), so the
    dough pixels get the heights perception gave them, bit for bit."""
    raw = np.asarray(frame.depth)
    intr = frame.intrinsics
    pose = np.asarray(frame.world_from_camera, dtype=float)
    flat = np.flatnonzero(raw > 0)
    rows, cols = np.divmod(flat, intr.width)
    depth = raw.reshape(-1)[flat].astype(np.float32) * np.float32(frame.depth_scale)
    height = depth * plane.rise_per_depth(pose, intr, rows, cols)
    height += plane.height_coefficients(pose)[1]
    points = transform(pose, deproject_pixels(cols, rows, depth.astype(float), intr))
    return points, height.astype(float)


def dough_window(features: Features) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi), m: the world x-y box around the dough's points and its rectangle,
    with a margin of table around it, the same in x and y."""
    xy = np.concatenate([features.points[:, :2], features.corners[:, :2]])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    margin = max(_CROP_MARGIN, _CROP_SHARE * float(np.max(hi - lo)))
    return lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin


def height_map(frame: DepthFrame, plane: TablePlane, window: tuple[float, float, float, float]) -> HeightMap:
    """The frame's heights above `plane` on a grid over `window` (x_lo, x_hi, y_lo, y_hi; m), its
    cells 2 pixel footprints wide at the median depth of the pixels inside."""
    points, height = pixel_heights(frame, plane)
    x_lo, x_hi, y_lo, y_hi = window
    inside = (points[:, 0] >= x_lo) & (points[:, 0] < x_hi) & (points[:, 1] >= y_lo) & (points[:, 1] < y_hi)
    points, height = points[inside], height[inside]
    pose = np.asarray(frame.world_from_camera, dtype=float)
    depth = (points - pose[:3, 3]) @ pose[:3, 2] if points.size else np.array([0.5])
    cell = _CELL_PER_PIXEL * float(np.median(depth)) / frame.intrinsics.fx
    nx = max(1, int(np.ceil((x_hi - x_lo) / cell)))
    ny = max(1, int(np.ceil((y_hi - y_lo) / cell)))
    ix = np.minimum(((points[:, 0] - x_lo) / cell).astype(int), nx - 1)
    iy = np.minimum(((points[:, 1] - y_lo) / cell).astype(int), ny - 1)
    grid = np.full(ny * nx, -np.inf)
    np.maximum.at(grid, iy * nx + ix, height * MM)
    grid[np.isneginf(grid)] = np.nan
    return HeightMap(
        heights_mm=grid.reshape(ny, nx),
        x_mm=(x_lo * MM, (x_lo + nx * cell) * MM),
        y_mm=(y_lo * MM, (y_lo + ny * cell) * MM),
        cell_mm=cell * MM,
    )


def _closed(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x, y (mm) of a rectangle's corners (4, >=2; m), the first repeated to close it."""
    xy = np.asarray(corners)[[0, 1, 2, 3, 0], :2] * MM
    return xy[:, 0], xy[:, 1]


def state_rectangle(state: DoughState, like: Features) -> np.ndarray:
    """Corners (4, 3), m, of a `state.l` x `state.w` rectangle at the centre and angle of the
    rectangle in `like`: a state holds no angle or centre, so this is how its size compares with a
    perceived rectangle, not where it was."""
    corners = like.corners
    centre = corners.mean(axis=0)
    along = corners[1] - corners[0]
    across = corners[3] - corners[0]
    along = along / max(np.linalg.norm(along), 1e-12)
    across = across / max(np.linalg.norm(across), 1e-12)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    return centre + signs[:, :1] * (state.l / 2) * along + signs[:, 1:] * (state.w / 2) * across


def _describe(state: DoughState) -> str:
    return f"l {state.l * MM:.0f} x w {state.w * MM:.0f} mm, h {state.h * MM:.0f} mm"


def plot_perceived_frame(
    ax,
    frame: DepthFrame,
    features: Features | None = None,
    *,
    title: str = "",
    vmax_mm: float | None = None,
) -> HeightMap | None:
    """Draw `frame` on `ax` as perceived: its height map above the table plane (mm), cropped to the
    dough, the perceived rectangle (red outline) and highest point (red +), axes in world mm.

    features: what perception found in `frame` (None: `extract_features(frame)`). vmax_mm: the top
    of the colour scale (None: the map's highest cell). Returns the height map drawn, or None when
    perception fails on the frame: then the raw depth image is drawn with the reason."""
    if features is None:
        try:
            features = extract_features(frame)
        except PerceptionError as exc:
            _raw_depth_panel(ax, frame, title, str(exc))
            return None
    hmap = height_map(frame, features.plane, dough_window(features))
    top = vmax_mm if vmax_mm is not None else float(np.nanmax(hmap.heights_mm))
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85")
    image = ax.imshow(hmap.heights_mm, origin="lower", extent=hmap.extent, cmap=cmap, vmin=0.0,
                      vmax=max(top, 1.0), interpolation="nearest")  # fmt: skip
    ax.figure.colorbar(image, ax=ax, shrink=0.85, label="height above the table (mm)")
    state = features.state
    ax.plot(*_closed(features.corners), "-", color=PERCEIVED_COLOUR, lw=1.5,
            label=f"perceived rectangle: {state.l * MM:.0f} x {state.w * MM:.0f} mm")  # fmt: skip
    ax.plot([state.x_h * MM], [state.y_h * MM], "+", color=PERCEIVED_COLOUR, ms=12, mew=2,
            label=f"perceived highest point: h {state.h * MM:.1f} mm")  # fmt: skip
    ax.set_xlim(*hmap.x_mm)
    ax.set_ylim(*hmap.y_mm)
    ax.set_aspect("equal")
    ax.set_xlabel("world x (mm)")
    ax.set_ylabel("world y (mm)")
    ax.set_title(title, fontsize=9)
    return hmap


def _raw_depth_panel(ax, frame: DepthFrame, title: str, reason: str) -> None:
    depth = frame.depth_m()
    if np.isfinite(depth).any():
        ax.imshow(depth, cmap="viridis_r")
    ax.text(0.5, 0.5, "perception failed:\n" + textwrap.fill(reason, 40), transform=ax.transAxes, ha="center",
            va="center", fontsize=8, color="black", bbox={"facecolor": "white", "alpha": 0.8})  # fmt: skip
    ax.set_title(f"{title} (raw depth)", fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])


def _perceive(frame: DepthFrame, features: Features | None) -> Features | None:
    if features is not None:
        return features
    try:
        return extract_features(frame)
    except PerceptionError:
        return None


def episode_figure(
    states: list[DoughState],
    actions: list[tuple[float, float]],
    goal: DoughState,
    epsilon: float,
    first_frame: DepthFrame,
    last_frame: DepthFrame,
    title: str,
    *,
    first_features: Features | None = None,
    last_features: Features | None = None,
) -> Figure:
    """(l, w, h) per step against the goal, the actions chosen, and the first and last frames as
    height maps with what perception found on them (see `plot_perceived_frame`). Axes, in order:
    state per step, action per step, first frame, last frame (then the two colour bars).

    states: the observed states, one more than `actions` (m); actions: (ell, delta) per step (m).
    first_features, last_features: perception's result on the frames (None: perceived here, each
    against a table plane fitted to that frame).
    """
    fig = plt.figure(figsize=(12.4, 6.2), dpi=110, layout="constrained")  # at most 2:1
    grid = fig.add_gridspec(2, 3, width_ratios=[1.3, 1, 1])
    ax_state = fig.add_subplot(grid[0, 0])
    ax_act = fig.add_subplot(grid[1, 0], sharex=ax_state)
    ax_first = fig.add_subplot(grid[:, 1])
    ax_last = fig.add_subplot(grid[:, 2])
    steps = np.arange(len(states))
    arr = np.array([s.lwh for s in states]).reshape(-1, 3) / INCH
    colours = {"l": "tab:blue", "w": "tab:orange", "h": "tab:green"}
    for j, name in enumerate("lwh"):
        ax_state.plot(steps, arr[:, j], "o-", ms=3, color=colours[name], label=name)
        ax_state.axhline(goal.lwh[j] / INCH, ls="--", lw=1, color=colours[name])
    ax_state.set_ylabel("size, dashed: goal (in)")
    ax_state.tick_params(labelbottom=False)  # the steps are read off the actions below
    ax_state.legend(loc="center right", fontsize=8)
    ax_state.set_title(f"state against the goal (epsilon = {epsilon / INCH:.2f} in)", fontsize=9)
    if actions:
        act = np.array(actions) * MM
        edges = np.arange(len(act) + 1)  # the action of step k takes the state from k to k + 1
        ax_act.stairs(act[:, 0], edges, label="ell (band length)", lw=1.5, baseline=None)
        ax_act.stairs(act[:, 1], edges, label="delta (press depth)", lw=1.5, baseline=None)
        ax_act.legend(fontsize=8)
    ax_act.set_ylabel("action (mm)")
    ax_act.set_xlabel("step (count)")
    for ax in (ax_state, ax_act):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    first = _perceive(first_frame, first_features)
    last = _perceive(last_frame, last_features)
    # One colour scale for both frames: the same colour is the same height in either.
    tops = [float(f.heights.max()) * MM for f in (first, last) if f is not None]
    vmax = max(tops) if tops else None
    for ax, frame, found, name, step in ((ax_first, first_frame, first, "first", 0),
                                         (ax_last, last_frame, last, "last", len(states) - 1)):  # fmt: skip
        label = f"{name} frame (step {step})"
        if found is not None:
            label += f": {_describe(found.state)}\nred: perceived rectangle, + highest point"
        plot_perceived_frame(ax, frame, found, title=label, vmax_mm=vmax)
    fig.suptitle(title, fontsize=10)
    return fig


def plot_episode(path: Path | str, *args, **kwargs) -> Path:
    """`episode_figure(*args, **kwargs)` as one PNG."""
    return save_figure(episode_figure(*args, **kwargs), path)


def frame_check_figure(
    frame: DepthFrame,
    recorded_state: DoughState,
    perceived_features: Features | None = None,
    title: str = "",
) -> Figure:
    """A recorded frame checked again: its height map with the re-perceived rectangle and highest
    point (red), the recorded highest point (white x) and the recorded l x w drawn at the perceived
    centre and angle (white dashes; a state holds no angle), and a table of recorded against
    re-perceived numbers (mm). perceived_features: None perceives the frame here. Axes, in order:
    the frame, the table of numbers (then the colour bar)."""
    features = _perceive(frame, perceived_features)
    fig = plt.figure(figsize=(10.5, 5.6), dpi=110, layout="constrained")
    ax_map, ax_text = fig.subplots(1, 2, width_ratios=[1.6, 1])
    rec = recorded_state
    drawn = plot_perceived_frame(ax_map, frame, features, title="re-perceived frame")
    if drawn is not None and features is not None:
        ax_map.plot(*_closed(state_rectangle(rec, features)), "--", color=RECORDED_COLOUR, lw=1.5,
                    label=f"recorded l x w: {rec.l * MM:.0f} x {rec.w * MM:.0f} mm\n"
                          "(at the perceived centre and angle)")  # fmt: skip
        ax_map.plot([rec.x_h * MM], [rec.y_h * MM], "x", color=RECORDED_COLOUR, ms=10, mew=2,
                    label=f"recorded highest point: h {rec.h * MM:.1f} mm")  # fmt: skip
    ax_text.axis("off")
    ax_text.text(0.0, 0.95, state_table(rec, features.state if features is not None else None),
                 family="monospace", fontsize=9, va="top", transform=ax_text.transAxes)  # fmt: skip
    handles, labels = ax_map.get_legend_handles_labels()
    if handles:  # beside the map, not over it
        ax_text.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, 0.55), fontsize=8,
                       facecolor="0.6", framealpha=1.0)  # fmt: skip
    fig.suptitle(title, fontsize=10)
    return fig


def state_table(recorded: DoughState, perceived: DoughState | None) -> str:
    """Lines of recorded, re-perceived and their difference per state field (mm)."""
    lines = [f"(mm) {'recorded':>9} {'perceived':>9} {'change':>7}"]
    for name in STATE_FIELDS:
        r = getattr(recorded, name) * MM
        if perceived is None:
            lines.append(f"{name:4} {r:9.1f} {'-':>9} {'-':>7}")
        else:
            p = getattr(perceived, name) * MM
            lines.append(f"{name:4} {r:9.1f} {p:9.1f} {p - r:+7.1f}")
    if perceived is None:
        lines.append("perception failed on this frame")
    return "\n".join(lines)


def plot_frame_check(path: Path | str, *args, **kwargs) -> Path:
    """`frame_check_figure(*args, **kwargs)` as one PNG."""
    return save_figure(frame_check_figure(*args, **kwargs), path)


def save_figure(fig: Figure, path: Path | str, dpi: float | str = "figure") -> Path:
    """Write `fig` to `path` as PNG at `dpi` (folders made as needed; atomically, so a full disk leaves
    the old file or none, never half a picture) and free it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        with atomic_file(path, binary=True) as f:
            fig.savefig(f, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return path
