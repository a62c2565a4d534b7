"""The physics and a Powell plan with numba's JIT off: the same source run as Python
(NUMBA_DISABLE_JIT=1), so that the kernels can be stepped through in a debugger and measured for
coverage, and so that what they compute does not hang on the compiler. A subset of the physics
tests and one of the planner's, chosen to run in seconds uncompiled (a roll is about 140 times
slower), in a subprocess with numpy's warnings as errors; `make test-nojit` runs it alone."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest

REPO = Path(__file__).resolve().parents[1]
SUBSET = [
    "tests/test_sim_press.py::test_the_band_force_balances_the_doughs_push_back",
    "tests/test_sim_press.py::test_a_band_above_the_dough_or_slack_touches_nothing",
    "tests/test_sim_press.py::test_a_press_in_the_middle_of_a_round_log_keeps_it_symmetric",
    "tests/test_sim_press.py::test_a_cut_keeps_each_slices_volume_and_its_area",
    "tests/test_sim_press.py::test_the_fixed_order_sums_are_the_sums_to_round_off",
    "tests/test_sim_press.py::test_a_surface_lowered_by_microns_loses_microns_even_at_the_horizontal",
    "tests/test_sim_press.py::test_the_flat_of_a_round_log_is_its_width_at_the_tolerance",
    "tests/test_sim_press.py::test_rolls_frames_palpation_and_the_indenter_raise_no_numpy_warning",
    "tests/test_sim_physics.py::test_remeshing_moves_the_volume_exactly_and_evens_the_slices",
    "tests/test_sim_physics.py::test_rolling_back_is_the_mirror_image_of_rolling_forth",
    "tests/test_sim_physics.py::test_band_spans_are_tangent_to_a_rigid_round_top",
    "tests/test_sim_physics.py::test_band_pulls_harder_when_longer_or_higher_and_not_at_all_when_slack",
    "tests/test_sim_physics.py::test_membrane_radius_is_laplaces_law_and_the_arc_follows_it",
    "tests/test_sim_physics.py::test_axial_share_is_least_resistance_with_a_friction_offset",
    "tests/test_bounded_powell.py::test_compiled_and_interpreted_plans_are_the_same_bit_for_bit[poly2]",
]


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="this is the subset's own run")
def test_the_physics_subset_passes_with_the_jit_off():
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    pytest_args = ["-o", "addopts=", "-q", "-W", "error", "-p", "no:cacheprovider"]
    cmd = [sys.executable, "-m", "pytest", *pytest_args, *SUBSET]
    run = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert f"{len(SUBSET)} passed" in run.stdout
