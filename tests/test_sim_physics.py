"""The dough physics against the properties the simulator must have (docs/simulator.md).

Fast versions of each property; the long measurements the docs quote come from scripts/sim_study.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from dough_cli.backends.sim.band import arc_drop, band_over, next_radius
from dough_cli.backends.sim.flow import axial_share, friction_offset
from dough_cli.backends.sim.physics import DoughLog, cylinder_log
from dough_cli.config import ActionBounds, DoughConfig, SimBackendConfig, load_config

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SIM = load_config(SimBackendConfig, CONFIGS / "sim.yaml")
BOUNDS = load_config(ActionBounds, CONFIGS / "actions.yaml")
COARSE = SIM.numerics.model_copy(
    update={"n_slices": 32, "n_angles": 24, "max_rotation_per_substep_deg": 45.0}
)
INCH = 0.0254


def dough(name: str) -> DoughConfig:
    return load_config(DoughConfig, CONFIGS / "doughs" / f"{name}.yaml")


def ball(name: str, seed: int = 0, shape_std: float = 0.0, numerics=SIM.numerics, band=SIM.band) -> DoughLog:
    return DoughLog(dough(name), band, numerics, np.random.default_rng(seed), shape_std)


def log_of(name: str, length: float) -> DoughLog:
    return cylinder_log(dough(name), SIM.band, SIM.numerics, length)


def roll_at_top(log: DoughLog, ell: float, delta: float, alpha: int = 1) -> tuple[float, float, float]:
    """One roll at the highest point within the paper's bounds; returns the change of (l, w, h) (m)."""
    l0, w0, h0, s_h, _ = log.local_state()
    ell = min(max(ell, w0), BOUNDS.ell_max)
    delta = min(max(delta, BOUNDS.delta_min), h0)
    log.roll(s_h, h0 - delta, ell, alpha, SIM.press_speed, SIM.roll_speed)
    l1, w1, h1, *_ = log.local_state()
    return l1 - l0, w1 - w0, h1 - h0


def random_lengths(log: DoughLog, rolls: int, rng: np.random.Generator) -> np.ndarray:
    """The paper's random exploration: ell ~ U[w, ell_max], delta ~ U[5 mm, h], alpha = +-1 per roll."""
    lengths = [log.length]
    for _ in range(rolls):
        _, w, h, _, _ = log.local_state()
        ell = rng.uniform(w, BOUNDS.ell_max)
        delta = rng.uniform(BOUNDS.delta_min, max(h, BOUNDS.delta_min))
        roll_at_top(log, ell, delta, 2 * int(rng.integers(2)) - 1)
        lengths.append(log.length)
    return np.array(lengths)


# ------------------------------------------------------------------------------- conservation
def test_volume_is_conserved_over_300_random_rolls():
    log = ball("A", seed=3, shape_std=0.03, numerics=COARSE)
    v0 = log.volume()
    lengths = random_lengths(log, 300, np.random.default_rng(3))
    assert lengths[-1] > 3 * lengths[0]  # the dough really was worked
    assert abs(log.volume() - v0) / v0 < 1e-9  # the issue asks for 1 %; the model keeps round-off


def test_remeshing_moves_the_volume_exactly_and_evens_the_slices():
    log = ball("A", numerics=COARSE)
    for i in range(4):
        roll_at_top(log, 0.08, 0.6 * log.local_state()[2], 1 if i % 2 else -1)
    r, ds = log.r.copy(), log.ds.copy()
    ds[10] *= 3.0  # one slice long enough to force a re-mesh, with its volume unchanged
    r[10] /= math.sqrt(3.0)
    log.set_shape(r, ds)
    v0, l0 = log.volume(), log.length
    log.remesh()
    assert np.allclose(log.ds, l0 / len(log.ds))
    assert log.volume() == pytest.approx(v0, rel=1e-12) and log.length == pytest.approx(l0, rel=1e-12)


# ------------------------------------------------------------------------------- symmetry, convergence
def test_rolling_back_is_the_mirror_image_of_rolling_forth():
    """A round log rolled with alpha = -1 ends as the mirror image (t -> -t) of the same log rolled
    with alpha = +1: its roll angle the opposite, its sections reflected, to round-off."""
    after = {}
    for alpha in (1, -1):
        log = cylinder_log(dough("A"), SIM.band, COARSE, 0.1)
        _, _, h, _, _ = log.local_state()
        report = log.roll(0.0, 0.5 * h, 0.07, alpha, SIM.press_speed, SIM.roll_speed)
        after[alpha] = log, report
    (forth, report), (back, report_back) = after[1], after[-1]
    assert abs(forth.theta) > 0.05  # it did turn
    assert back.theta == pytest.approx(-forth.theta, rel=1e-12)
    k = forth.r.shape[1]
    np.testing.assert_allclose(back.r, forth.r[:, (k // 2 - np.arange(k)) % k], rtol=1e-12)
    np.testing.assert_allclose(back.ds, forth.ds, rtol=1e-12)
    assert report_back.peak_force == pytest.approx(report.peak_force, rel=1e-12)


def test_one_roll_converges_as_the_sub_step_is_halved():
    """Halving the sub-step moves one roll's gain of l less and less: from 1.875 to 0.94 deg by a
    few per cent at most, and less than from 30 to 15 deg (docs/simulator.md, "Discretisation")."""
    gains = {}
    for deg in (30.0, 15.0, 1.875, 0.9375):
        numerics = SIM.numerics.model_copy(update={"max_rotation_per_substep_deg": deg, "n_angles": 48})
        row = []
        for name in ("A", "C"):
            for length in (0.06, 0.09, 0.12):
                log = cylinder_log(dough(name), SIM.band, numerics, length)
                _, _, h, s_h, _ = log.local_state()
                l0 = log.length
                log.roll(s_h, 0.5 * h, 0.07, 1, SIM.press_speed, SIM.roll_speed)
                row.append(log.length - l0)
        gains[deg] = np.array(row)
    assert np.all(gains[0.9375] > 0)
    coarse, fine = np.abs(gains[15.0] - gains[30.0]), np.abs(gains[0.9375] - gains[1.875])
    assert fine.sum() < 0.6 * coarse.sum()
    assert np.all(fine / gains[0.9375] < 0.03)


# ------------------------------------------------------------------------------- the response of one roll
def test_rolls_at_the_top_lengthen_a_log_and_more_force_lengthens_it_more():
    gain = {}
    for ell, frac in ((0.045, 0.5), (0.08, 0.5), (0.064, 0.5), (0.064, 0.75), (0.064, 1.0)):
        log = log_of("A", 0.1)
        gain[ell, frac] = roll_at_top(log, ell, frac * log.local_state()[2])[0]
    assert all(g > 0 for g in gain.values())
    assert gain[0.045, 0.5] < gain[0.08, 0.5]  # a longer band pulls harder
    assert gain[0.064, 0.5] < gain[0.064, 0.75] < gain[0.064, 1.0]  # so does a deeper press


def test_pressing_the_ball_down_to_the_table_rolls_it_out_round():
    """Fingertips at the table flatten the ball past what tips over, but the band's pull shears the
    flat: the deepest press lengthens most and the log stays round, as the paper's heuristic found."""
    moderate, hard = ball("A"), ball("A")
    dl_moderate, dw, _ = roll_at_top(moderate, 0.08, 0.75 * moderate.local_state()[2])
    assert dl_moderate > 5e-3 and dl_moderate > dw  # lengthens
    dl_hard, _, _ = roll_at_top(hard, 0.08, hard.local_state()[2])
    assert dl_hard > dl_moderate
    for i in range(4):
        roll_at_top(hard, 0.08, hard.local_state()[2], 1 if i % 2 else -1)
    l, w, h, *_ = hard.local_state()
    assert l > 2 * w and w / h < 1.3


def test_soft_dough_lengthens_more_than_stiff_dough_per_identical_roll():
    for start in (0.0, 0.1):
        for ell, frac in ((0.064, 0.5), (0.08, 0.8)):
            gains = {}
            for name in ("A", "C"):
                log = ball(name) if start == 0 else log_of(name, start)
                gains[name] = roll_at_top(log, ell, frac * log.local_state()[2])[0]
            assert gains["A"] > 1.5 * gains["C"] > 0


def test_a_5_mm_press_barely_changes_the_ball():
    for name in ("A", "C"):
        dl, dw, dh = roll_at_top(ball(name), 0.064, 0.005)
        assert abs(dl) < 5e-4 and abs(dw) < 5e-4 and abs(dh) < 1.5e-3


def test_a_50_g_ball_becomes_a_10_inch_log_under_a_strong_steady_policy():
    log = ball("A", shape_std=0.03)
    for i in range(80):
        if log.length >= 10 * INCH:
            break
        roll_at_top(log, BOUNDS.ell_max, 0.8 * log.local_state()[2], 1 if i % 2 else -1)
    length, w, h, *_ = log.local_state()
    assert length >= 10 * INCH
    assert w / h < 1.25  # still a log, not a slab


def test_logs_rolled_by_the_heuristic_are_nearly_round():
    log = ball("A", shape_std=0.03)
    goal = 4 * INCH
    z_g = 2 * math.sqrt(log.volume() / (math.pi * goal))
    for i in range(60):
        if log.length >= goal - 0.25 * INCH:
            break
        roll_at_top(log, 0.8 * BOUNDS.ell_max, log.local_state()[2] - z_g / 2, 1 if i % 2 else -1)
    length, w, h, *_ = log.local_state()
    assert length >= goal - 0.25 * INCH
    assert 0.9 < w / h < 1.25


# ------------------------------------------------------------------------------- diminishing progress
def test_random_exploration_slows_down():
    """Progress dies off as the log grows (the table's grip on ever more of it); where a ball must end
    (too long for the workspace) is the collect protocol's to say, not the physics'."""
    for seed in (1, 2):
        lengths = random_lengths(ball("A", seed, 0.03), 150, np.random.default_rng(seed))
        early = (lengths[50] - lengths[0]) / 50
        late = (lengths[150] - lengths[100]) / 50
        assert 0 < late < 0.5 * early


def test_stiff_dough_gets_less_far_than_soft_dough_under_random_exploration():
    reach = {}
    for name in ("A", "C"):
        reach[name] = random_lengths(ball(name, 4, 0.03), 60, np.random.default_rng(4))[-1]
    assert reach["C"] < 0.8 * reach["A"]


def test_the_table_sticking_is_what_bounds_a_long_log():
    """Without the dough's grip on the table the far parts of a long log slide freely: the same rolls
    lengthen it more. (A rule that stopped logs at some length would not depend on this.)"""
    gains = {}
    for m in (0.0, 0.7):
        material = dough("A").material.model_copy(update={"table_friction_factor": m})
        d = dough("A").model_copy(update={"material": material})
        log = cylinder_log(d, SIM.band, SIM.numerics, 0.25)
        gains[m] = sum(roll_at_top(log, 0.08, 0.8 * log.local_state()[2], a)[0] for a in (1, -1, 1))
    assert gains[0.7] < 0.8 * gains[0.0]


# ------------------------------------------------------------------------------- the band
def test_band_spans_are_tangent_to_a_rigid_round_top():
    """Over a rigid cylinder the band is two tangent spans and an arc: F = 2 T sin(theta)."""
    radius, centre, ell, z_f, k, rest = 0.01, 0.01, 0.06, 0.004, 150.0, 0.03
    psi = np.linspace(0.0, math.pi, 2001)
    tt, zz = radius * np.cos(psi), centre + radius * np.sin(psi)
    state = band_over(centre + radius, np.zeros_like(tt), tt, zz, z_f, ell, k, rest, SIM.numerics.min_span)
    dist = math.hypot(ell / 2, centre - z_f)
    theta = math.atan2(centre - z_f, ell / 2) + math.asin(radius / dist)
    length = 2 * math.sqrt(dist**2 - radius**2) + 2 * radius * math.sin(theta)  # arc counted as chord
    tension = k * (length - rest)
    assert state.theta == pytest.approx(theta, rel=1e-3)
    assert state.tension == pytest.approx(tension, rel=1e-3)
    assert state.force == pytest.approx(2 * tension * math.sin(theta), rel=1e-3)


def test_band_pulls_harder_when_longer_or_higher_and_not_at_all_when_slack():
    tt = np.linspace(-0.006, 0.006, 61)
    zz = np.full_like(tt, 0.012)
    arc = np.zeros_like(tt)

    def force(ell: float, z_f: float) -> float:
        return band_over(0.012, arc, tt, zz, z_f, ell, 150.0, 0.03, SIM.numerics.min_span).force

    assert force(0.08, 0.004) > force(0.05, 0.004) > 0
    assert force(0.05, 0.0) > force(0.05, 0.006)
    assert force(0.02, 0.011) == 0.0  # 20 mm apart with 1 mm of sag: shorter than the rest length


def test_membrane_radius_is_laplaces_law_and_the_arc_follows_it():
    assert next_radius(6.0, 0.02, 10e3, 1.0, 0.5) == pytest.approx(0.03)
    assert next_radius(6.0, 0.02, 1.0, 0.2, 0.5) == 0.2
    assert next_radius(0.0, 0.02, 10e3, 0.2, 0.05) == 0.05  # no tension: the radius is kept
    assert next_radius(6.0, 0.02, 0.0, 0.2, 0.05) == 0.05  # no pressure: likewise
    for t in (0.0, 0.003, 0.01, -0.02):
        assert arc_drop(t, 0.03, SIM.numerics.wall_slope) == pytest.approx(0.03 - math.sqrt(0.03**2 - t**2))
    beyond = arc_drop(0.031, 0.03, SIM.numerics.wall_slope)  # past the radius: down the wall
    assert beyond == pytest.approx(0.03 + 0.001 * SIM.numerics.wall_slope)


def test_a_taut_band_on_soft_dough_makes_a_flatter_contact_than_on_stiff_dough():
    radius = {}
    for name in ("A", "C"):
        log = ball(name)
        _, _, h, s_h, _ = log.local_state()
        log.press(s_h, h - 0.015, 0.064, 1.5, iterations=3)
        radius[name] = log.band_radius
    assert radius["A"] > 1.3 * radius["C"]


def test_the_roll_slab_split_follows_the_band_friction():
    """More grip between band and dough tips a pressed ball over its flat: it rolls instead of
    spreading. The capstan rule has no fixed width threshold."""
    widths = {}
    for mu in (0.6, 1.8):
        log = ball("A", band=SIM.band.model_copy(update={"friction": mu}))
        widths[mu] = roll_at_top(log, 0.064, 0.85 * log.local_state()[2])[1]
    assert widths[1.8] < widths[0.6]
    log = ball("A")
    limits = [log.rolling_fraction(0.02, 0.02, theta) for theta in (0.1, 0.6, 1.2)]
    assert limits[0] >= limits[1] >= limits[2]  # a steeper wrap grips less per unit load


def test_a_section_too_flat_to_tip_still_turns_by_plastic_shear():
    """A flat past the tipping limit drags a rigid section; dough shears once the band's pull beats
    the shear yield force of its flat, and then turns at most half as far as a rolling log."""
    log = ball("A")
    flat, height, theta, length = 0.04, 0.01, 0.6, 0.02
    assert log.rolling_fraction(flat, height, theta) == 0.0  # rigid: does not tip
    k_flat = log.sigma_y / math.sqrt(3.0) * flat * length  # N, the flat's shear yield force
    grip = math.tanh(SIM.band.friction * theta) / math.tan(theta)
    assert log.rolling_fraction(flat, height, theta, 0.9 * k_flat / grip, length) == 0.0
    assert log.rolling_fraction(flat, height, theta, 10 * k_flat / grip, length) == pytest.approx(0.5)
    weak, strong = (log.rolling_fraction(flat, height, theta, f * k_flat / grip, length) for f in (1.1, 1.3))
    assert 0.0 < weak < strong < 0.5
    round_log = log.rolling_fraction(0.002, height, theta, 10 * k_flat / grip, length)
    assert round_log == 1.0  # a section that tips rolls fully, whatever the shear


# ------------------------------------------------------------------------------- material
def test_part_of_an_indentation_springs_back_after_release():
    log = ball("A")
    _, _, h0, s_h, _ = log.local_state()
    contact = log.press(s_h, h0 - 0.01, 0.064, 1.0, iterations=3)
    loss = h0 - log.local_state()[2]
    indent = float(contact.indent.max())
    assert 0 < loss < indent
    springback = indent - loss
    assert springback == pytest.approx(dough("A").material.yield_strain * h0, rel=0.1)


def test_axial_share_is_least_resistance_with_a_friction_offset():
    square = axial_share(0.02, 0.02, 0.0)
    assert square == pytest.approx(0.5, abs=0.02)
    narrow = axial_share(0.02, 0.005, 0.0)
    assert narrow == pytest.approx(0.005 / (2 * 0.02), abs=0.02)  # escapes sideways, the short way
    blocked = axial_share(0.02, 0.02, 0.02)
    assert blocked == 0.0
    assert axial_share(0.02, 0.02, 0.005) < square  # a back-stress holds the axial flow back
    assert friction_offset(1e3, 0.01, 0.5, 1e4) == pytest.approx(1e3 * 0.01 / (2 * 0.5 * 1e4))


# ------------------------------------------------------------------------------- seeds and variation
def test_same_seed_same_dough_byte_for_byte_and_the_seed_matters():
    one, two, other = ball("A", 5, 0.03), ball("A", 5, 0.03), ball("A", 6, 0.03)
    assert np.array_equal(one.r, two.r) and not np.array_equal(one.r, other.r)
    for log in (one, two):
        rng = np.random.default_rng(9)
        for _ in range(3):
            log.flow_scale = float(math.exp(rng.normal(0.0, 0.05)))
            roll_at_top(log, 0.07, 0.6 * log.local_state()[2], 2 * int(rng.integers(2)) - 1)
    assert np.array_equal(one.r, two.r) and np.array_equal(one.ds, two.ds)


def test_per_roll_flow_stress_and_the_roll_direction_change_the_outcome():
    base, softer = log_of("A", 0.1), log_of("A", 0.1)
    softer.flow_scale = 0.9
    delta = 0.6 * base.local_state()[2]
    assert roll_at_top(softer, 0.07, delta)[0] > 1.05 * roll_at_top(base, 0.07, delta)[0]
    plus, minus = ball("A", 5, 0.03), ball("A", 5, 0.03)
    roll_at_top(plus, 0.07, 0.02, alpha=1)
    roll_at_top(minus, 0.07, 0.02, alpha=-1)
    assert not np.array_equal(plus.r, minus.r)
