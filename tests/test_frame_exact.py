"""The frame's shortcuts give what they stand for bit for bit: the minimum-area rectangle from the
points qhull needs what it gives from every point, and the compiled passes of the render and of
perception what numpy's expressions give."""

from __future__ import annotations

import numpy as np

from dough_cli import geometry
from dough_cli.backends.sim import render
from dough_cli.perception import table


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
