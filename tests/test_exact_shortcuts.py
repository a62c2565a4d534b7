"""The render's and the perception's shortcuts give exactly what the numpy or scipy they stand for
gives: the render's noise draw, the highest window's running means."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from dough_cli.backends.sim.render import _noise_levels
from dough_cli.perception.features import _window_mean


@pytest.mark.parametrize("size", [640 * 480, 8, 6])
@pytest.mark.parametrize("half_kept", [False, True])
def test_the_noise_levels_are_rng_integers_and_leave_the_same_draws_after_them(size, half_kept):
    """Whatever the generator kept back of its last 32-bit draw, and whatever the size."""
    fast, plain = np.random.default_rng(7), np.random.default_rng(7)
    if half_kept:  # a 32-bit draw leaves the other half of a 64-bit output kept back
        fast.integers(0, 2**32 - 1, dtype=np.uint32)
        plain.integers(0, 2**32 - 1, dtype=np.uint32)
    got = _noise_levels(fast, size)
    want = plain.integers(0, 65536, size=size, dtype=np.uint16)
    assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    after = [(r.binomial(size, 0.005), r.integers(0, size, size=5), r.random(3)) for r in (fast, plain)]
    assert all(np.array_equal(a, b) for a, b in zip(*after, strict=True))  # render's next draws, then any


def test_other_generators_draw_through_numpy():
    fast, plain = np.random.Generator(np.random.Philox(3)), np.random.Generator(np.random.Philox(3))
    assert _noise_levels(fast, 64).tobytes() == plain.integers(0, 65536, size=64, dtype=np.uint16).tobytes()


def test_the_window_means_are_scipys_uniform_filter_bit_for_bit():
    """Sparse images as the dough's pixels make them, of many shapes, heights and window sizes."""
    rng = np.random.default_rng(0)
    for _ in range(300):
        shape = tuple(rng.integers(1, 50, 2))
        image = np.where(rng.random(shape) < rng.random(), rng.random(shape) * 10 ** rng.uniform(-4, 0), 0.0)
        for size in (1, 2, 3, 5, 7):
            want = ndimage.uniform_filter(image, size=size, mode="constant")
            assert _window_mean(image, size).tobytes() == want.tobytes(), (shape, size)
