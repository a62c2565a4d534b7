"""One press of the band and the cut it makes, against the properties they must have: the band's
force balances the dough's push-back, a symmetric press keeps a symmetric log symmetric, a cut keeps
each slice's volume, the flat is the section's width at the table, and every numerical setting of
the config reaches the physics. test_sim_nojit.py runs the quick ones with numba's JIT off too."""

from __future__ import annotations

import copy
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from dough_cli.backends import make_backend
from dough_cli.backends.base import roll_motion
from dough_cli.backends.sim import section, sums
from dough_cli.backends.sim.contact import Contact
from dough_cli.backends.sim.indenter import indenter_force
from dough_cli.backends.sim.physics import DoughLog, cylinder_log
from dough_cli.config import ActionBounds, DoughConfig, SimBackendConfig, WorkspaceConfig, load_config
from dough_cli.config.sim import SimNumerics
from dough_cli.perception.features import Perceiver
from dough_cli.types import RollAction

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
SIM = load_config(SimBackendConfig, CONFIGS / "sim.yaml")
COARSE = SIM.numerics.model_copy(
    update={"n_slices": 32, "n_angles": 24, "max_rotation_per_substep_deg": 45.0}
)


def dough(name: str) -> DoughConfig:
    return load_config(DoughConfig, CONFIGS / "doughs" / f"{name}.yaml")


def press_rows(log: DoughLog, s_band: float) -> tuple[slice, np.ndarray]:
    """The slices a band at s_band reaches and their axial offsets from it, as DoughLog.press
    chooses them."""
    s = log.s_centers()
    reach = log.band.width / 2 + 2.5 * log.band.edge_radius
    i0, i1 = (int(i) for i in np.searchsorted(s, [s_band - reach, s_band + reach]))
    return slice(i0, i1), s[i0:i1] - s_band


def solve(log: DoughLog, s_band: float, z_f: float, ell: float, dt: float, numerics=None) -> Contact | None:
    """The force balance DoughLog.press solves, on a copy of the log (its cut is the copy's):
    the contact's balance fields are those of the log as it is."""
    log = copy.deepcopy(log)
    log.numerics = numerics or log.numerics
    return log.press(s_band, z_f, ell, dt)


def dough_force(log: DoughLog, s_band: float, contact: Contact) -> float:
    """F_dough = sum_i p_i c_i min(1, e_i / e_y,i) ds_i from the contact's own per-slice numbers."""
    idx, _ = press_rows(log, s_band)
    e_y = log.dough.material.yield_strain * log.lab(idx)[1].max(axis=1)
    q = contact.pressure * contact.chord * np.minimum(1.0, contact.indent / e_y)
    return float(np.sum(q * log.ds[idx]))


def worked_shapes(numerics: SimNumerics) -> list[DoughLog]:
    """A hand-rolled ball, the same ball after three rolls, and a stiff log with a bottom flat."""
    ball = DoughLog(dough("A"), SIM.band, numerics, np.random.default_rng(1), 0.03)
    worked = copy.deepcopy(ball)
    for alpha in (1, -1, 1):
        _, _, h, s_h, _ = worked.local_state()
        worked.roll(s_h, 0.4 * h, 0.08, alpha, SIM.press_speed, SIM.roll_speed)
    return [ball, worked, cylinder_log(dough("C"), SIM.band, numerics, 0.12, flat=0.01)]


def random_presses(numerics: SimNumerics, n: int, seed: int = 11):
    """(log, s_band, contact) for n random presses on each of the worked shapes that touch the dough:
    near the ends too, down to below the table, tight, typical and flat arcs, slow and fast."""
    rng = np.random.default_rng(seed)
    out = []
    for log in worked_shapes(numerics):
        length, _, h, s_h, _ = log.local_state()
        for _ in range(n):
            s_band = s_h + rng.uniform(-0.5, 0.5) * length / 2
            z_f, ell, dt = h * rng.uniform(-0.05, 0.95), rng.uniform(0.03, 0.1), 10.0 ** rng.uniform(-3, 0.5)
            log.band_radius = float(rng.choice((0.003, 0.02, 1.0)))
            log.flow_scale = float(math.exp(rng.normal(0.0, 0.1)))
            contact = solve(log, s_band, z_f, ell, dt)
            if contact is not None:
                out.append((log, s_band, z_f, ell, dt, contact))
    return out


# ------------------------------------------------------------------------------- the force balance
def test_the_band_force_balances_the_doughs_push_back():
    """Where the gap F_band - F_dough has a root, the balance ends within balance_tol of it; a few
    presses sit where the push-back jumps (a point entering the contact) and have no root, and the
    bracket closes on the jump instead."""
    presses = random_presses(COARSE, 8)
    gaps = [abs(c.force - dough_force(log, s, c)) / max(c.force, 1e-3) for log, s, *_, c in presses]
    assert len(gaps) >= 20
    assert np.mean(np.array(gaps) <= 10 * COARSE.balance_tol) >= 0.85
    assert max(gaps) < 0.05


def test_a_looser_balance_is_another_answer():
    """The tolerance is no decoration: at 2 % the same presses come out measurably elsewhere. (Nor
    is the answer unique: where the push-back is not monotone in the apex height the gap has more
    than one root in the bracket, and another tolerance may end the secant steps on another one.)"""
    loose = COARSE.model_copy(update={"balance_tol": 0.02, "balance_steps": 1})
    moved = [abs(solve(log, s, z_f, ell, dt, numerics=loose).apex - c.apex)
             for log, s, z_f, ell, dt, c in random_presses(COARSE, 6, seed=3)]  # fmt: skip
    assert max(moved) > 1e-6


def test_a_band_above_the_dough_or_slack_touches_nothing():
    log = worked_shapes(COARSE)[1]
    _, _, h, s_h, _ = log.local_state()
    assert solve(log, s_h, h + 1e-3, 0.06, 0.05) is None  # the fingertips above the dough
    # 20 mm apart and 1 mm below the top: the band is shorter than its rest length and pulls nothing.
    assert solve(log, s_h, h - 1e-3, 0.02, 0.05) is None
    barely = solve(log, s_h, h - 4e-3, 0.03, 0.05)
    assert barely is not None and barely.tension < 1.0


# ------------------------------------------------------------------------------- symmetry
def test_a_press_in_the_middle_of_a_round_log_keeps_it_symmetric():
    """A round log pressed at its middle from straight above is cut alike on both sides of the band
    and of its crest: mirror images to round-off, across the log and along it."""
    log = cylinder_log(dough("A"), SIM.band, COARSE, 0.1)
    _, _, h, _, _ = log.local_state()
    r0 = log.r.copy()
    contact = log.press(0.0, 0.5 * h, 0.06, 0.05, iterations=3)
    assert contact.plastic.size >= 2 and np.max(np.abs(log.r - r0) / r0) > 0.01  # it did cut
    k = log.r.shape[1]
    mirror = (k // 2 - np.arange(k)) % k  # psi -> pi - psi: t -> -t
    np.testing.assert_allclose(log.r[:, mirror], log.r, rtol=1e-9)
    np.testing.assert_allclose(log.r[::-1], log.r, rtol=1e-9)
    np.testing.assert_allclose(log.ds[::-1], log.ds, rtol=1e-9)
    assert abs(log.local_state()[4]) < 1e-9  # the crest still on the axis


# ------------------------------------------------------------------------------- the cut
def test_a_cut_keeps_each_slices_volume_and_its_area():
    cut = 0
    for log, s_band, z_f, ell, dt, _ in random_presses(COARSE, 4, seed=5):
        before = copy.deepcopy(log)
        log._strip = log.flats()
        contact = log.press(s_band, z_f, ell, dt)
        if contact is None or contact.plastic.size == 0:
            continue
        cut += 1
        rows = press_rows(before, s_band)[0].start + contact.plastic
        kept = before.area()[rows] * before.ds[rows]
        np.testing.assert_allclose(log.area()[rows] * log.ds[rows], kept, rtol=1e-15, atol=0)
        assert log.volume() == pytest.approx(before.volume(), rel=1e-14, abs=0)
        assert np.array_equal(log.area(), log.area(log.r))  # the stored areas are the radii's
    assert cut >= 5


def test_the_fixed_order_sums_are_the_sums_to_round_off():
    """The areas and back-stresses add their terms in one fixed order (sums.py); whatever the order,
    they are the exact sums to round-off, also past one block (the pairwise halves)."""
    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 8, 9, 96, 127, 128, 129, 300, 1024, 4099):
        x = rng.uniform(0.0, 0.02, n + 10)
        lo = int(rng.integers(0, 10))
        assert sums.pairwise_sum(x, lo, n) == pytest.approx(math.fsum(x[lo : lo + n]), rel=1e-14, abs=0)
        assert sums.sum_sq(x[:n]) == pytest.approx(math.fsum(x[:n] ** 2), rel=1e-14, abs=0)


def lowered_round_slice(lower: float) -> tuple[np.ndarray, np.ndarray]:
    """One round slice (radius 10 mm, 48 angles) whose whole upper boundary may keep only its own
    height less `lower` (m): its radii before and after the cut, (K,) (m)."""
    log = cylinder_log(dough("A"), SIM.band, COARSE.model_copy(update={"n_angles": 48}), 0.1)
    log.set_shape(np.full(log.r.shape, 0.01), log.ds)
    log.theta = 1e-3  # a boundary point just above the horizontal, as a turning log has them
    t, z = log.lab(slice(0, 1))
    before = log.r[0].copy()
    guards = (log.numerics.max_cut_share, log.numerics.min_radius)
    # alpha 1: nothing refills the sides
    section.cut(log.r, log.ds, log._area, np.array([0]), z - lower, np.zeros(1), np.ones(1), *log._trig(True),
                log.dphi, guards)  # fmt: skip
    return before, log.r[0]


def test_a_surface_lowered_by_microns_loses_microns_even_at_the_horizontal():
    """Lowering a round boundary by 5 um moves each point in by about 5 um sin(psi) (the normal
    shift of a circle), and no point by more than 5 um: the cut lands on the allowed curve, not on
    the horizontal line through a point's own allowed height (5 um / sin(psi), millimetres)."""
    lower = 5e-6
    before, after = lowered_round_slice(lower)
    psi = np.arange(before.size) * 2 * math.pi / before.size + 1e-3
    up = np.sin(psi) > 1e-6
    assert np.all(before - after <= lower * 1.01)
    np.testing.assert_allclose((before - after)[up], lower * np.sin(psi[up]), rtol=0.02, atol=2e-8)


def test_the_flat_of_a_round_log_is_its_width_at_the_tolerance():
    """A round log touches the table along a line: its flat is where its section is within
    flat_tol of the table, the chord 2 sqrt(2 R tol - tol^2), to the polygon's second-order error
    at any phase of the polygon (the vertices alone fall short by up to a vertex spacing)."""
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.12)
    radius, tol = float(np.median(log.r)), SIM.numerics.flat_tol
    exact = 2.0 * math.sqrt(2.0 * radius * tol - tol * tol)
    for eighth in range(8):
        log.theta = eighth / 8 * log.dphi
        assert float(np.median(log.flats())) == pytest.approx(exact, rel=0.03)


def test_a_tight_arc_on_a_thin_log_presses_the_band_as_it_lies():
    """A membrane radius under the log's half-width: the band presses the dough above it as it
    lies, its arc and then its straight spans to the fingertips, not the log's whole width."""
    log = cylinder_log(dough("C"), SIM.band, SIM.numerics, 0.09)
    _, width, h, s_h, _ = log.local_state()
    log.band_radius = 0.3 * width
    assert solve(log, s_h, 0.3 * h, 0.06, 0.05).chord.max() < 0.9 * width


def test_a_shallow_wide_press_on_a_ball_meets_the_dough():
    """Palpation's press: fingertips 30 mm out, 1 mm below the crest of a fresh ball. The spans
    leave the dough next to the crest, and the dough above them still pushes back: the contact is
    millimetres wide and carries the band."""
    log = DoughLog(dough("C"), SIM.band, SIM.numerics, np.random.default_rng(3), 0.03)
    _, _, h, s_h, _ = log.local_state()
    contact = log.press(s_h, h - 1e-3, 0.06, 0.1, iterations=3)
    assert contact.chord.max() > 5e-3
    assert contact.force > 0.1


# ------------------------------------------------------------------------------- the settings
# (field, value, whether it moves this press: a guard that does not bind changes nothing, as it
# should; the press: depth as a share of the height, fingertip distance m, membrane radius m)
SETTINGS = [
    ("max_cut_share", 0.005, True, 0.2, 0.07, 0.02),  # the press cuts about 1 % of a section
    ("max_cut_share", 1.0, False, 0.0, 0.07, 0.02),  # no cap: the configured one did not bind
    ("min_radius", 1.5e-2, True, 0.4, 0.07, 0.02),
    ("flat_tol", 3e-3, True, 0.4, 0.07, 0.02),
    ("radius_cap", 0.5, True, 0.4, 0.07, 1.0),
    ("radius_cap", 100.0, True, 0.4, 0.07, 1.0),
    ("min_squeeze", 0.9, True, 0.2, 0.07, 0.02),
    ("min_squeeze", 0.002, False, 0.0, 0.08, 0.02),  # nor did the configured floor
    ("balance_tol", 0.02, True, 0.4, 0.07, 0.02),
    ("balance_steps", 0, True, 0.2, 0.07, 0.02),  # the bracket's interpolation alone
    ("plastic_min", 1e-3, True, 0.4, 0.07, 0.02),
    ("wall_slope", 1.0, False, 0.4, 0.07, 0.003),  # the band's spans end the arc before its wall
    ("min_span", 0.03, True, 0.4, 0.06, 0.02),
]


def press_outcome(log: DoughLog, numerics: SimNumerics, depth: float, ell: float, radius: float):
    log = copy.deepcopy(log)
    log.numerics = numerics
    _, _, h, s_h, _ = log.local_state()
    log._strip, log.band_radius, log.flow_scale = log.flats(), radius, 1.0
    contact = log.press(s_h, depth * h, ell, 0.05, iterations=2)
    fields = ("force", "apex", "tension", "next_radius", "axial_share", "near_height", "near_flat")
    return np.concatenate([[getattr(contact, f) for f in fields], log.r.ravel(), log.ds])


@pytest.fixture(scope="module")
def worked_log() -> DoughLog:
    return worked_shapes(SIM.numerics)[1]


@pytest.mark.parametrize(("name", "value", "moves", "depth", "ell", "radius"), SETTINGS)
def test_each_numerical_setting_of_the_config_reaches_the_press(
    worked_log, name, value, moves, depth, ell, radius
):
    default = press_outcome(worked_log, SIM.numerics, depth, ell, radius)
    changed = press_outcome(worked_log, SIM.numerics.model_copy(update={name: value}), depth, ell, radius)
    change = np.max(np.abs(changed - default) / np.maximum(np.abs(default), 1e-6))
    assert change > 1e-6 if moves else change == 0.0, (name, change)


def test_a_press_follows_the_flow_stress_scale_of_its_roll(worked_log):
    """A press reads the flow stress scale (drawn per roll) at each press: a log pressed once at scale 1,
    then at 1.3, presses as a copy set to 1.3 before that press would."""
    base = copy.deepcopy(worked_log)
    _, _, h, s_h, _ = base.local_state()
    base._strip, base.flow_scale = base.flats(), 1.0
    base.press(s_h, 0.4 * h, 0.07, 0.05)  # its settings, at scale 1, are now those it holds
    outcomes = []
    for scale in (1.0, 1.3):
        log = copy.deepcopy(base)
        log.flow_scale = scale
        outcomes.append(log.press(s_h, 0.3 * h, 0.07, 0.05).force)
    fresh = copy.deepcopy(base)
    fresh.flow_scale = 1.3
    assert outcomes[1] != outcomes[0] and outcomes[1] == fresh.press(s_h, 0.3 * h, 0.07, 0.05).force


def test_the_roll_settings_reach_the_roll():
    """remesh_ratio and settle_step_deg act after the presses, at the end of a roll."""
    outcome = {}
    for update in ({}, {"remesh_ratio": 1.05}, {"settle_step_deg": 0.5}):
        log = DoughLog(dough("A"), SIM.band, SIM.numerics.model_copy(update=update), np.random.default_rng(2))
        _, _, h, s_h, _ = log.local_state()
        log.roll(s_h, 0.4 * h, 0.07, 1, SIM.press_speed, SIM.roll_speed)
        outcome[tuple(update)] = (log.ds.copy(), log.theta)
    default, remeshed, settled = outcome[()], outcome[("remesh_ratio",)], outcome[("settle_step_deg",)]
    assert not np.array_equal(remeshed[0], default[0]) and np.ptp(remeshed[0]) < 1e-12
    assert settled[1] != default[1]


# ------------------------------------------------------------------------------- no warnings
def test_rolls_frames_palpation_and_the_indenter_raise_no_numpy_warning():
    """With numpy's warnings as errors: no 0 * inf, no inf - inf, no division by zero anywhere in a
    collect-like run (rolls from a ball to a slab, frames, a palpation press, the indenter)."""
    cfg = SIM.model_copy(update={"numerics": COARSE})
    bounds, workspace = (
        load_config(ActionBounds, CONFIGS / "actions.yaml"),
        load_config(WorkspaceConfig, CONFIGS / "workspace.yaml"),
    )
    rng = np.random.default_rng(4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with make_backend(cfg, dough("B"), bounds, workspace) as backend:
            perceive = Perceiver()
            state = perceive(backend.reset(7))
            for i in range(6):
                deepest = state.h - bounds.tip_clearance
                delta = deepest if i >= 4 else rng.uniform(bounds.delta_min, deepest)  # the last ones squash
                action = RollAction(ell=rng.uniform(max(state.w, 0.035), bounds.ell_max), delta=delta)
                motion = roll_motion(state, action, 1 if i % 2 else -1, bounds, workspace, slack=1e-6)
                state = perceive(backend.execute(motion))
            backend.palpate(state.x_h, state.y_h, workspace.table_z + 0.5 * state.h, 0.06)
            backend.press_indenter(0.06, 0.004)
        indenter_force(SIM.band, 0.015, 0.04, 0.0, COARSE.min_span)
