"""The frame's shortcuts give what they stand for bit for bit: the render's noise draw inside the
sensor kernel the frame, and the camera's generator, that numpy's own draw of the levels
(rng.integers) gives; the minimum-area rectangle from the points qhull needs what it gives from
every point."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import box_field

from dough_cli import geometry
from dough_cli.backends.sim import render
from dough_cli.backends.sim.render import DepthRenderer
from dough_cli.config import CameraConfig
from dough_cli.perception import table


@pytest.mark.parametrize("half_kept", [False, True])
@pytest.mark.parametrize("invalid_fraction", [0.0, 0.005])
def test_the_drawn_frame_and_the_draws_after_it_are_numpys(monkeypatch, half_kept, invalid_fraction):
    renderer = DepthRenderer(CameraConfig(invalid_fraction=invalid_fraction), table_z=0.0)
    field = box_field(0.4, 0.0, 0.05, 0.03, 0.02)
    fast, plain = np.random.default_rng(11), np.random.default_rng(11)
    for rng in (fast, plain):
        if half_kept:  # a 32-bit draw leaves the other half of a 64-bit output kept back
            rng.integers(0, 2**32 - 1, dtype=np.uint32)
    frames = [renderer.render(field, fast) for _ in range(3)]
    monkeypatch.setattr(render, "_RAW_QUARTERS", False)  # numpy draws the levels: rng.integers
    for frame in frames:
        assert frame.depth.tobytes() == renderer.render(field, plain).depth.tobytes()
    assert fast.bit_generator.state["has_uint32"] == plain.bit_generator.state["has_uint32"]
    after = [(r.integers(0, 2**16, 7, dtype=np.uint16), r.binomial(1000, 0.3), r.random(3))
             for r in (fast, plain)]  # fmt: skip
    assert all(np.array_equal(a, b) for a, b in zip(*after, strict=True))


def test_the_kernels_pcg64_is_numpys_for_many_states():
    """Random 128-bit states and increments: the levels are the raw outputs' 16-bit quarters."""
    seeds = np.random.default_rng(0)
    empty = np.empty(0, np.intp)
    quantiles = np.arange(65536, dtype=np.float32)
    for _ in range(50):
        bits = np.random.PCG64(int(seeds.integers(2**62)))
        state = bits.state
        state["state"]["state"] = int(seeds.integers(2**63)) << 65 | int(seeds.integers(2**63))
        bits.state = state
        size = 4 * int(seeds.integers(1, 200))
        draw, levels = render._pcg64_draw(bits.state), np.empty(size, np.uint16)
        ones = np.ones(size, np.float32)
        render._sensor_raw(draw, levels, quantiles, ones, ones, empty, empty.astype(np.float32),
                           empty.astype(bool), np.float32(0), *np.float32([0, 1e9, 1]))  # fmt: skip
        want = bits.random_raw(size // 4)
        assert levels.tobytes() == want.tobytes()
        assert render._pcg64_after(state, draw)["state"] == bits.state["state"]


def point_sets(rng):
    """Sets as perception and the sim's truth make them, and degenerate ones: noisy blobs and thin
    lines, lattices (axis-aligned, diagonal or turned) with cells left out, repeated points."""
    for _ in range(400):
        kind, n = rng.integers(5), int(rng.integers(1, 2000))
        if kind == 0:
            yield rng.normal(size=(n, 2)) * rng.uniform(1e-3, 0.1, 2) + rng.normal(size=2)
        elif kind == 1:  # on a line, within 1e-12 .. 1e-2 of it
            angle, t = rng.uniform(0, np.pi), rng.uniform(-0.1, 0.1, n)
            spread = rng.normal(size=(n, 2)) * 10 ** rng.uniform(-12, -2)
            yield np.c_[t * np.cos(angle), t * np.sin(angle)] + spread
        elif kind == 2:  # repeats
            yield rng.integers(0, int(rng.integers(2, 40)), size=(n, 2)) * 1e-3
        else:
            rows, cols = np.meshgrid(np.arange(rng.integers(1, 40)), np.arange(rng.integers(1, 30)))
            cells = np.stack([rows, cols], -1).reshape(-1, 2) * 7e-4 + rng.normal(size=2)
            angle = rng.uniform(0, 2 * np.pi) if kind == 3 else rng.choice([0, np.pi / 2, np.pi / 4])
            turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
            yield cells[rng.random(len(cells)) < rng.uniform(0.3, 1)] @ turn


def test_the_rectangle_from_the_points_that_may_be_vertices_is_the_one_from_all(monkeypatch):
    rng = np.random.default_rng(5)
    sets = [points for points in point_sets(rng) if len(points)]
    fast = [geometry.min_area_rectangle(points) for points in sets]
    kept = [geometry._not_inside_extremes(points - points.mean(axis=0)) for points in sets]
    assert sum(k is not None and len(k) < len(p) / 2 for k, p in zip(kept, sets, strict=True)) > 100
    monkeypatch.setattr(geometry, "_not_inside_extremes", lambda local: None)  # qhull sees every point
    for points, got in zip(sets, fast, strict=True):
        want = geometry.min_area_rectangle(points)
        assert all(np.asarray(a).tobytes() == np.asarray(b).tobytes() for a, b in zip(got, want, strict=True))


def test_the_strided_subsample_and_its_picks_are_numpys():
    """The plane's subsample: valid pixels of every stride-th row and column, and np.linspace's
    evenly spread picks of them, for sparse and full images and counts either side of the picks."""
    rng = np.random.default_rng(2)
    cases = [
        (np.ones((1, n), np.uint16), 1, m) for n in (1, 2, 3, 999, 1000, 1001, 4800) for m in (1, 2, 1000)
    ]
    for _ in range(300):
        shape, stride = rng.integers(1, 60, 2), int(rng.integers(1, 9))
        codes = rng.integers(1, 65535, shape) * (rng.random(shape) < rng.random())
        cases.append((codes.astype(np.uint16), stride, int(rng.integers(-1, 300))))
    scale = np.float32(0.000125)
    for raw, stride, picks in cases:
        grid = raw[::stride, ::stride]
        rows, cols = np.divmod(np.flatnonzero(grid > 0), grid.shape[1])
        want = [rows * stride, cols * stride, (grid[rows, cols].astype(np.float32) * scale).astype(float)]
        if picks >= 0:
            pick = np.linspace(0, rows.size - 1, min(picks, rows.size)).astype(np.intp)
            want = [x[pick] for x in want]
        count, *got = table._strided_valid(raw, stride, scale, picks)
        assert count == rows.size
        assert all(a.dtype == b.dtype and a.tobytes() == b.tobytes() for a, b in zip(got, want, strict=True))


def test_the_crop_of_the_field_is_numpys():
    """Dough anywhere on the field, at its edges too, over signed zeros: the crop, its padded grid
    and block maxima as numpy's slicing, padding and strided maxima give them."""
    rng = np.random.default_rng(4)
    for _ in range(200):
        field = np.where(rng.random(rng.integers(1, 40, 2)) < rng.random() ** 3, rng.random(), -0.0)
        z, padded, blocks, top, row0, col0 = render._crop(field)
        rows, cols = np.flatnonzero((field > 0).any(axis=1)), np.flatnonzero((field > 0).any(axis=0))
        if rows.size == 0:
            assert z.size == 0
            continue
        want = np.zeros((rows[-1] - rows[0] + 3, cols[-1] - cols[0] + 3), np.float32)
        r0, c0 = max(rows[0] - 1, 0), max(cols[0] - 1, 0)
        part = field[r0 : rows[-1] + 2, c0 : cols[-1] + 2]
        want[r0 - rows[0] + 1 :, c0 - cols[0] + 1 :][: part.shape[0], : part.shape[1]] = part
        assert (row0, col0) == (rows[0], cols[0]) and z.tobytes() == want.tobytes() and top == want.max()
        assert (
            padded[:-1, :-1].tobytes() == want.tobytes() and not padded[-1].any() and not padded[:, -1].any()
        )
        b = render._CULL_BLOCK_CELLS
        for (i, j), value in np.ndenumerate(blocks):
            assert value == want[b * i : b * i + b + 1, b * j : b * j + b + 1].max()
