"""The render's noise draw inside the sensor kernel gives the frame, and leaves the camera's
generator, as numpy's own draw of the levels (rng.integers) does."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import box_field

from dough_cli.backends.sim import render
from dough_cli.backends.sim.render import DepthRenderer
from dough_cli.config import CameraConfig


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
