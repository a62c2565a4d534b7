"""The compiled press (dough_cli/backends/sim/kernels.py, kernels_cut.py) against the numpy reference.

Shapes come from real rolls on the numpy path (a ball, worked logs, a squashed slab); every press is
then solved on both paths from the same inputs. The kernels repeat numpy's arithmetic, so the paths
agree to round-off: the tolerances below are ~1e6 times tighter than any physical effect. The shape
kernels (lab frame, flats) are exact operations and must give numpy's bits; the cut sums areas in
numpy's einsum order, which gives its bits on x86-64 wheels, but is held to round-off only.
"""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from dough_cli import compiled
from dough_cli.backends.sim import band as band_module
from dough_cli.backends.sim import contact as contact_module
from dough_cli.backends.sim import kernels, kernels_cut
from dough_cli.backends.sim import physics as physics_module
from dough_cli.backends.sim.contact import Contact, solve_contact
from dough_cli.backends.sim.flow import two_end_share
from dough_cli.backends.sim.physics import GRAVITY, DoughLog, cylinder_log
from dough_cli.config import DoughConfig, SimBackendConfig, load_config
from dough_cli.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"
SIM = load_config(SimBackendConfig, CONFIGS / "sim.yaml")
RTOL = 1e-10  # relative, on forces, heights, per-slice arrays
ATOL_M = 1e-15  # metres: where a length is zero on one path, it is at most this on the other
CUT_RTOL = 1e-13  # the cut alone, from the same inputs: a few ulp of an area sum, no solve in between
VOLUME_RTOL = 1e-15  # A ds of a cut slice, before against after: the rounding of ds *= a0 / area
SCALAR_FIELDS = ("force", "apex", "band_theta", "tension", "next_radius", "length")
ARRAY_FIELDS = ("cut_bottom", "chord", "thickness", "pressure", "indent")


def dough(name: str) -> DoughConfig:
    return load_config(DoughConfig, CONFIGS / "doughs" / f"{name}.yaml")


def press_inputs(log: DoughLog, s_band: float) -> tuple:
    """(idx, rel, t, z) for a band at s_band, chosen as DoughLog.press chooses them."""
    s = log.s_centers()
    reach = log.band.width / 2 + 2.5 * log.band.edge_radius
    i0, i1 = (int(i) for i in np.searchsorted(s, [s_band - reach, s_band + reach]))
    idx = slice(i0, i1)
    return (idx, s[idx] - s_band, *log.lab(idx))


def both_paths(log: DoughLog, *args) -> tuple[Contact | None, Contact | None]:
    with kernels.kernel_path("compiled"):
        compiled = solve_contact(log, *args)
    with kernels.kernel_path("numpy"):
        reference = solve_contact(log, *args)
    return compiled, reference


def assert_same_contact(compiled: Contact | None, reference: Contact | None) -> None:
    assert (compiled is None) == (reference is None)
    if reference is None:
        return
    for name in SCALAR_FIELDS:
        assert getattr(compiled, name) == pytest.approx(getattr(reference, name), rel=RTOL, abs=ATOL_M), name
    assert compiled.settled == reference.settled
    assert np.array_equal(compiled.plastic, reference.plastic)
    for name in ARRAY_FIELDS:
        np.testing.assert_allclose(getattr(compiled, name), getattr(reference, name), rtol=RTOL, atol=ATOL_M)
    # allow_top: inf off the band's columns (the same columns on both paths), heights on them.
    free = np.isinf(reference.allow_top)
    assert np.array_equal(np.isinf(compiled.allow_top), free)
    np.testing.assert_allclose(compiled.allow_top[~free], reference.allow_top[~free], rtol=RTOL, atol=ATOL_M)


def roll_at_top(log: DoughLog, ell: float, delta: float, alpha: int) -> None:
    _, _, h, s_h, _ = log.local_state()
    log.roll(s_h, h - delta, ell, alpha, SIM.press_speed, SIM.roll_speed)


@pytest.fixture(scope="module")
def shapes() -> list[DoughLog]:
    """Varied doughs, worked on the numpy path: a fresh ball, the same ball after 1 to 3 random
    rolls, a stiff log with a bottom flat, and a ball squashed into a slab."""
    out = []
    rng = np.random.default_rng(7)
    with kernels.kernel_path("numpy"):
        log = DoughLog(dough("A"), SIM.band, SIM.numerics, np.random.default_rng(1), 0.03)
        out.append(copy.deepcopy(log))
        for _ in range(3):
            _, w, h, _, _ = log.local_state()
            log.flow_scale = float(math.exp(rng.normal(0.0, 0.05)))
            roll_at_top(log, rng.uniform(max(w, 0.035), 0.1), rng.uniform(0.005, h), int(rng.choice((-1, 1))))
            out.append(copy.deepcopy(log))
        out.append(cylinder_log(dough("C"), SIM.band, SIM.numerics, 0.12, flat=0.01))
        slab = DoughLog(dough("A"), SIM.band, SIM.numerics, np.random.default_rng(2), 0.03)
        for i in range(3):
            roll_at_top(slab, 0.08, slab.local_state()[2], 1 if i % 2 else -1)
        _, w, h, *_ = slab.local_state()
        assert w / h > 2.0  # it really is a slab
        out.append(slab)
    return out


def test_the_compiled_press_is_the_numpy_press_on_real_shapes(shapes):
    rng = np.random.default_rng(11)
    solved = missed = 0
    for log in shapes:
        length, _, h, s_h, _ = log.local_state()
        for _ in range(24):
            s_band = s_h + rng.uniform(-0.6, 0.6) * length / 2  # also near the ends of the log
            z_f = h * rng.uniform(-0.05, 0.95)  # down to just below the table
            ell, dt = rng.uniform(0.03, 0.1), 10.0 ** rng.uniform(-3, 0.5)
            log.band_radius = rng.choice((0.003, 0.02, 1.0))  # the arc: tight, typical, capped (flat)
            log.flow_scale = float(math.exp(rng.normal(0.0, 0.1)))
            args = press_inputs(log, s_band)
            if args[1].size == 0:
                continue
            compiled, reference = both_paths(log, *args, z_f, ell, dt)
            assert_same_contact(compiled, reference)
            solved += reference is not None
            missed += reference is None
    assert solved > 100  # most of them touch the dough
    assert kernels.solve_press.signatures  # and the compiled kernel really ran


def test_a_band_above_the_dough_or_slack_touches_nothing_on_both_paths(shapes):
    log = shapes[2]
    _, _, h, s_h, _ = log.local_state()
    args = press_inputs(log, s_h)
    # Fingertips above the dough: no boundary point lies above them.
    assert both_paths(log, *args, h + 1e-3, 0.06, 0.05) == (None, None)
    # 20 mm apart and 1 mm below the top: the band is shorter than its rest length and pulls nothing.
    assert both_paths(log, *args, h - 1e-3, 0.02, 0.05) == (None, None)
    # Barely taut: it touches, and both paths agree on how little it presses.
    compiled, reference = both_paths(log, *args, h - 4e-3, 0.03, 0.05)
    assert reference is not None and reference.tension < 1.0
    assert_same_contact(compiled, reference)


def test_the_comparison_can_fail():
    """A change of 1e-8 in the yield stress is far below any physical effect and still fails the
    comparison: the tolerances above are not loose enough to pass anything."""
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.1)
    _, _, h, s_h, _ = log.local_state()
    args = (*press_inputs(log, s_h), 0.5 * h, 0.064, 0.05)
    with kernels.kernel_path("numpy"):
        reference = solve_contact(log, *args)
        log.sigma_y *= 1.0 + 1e-8
        nudged = solve_contact(log, *args)
    with pytest.raises(AssertionError):
        assert_same_contact(nudged, reference)


def back_stress(log: DoughLog, idx: slice, contact: Contact) -> np.ndarray:
    """The (2, p) back-stress on the patch's two end faces, as DoughLog._axial_share builds it."""
    mat = log.dough.material
    first, last = idx.start + int(contact.plastic[0]), idx.start + int(contact.plastic[-1])
    resist = mat.table_friction * log.area() * log.ds * (log.dough.density_kg_m3 * GRAVITY)
    stick = mat.table_friction_factor * log.sigma_y * log.flow_scale / math.sqrt(3.0)
    resist = resist + stick * log._strip * log.ds
    sides = np.array([resist[:first].sum(), resist[last + 1 :].sum()])
    return sides[:, None] / log.area()[idx][contact.plastic][None]


def test_the_compiled_axial_share_is_the_numpy_one_on_real_contacts(shapes):
    mu = 0.5 * (dough("A").material.table_friction + SIM.band.friction)
    checked = 0
    for log in shapes:
        length, _, h, s_h, _ = log.local_state()
        log._strip = log.flats()  # as in a roll: the strips the log sticks to the table with
        for s_band, z_f in ((s_h, 0.4 * h), (s_h + 0.2 * length, 0.6 * h), (s_h, 0.05 * h)):
            args = press_inputs(log, s_band)
            with kernels.kernel_path("numpy"):
                contact = solve_contact(log, *args, z_f, 0.07, 0.05)
            if contact is None or contact.plastic.size == 0:
                continue
            p = contact.plastic
            share_args = (contact.length, contact.chord[p], contact.thickness[p], contact.pressure[p])
            back = back_stress(log, args[0], contact)
            compiled = two_end_share(*share_args, back, mu)
            with kernels.kernel_path("numpy"):
                reference = two_end_share(*share_args, back, mu)
                # flow.two_end_share is what DoughLog._axial_share computes.
                assert np.array_equal(reference, log._axial_share(args[0], contact))
            np.testing.assert_allclose(compiled, reference, rtol=1e-12, atol=1e-15)
            checked += 1
    assert checked >= 10


def test_whole_rolls_give_the_same_dough_on_both_paths():
    starts = (
        DoughLog(dough("A"), SIM.band, SIM.numerics, np.random.default_rng(3), 0.03),
        cylinder_log(dough("C"), SIM.band, SIM.numerics, 0.09),
    )
    for start in starts:
        logs = {}
        for path in ("numpy", "compiled"):
            log, rng = copy.deepcopy(start), np.random.default_rng(5)
            lengths = []
            with kernels.kernel_path(path):
                for _ in range(4):
                    _, w, h, _, _ = log.local_state()
                    ell, delta = rng.uniform(max(w, 0.035), 0.1), rng.uniform(0.005, h)
                    roll_at_top(log, ell, delta, int(rng.choice((-1, 1))))
                    lengths.append(log.length)
            logs[path] = (log, np.array(lengths))
        (ref, ref_lengths), (comp, comp_lengths) = logs["numpy"], logs["compiled"]
        assert ref_lengths[-1] > 1.02 * start.length  # the rolls did work the dough
        np.testing.assert_allclose(comp_lengths, ref_lengths, rtol=1e-9)
        # The balance stops once the gap is under 1e-9 of the force; round-off may end it a secant
        # step sooner on one path, which leaves nanometres in a radius, never more.
        np.testing.assert_allclose(comp.r, ref.r, rtol=1e-8, atol=1e-8)
        assert comp.theta == pytest.approx(ref.theta, rel=1e-9, abs=1e-8)


# ------------------------------------------------------------------------------- the shape kernels
def real_cuts(shapes):
    """(log, idx, contact, alpha) for presses that cut, solved on the numpy path on every shape: at
    the top, off-centre and deep (where MAX_CUT_SHARE holds the cut back), with a tight arc too."""
    out = []
    with kernels.kernel_path("numpy"):
        for log in map(copy.deepcopy, shapes):  # the fixture's logs stay as they are
            length, _, h, s_h, _ = log.local_state()
            log._strip, log.flow_scale = log.flats(), 1.0
            for s_band, depth, ell, radius in (
                (s_h, 0.4, 0.07, 0.02), (s_h + 0.2 * length, 0.6, 0.05, 0.003), (s_h, 0.05, 0.09, 1.0),
            ):  # fmt: skip
                log.band_radius = radius
                idx, rel, t, z = press_inputs(log, s_band)
                contact = solve_contact(log, idx, rel, t, z, depth * h, ell, 0.05)
                if contact is not None and contact.plastic.size:
                    out.append((log, idx, contact, log._axial_share(idx, contact)))
    return out


def cut_on(path: str, log: DoughLog, idx: slice, contact: Contact, alpha: np.ndarray) -> DoughLog:
    p = contact.plastic
    log = copy.deepcopy(log)
    with kernels.kernel_path(path):
        log._cut(idx.start + p, contact.allow_top[p], contact.cut_bottom[p], alpha)
    return log


def assert_same_cut(compiled: DoughLog, reference: DoughLog, rtol: float = CUT_RTOL) -> None:
    for name in ("r", "ds", "_area"):
        comp, ref = getattr(compiled, name), getattr(reference, name)
        np.testing.assert_allclose(comp, ref, rtol=rtol, atol=0, err_msg=name)


def test_the_compiled_cut_is_the_numpy_cut_and_both_keep_the_volume(shapes):
    cuts = real_cuts(shapes)
    assert len(cuts) >= 12
    moved = 0.0
    for log, idx, contact, alpha in cuts:
        rows = idx.start + contact.plastic
        kept = log.area()[rows] * log.ds[rows]  # A ds of each cut slice
        compiled, reference = (cut_on(path, log, idx, contact, alpha) for path in ("compiled", "numpy"))
        assert_same_cut(compiled, reference)
        for after in (compiled, reference):
            np.testing.assert_allclose(after.area()[rows] * after.ds[rows], kept, rtol=VOLUME_RTOL, atol=0)
            assert after.volume() == pytest.approx(log.volume(), rel=1e-14, abs=0)
            # the stored areas are the areas of the new radii (the kernel's sum is numpy's einsum)
            np.testing.assert_allclose(after.area(), after.area(after.r), rtol=1e-15, atol=0)
        moved = max(moved, float(np.max(np.abs(reference.r - log.r) / log.r)))
    assert moved > 0.05  # the cuts really moved the dough
    assert kernels_cut.cut.signatures


def test_the_surface_top_cut_is_the_same_on_both_paths_and_keeps_the_volume(shapes, monkeypatch):
    monkeypatch.setattr(physics_module, "TOP_CUT", "surface")
    cuts = real_cuts(shapes)
    changed = 0
    for log, idx, contact, alpha in cuts:
        compiled, reference = (cut_on(path, log, idx, contact, alpha) for path in ("compiled", "numpy"))
        assert_same_cut(compiled, reference)
        assert reference.volume() == pytest.approx(log.volume(), rel=1e-14, abs=0)
        with monkeypatch.context() as plane:
            plane.setattr(physics_module, "TOP_CUT", "plane")
            changed += not np.array_equal(cut_on("numpy", log, idx, contact, alpha).r, reference.r)
    assert changed >= len(cuts) // 2  # the rule does move real cuts


def lowered_round_slice(lower: float, top_cut: str, monkeypatch) -> tuple[np.ndarray, np.ndarray]:
    """One round slice (radius 10 mm, 48 angles) whose whole upper boundary may keep only its own
    height less `lower` (m), cut by the TOP_CUT rule: the old and new radii, (K,) (m)."""
    monkeypatch.setattr(physics_module, "TOP_CUT", top_cut)
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.1)
    log.set_shape(np.full(log.r.shape, 0.01), log.ds)
    log.theta = 1e-3  # a boundary point just above the horizontal, as a turning log has them
    t, z = log.lab(slice(0, 1))
    before = log.r[0].copy()
    log._cut(np.array([0]), z - lower, np.zeros(1), np.ones(1))  # alpha 1: nothing refills the sides
    return before, log.r[0]


def test_a_surface_lowered_by_microns_loses_microns_even_at_the_horizontal(monkeypatch):
    """Lowering a round boundary by 5 um moves each point in by about 5 um sin(psi) (the normal
    shift of a circle), and no point by more than 5 um. The plane rule moves the point just above
    the horizontal by 5 um / sin(psi), millimetres: the flaw the surface rule removes."""
    lower = 5e-6
    before, after = lowered_round_slice(lower, "surface", monkeypatch)
    psi = np.arange(before.size) * 2 * math.pi / before.size + 1e-3
    up = np.sin(psi) > 1e-6
    assert np.all(before - after <= lower * 1.01)
    np.testing.assert_allclose((before - after)[up], lower * np.sin(psi[up]), rtol=0.02, atol=2e-8)
    before, after = lowered_round_slice(lower, "plane", monkeypatch)
    assert np.max(before - after) > 100 * lower


def test_an_unknown_wrap_is_refused(shapes, monkeypatch):
    monkeypatch.setattr(contact_module, "WRAP", "all")
    log = copy.deepcopy(shapes[2])
    with pytest.raises(ValueError, match="WRAP"):
        log.press(log.local_state()[3], 0.5 * log.local_state()[2], 0.07, 0.05)


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_a_tight_arc_on_a_thin_log_presses_the_band_as_it_lies(monkeypatch, path):
    """A membrane radius under the log's half-width: WRAP "section" counts the log's whole width as
    under the band (beyond R its arc is a wall, and the dough there is met at its own curvature);
    "profile" presses only the dough above the band as it lies, its arc and then its straight spans
    from where they leave the dough to the fingertips."""
    log = cylinder_log(dough("C"), SIM.band, SIM.numerics, 0.09)
    _, width, h, s_h, _ = log.local_state()
    chords = {}
    for wrap in ("section", "profile"):
        monkeypatch.setattr(contact_module, "WRAP", wrap)
        log.band_radius = 0.3 * width  # under the half-width
        idx, rel, t, z = press_inputs(log, s_h)
        with kernels.kernel_path(path):
            chords[wrap] = solve_contact(log, idx, rel, t, z, 0.3 * h, 0.06, 0.05).chord.max()
    assert chords["section"] == pytest.approx(width, rel=0.02)  # the whole width
    assert chords["profile"] < 0.9 * width


@pytest.mark.parametrize("wrap", ["section", "profile"])
def test_a_shallow_wide_press_on_a_ball_meets_the_dough(monkeypatch, wrap):
    """Palpation's press: fingertips 30 mm out, 1 mm below the crest of a fresh ball. The band's
    spans leave the dough next to the crest, and the dough above them still pushes back: the
    contact is millimetres wide and carries the band (a band that pressed only between the
    departure points met nothing here and read no stiffness)."""
    monkeypatch.setattr(contact_module, "WRAP", wrap)
    log = DoughLog(dough("C"), SIM.band, SIM.numerics, np.random.default_rng(3), 0.03)
    _, _, h, s_h, _ = log.local_state()
    contact = log.press(s_h, h - 1e-3, 0.06, 0.1, iterations=3)
    assert contact.chord.max() > 5e-3
    assert contact.force > 0.1


def polygon_width(t: np.ndarray, z: np.ndarray, height: float) -> float:
    """Width (m) of a closed polygon (t, z: (K,) m) at `height`: its edges crossed linearly."""
    t2, z2 = np.roll(t, -1), np.roll(z, -1)
    straddle = (z > height) != (z2 > height)
    cross = t[straddle] + (height - z[straddle]) / (z2[straddle] - z[straddle]) * (t2[straddle] - t[straddle])
    return float(cross.max() - cross.min())


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_the_interpolated_chord_is_the_polygons_width_at_the_apex(monkeypatch, path):
    """Under a flat band the chord of a slice is the width of its section at the apex height:
    CHORD "interpolated" finds it along the boundary's edges (to the band's tiny curvature), while
    "vertices" falls short by up to an angular step's worth."""
    monkeypatch.setattr(contact_module, "RADIUS_CAP", 1e4)  # a flat band: no arc to speak of
    monkeypatch.setattr(contact_module, "WRAP", "section")  # the band at the apex height all across
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.12)
    _, _, h, s_h, _ = log.local_state()
    log.band_radius = 1e3
    idx, rel, t, z = press_inputs(log, s_h)
    i = int(np.argmin(np.abs(rel)))
    errors = {}
    for chord in ("vertices", "interpolated"):
        monkeypatch.setattr(contact_module, "CHORD", chord)
        with kernels.kernel_path(path):
            contact = solve_contact(log, idx, rel, t, z, 0.5 * h, 0.06, 0.05)
        width = polygon_width(t[i], z[i], contact.apex)
        errors[chord] = abs(contact.chord[i] - width) / width
    assert errors["interpolated"] < 1e-4
    assert errors["vertices"] > 100 * errors["interpolated"]


@pytest.mark.parametrize("path", ["numpy", "compiled"])
def test_the_interpolated_flat_of_a_round_log_is_its_width_at_the_tolerance(monkeypatch, path):
    """A round log touches the table along a line: its flat is where its section is within FLAT_TOL
    of the table, the chord 2 sqrt(2 R tol - tol^2). FLAT "interpolated" finds it to the polygon's
    second-order error at any phase of the polygon; "vertices" falls short by up to a vertex spacing
    on each side, and by a different amount at each phase."""
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.12)
    radius, tol = float(np.median(log.r)), physics_module.FLAT_TOL
    exact = 2.0 * math.sqrt(2.0 * radius * tol - tol * tol)
    errors = {"vertices": [], "interpolated": []}
    for eighth in range(8):
        log.theta = eighth / 8 * log.dphi
        for flat in errors:
            monkeypatch.setattr(physics_module, "FLAT", flat)
            with kernels.kernel_path(path):
                errors[flat].append(abs(float(np.median(log.flats())) - exact) / exact)
    assert max(errors["interpolated"]) < 0.03
    assert max(errors["vertices"]) > 0.2


def test_an_unknown_flat_is_refused(shapes, monkeypatch):
    monkeypatch.setattr(physics_module, "FLAT", "exact")
    log = copy.deepcopy(shapes[2])
    with pytest.raises(ValueError, match="FLAT"):
        log.flats()


def test_an_unknown_chord_is_refused(shapes, monkeypatch):
    monkeypatch.setattr(contact_module, "CHORD", "exact")
    log = copy.deepcopy(shapes[2])
    with pytest.raises(ValueError, match="CHORD"):
        log.press(log.local_state()[3], 0.5 * log.local_state()[2], 0.07, 0.05)


def test_an_unknown_top_cut_is_refused(shapes, monkeypatch):
    monkeypatch.setattr(physics_module, "TOP_CUT", "ray")
    log = copy.deepcopy(shapes[2])
    with pytest.raises(ValueError, match="TOP_CUT"):
        log.press(log.local_state()[3], 0.5 * log.local_state()[2], 0.07, 0.05)


def test_the_cut_comparison_can_fail(shapes):
    """A change of 1e-9 m in the heights the cut may keep fails it: CUT_RTOL passes only round-off."""
    log, idx, contact, alpha = real_cuts(shapes)[0]
    reference = cut_on("numpy", log, idx, contact, alpha)
    contact = copy.deepcopy(contact)
    contact.allow_top += 1e-9
    with pytest.raises(AssertionError):
        assert_same_cut(cut_on("compiled", log, idx, contact, alpha), reference)


@pytest.mark.parametrize("flat", physics_module.FLATS)
def test_the_lab_frame_flats_and_back_stress_are_the_numpy_ones(shapes, monkeypatch, flat):
    """Products, min and max are exact: the lab frame and the flats must be numpy's bits, not only its
    numbers (the interpolated flat's crossings too: the same operations in the same order); the
    back-stress's pairwise sums are too here (held to round-off all the same)."""
    monkeypatch.setattr(physics_module, "FLAT", flat)
    for log, idx, contact, _ in real_cuts(shapes):
        rows = np.arange(idx.start, idx.stop)[::3]  # a fancy index too, as for the slices under the band
        for part in (idx, rows):
            with kernels.kernel_path("numpy"):
                t, z = log.lab(part)
                flats = log.flats(part)
            with kernels.kernel_path("compiled"):
                assert all(map(np.array_equal, log.lab(part), (t, z)))
                assert np.array_equal(log.flats(part), flats)
        with kernels.kernel_path("numpy"):
            back = log._axial_share(idx, contact)
        with kernels.kernel_path("compiled"):
            np.testing.assert_allclose(log._axial_share(idx, contact), back, rtol=1e-12, atol=1e-15)


def press_both(log: DoughLog, *args, iterations: int = 1) -> dict:
    """{path: (log after the press, contact)}: DoughLog.press from the same state on both paths."""
    out = {}
    for path in ("numpy", "compiled"):
        after = copy.deepcopy(log)
        with kernels.kernel_path(path):
            out[path] = (after, after.press(*args, iterations=iterations))
    return out


def assert_same_press(run: dict) -> None:
    (ref_log, ref), (comp_log, comp) = run["numpy"], run["compiled"]
    assert_same_contact(comp, ref)
    if ref is not None:
        for name in ("axial_share", "near_height", "near_flat"):
            assert getattr(comp, name) == pytest.approx(getattr(ref, name), rel=RTOL, abs=ATOL_M), name
    assert_same_cut(comp_log, ref_log, rtol=RTOL)


def test_whole_presses_agree_on_real_shapes(shapes):
    rng = np.random.default_rng(13)
    cut = 0
    for log in map(copy.deepcopy, shapes):
        length, _, h, s_h, _ = log.local_state()
        log._strip, log.flow_scale = log.flats(), 1.0
        for _ in range(6):
            log.band_radius = rng.choice((0.003, 0.02, 1.0))
            s_band = s_h + rng.uniform(-0.5, 0.5) * length / 2
            run = press_both(log, s_band, h * rng.uniform(0.0, 0.9), rng.uniform(0.03, 0.1), 0.05)
            assert_same_press(run)
            cut += run["numpy"][1] is not None and run["numpy"][1].plastic.size > 0
    assert cut >= 15


# Every constant the two paths read at call time: (module, name, a new value, whether that value
# moves this press (a guard that does not bind changes nothing, as it should), the press: depth as a
# share of the height, fingertip distance m, membrane radius m).
GUARDS = [
    (physics_module, "MAX_CUT_SHARE", 0.05, True, 0.2, 0.07, 0.02),
    (physics_module, "MAX_CUT_SHARE", 1.0, False, 0.0, 0.07, 0.02),  # no cap: the default one did not bind
    (physics_module, "MIN_RADIUS", 1.5e-2, True, 0.4, 0.07, 0.02),  # the surface cut lowers by microns
    (physics_module, "LATERAL_POWER", 0.5, True, 0.4, 0.07, 0.02),
    (physics_module, "FLAT_TOL", 3e-3, True, 0.4, 0.07, 0.02),
    (contact_module, "RADIUS_CAP", 0.5, True, 0.4, 0.07, 1.0),
    (contact_module, "RADIUS_CAP", 100.0, True, 0.4, 0.07, 1.0),
    (contact_module, "MIN_SQUEEZE", 0.9, True, 0.2, 0.07, 0.02),
    (contact_module, "MIN_SQUEEZE", 0.002, False, 0.0, 0.1, 0.02),  # nor did the default floor
    (contact_module, "BALANCE_TOL", 0.02, True, 0.4, 0.07, 0.02),  # the tolerance before issue 14
    (contact_module, "BALANCE_STEPS", 0, True, 0.2, 0.07, 0.02),  # the bracket's interpolation alone
    (contact_module, "PLASTIC_MIN", 1e-3, True, 0.4, 0.07, 0.02),
    # the rules before issue 14, each on its own
    (contact_module, "ARC_CENTRE", "crest", True, 0.4, 0.07, 0.02),  # the arc on the highest point
    (physics_module, "TOP_CUT", "plane", True, 0.4, 0.07, 0.02),  # the cut to the horizontal line
    (contact_module, "WRAP", "section", True, 0.4, 0.07, 0.003),  # the arc over the whole section
    (contact_module, "CHORD", "vertices", True, 0.4, 0.07, 0.02),  # the chord between vertices
    (physics_module, "FLAT", "vertices", True, 0.4, 0.07, 0.02),  # the flat between vertices
    # the wall beyond R is met only under WRAP "section": "profile" ends the arc where the spans leave it
    (band_module, "WALL_SLOPE", 1.0, False, 0.4, 0.07, 0.003),
    (band_module, "WALL_SLOPE", 1e4, False, 0.4, 0.07, 0.003),  # a steeper wall: no dough stood above it
    (band_module, "MIN_SPAN", 0.02, True, 0.4, 0.06, 0.02),
]


def press_outcome(run: dict, path: str) -> np.ndarray:
    after, contact = run[path]
    fields = ("force", "apex", "tension", "next_radius", "axial_share", "near_height", "near_flat")
    return np.concatenate([[getattr(contact, f) for f in fields], after.r.ravel(), after.ds])


@pytest.mark.parametrize(("module", "name", "value", "moves", "depth", "ell", "radius"), GUARDS)
def test_both_paths_follow_a_guard_changed_on_its_module(
    shapes, monkeypatch, module, name, value, moves, depth, ell, radius
):
    log = copy.deepcopy(shapes[2])  # a worked, irregular log
    length, _, h, s_h, _ = log.local_state()
    log._strip, log.band_radius, log.flow_scale = log.flats(), radius, 1.0
    args = (s_h, depth * h, ell, 0.05)
    default = press_both(log, *args, iterations=2)
    monkeypatch.setattr(module, name, value)
    changed = press_both(log, *args, iterations=2)
    assert_same_press(changed)  # the paths still agree with the guard changed...
    for path in ("numpy", "compiled"):  # ...and each of them did change: it reads the module's value
        before, after = press_outcome(default, path), press_outcome(changed, path)
        change = np.max(np.abs(after - before) / np.maximum(np.abs(before), 1e-6))
        assert change > 1e-6 if moves else change == 0.0, (name, path, change)


def test_an_unknown_arc_centre_is_refused(shapes, monkeypatch):
    monkeypatch.setattr(contact_module, "ARC_CENTRE", "middle")
    log = copy.deepcopy(shapes[2])
    with pytest.raises(ValueError, match="ARC_CENTRE"):
        log.press(log.local_state()[3], 0.5 * log.local_state()[2], 0.07, 0.05)


def test_whole_rolls_agree_with_a_studys_guards(monkeypatch):
    """scripts/convergence_study.py's setattr: a flatter cap and a steeper wall, on both paths alike."""
    monkeypatch.setattr(contact_module, "RADIUS_CAP", 100.0)
    monkeypatch.setattr(band_module, "WALL_SLOPE", 1e4)
    monkeypatch.setattr(physics_module, "MAX_CUT_SHARE", 0.3)
    start = DoughLog(dough("B"), SIM.band, SIM.numerics, np.random.default_rng(8), 0.03)
    logs = {}
    for path in ("numpy", "compiled"):
        log, rng = copy.deepcopy(start), np.random.default_rng(9)
        with kernels.kernel_path(path):
            for _ in range(3):
                _, w, h, _, _ = log.local_state()
                ell, delta = rng.uniform(max(w, 0.035), 0.1), rng.uniform(0.005, h)
                roll_at_top(log, ell, delta, int(rng.choice((-1, 1))))
        logs[path] = log
    ref, comp = logs["numpy"], logs["compiled"]
    assert ref.length > 1.03 * start.length
    assert comp.length == pytest.approx(ref.length, rel=1e-9)
    np.testing.assert_allclose(comp.r, ref.r, rtol=1e-8)
    assert comp.volume() == pytest.approx(start.volume(), rel=1e-12)


# ------------------------------------------------------------------------------- the switch and the cache
def test_the_environment_picks_the_path_and_kernel_path_overrides_it(monkeypatch):
    monkeypatch.delenv(kernels.ENV_VAR, raising=False)
    assert kernels.compiled_enabled()
    monkeypatch.setenv(kernels.ENV_VAR, "numpy")
    assert not kernels.compiled_enabled()
    with kernels.kernel_path("compiled"):
        assert kernels.compiled_enabled()
    assert not kernels.compiled_enabled()
    monkeypatch.setenv(kernels.ENV_VAR, "fortran")
    with pytest.raises(ConfigError, match=kernels.ENV_VAR):
        kernels.compiled_enabled()
    with pytest.raises(ValueError):
        kernels.kernel_path("fortran").__enter__()


def test_a_decorated_call_reads_the_path_once_and_then_lets_go(monkeypatch):
    """keeps_interrupts pins the path for its outermost call (a roll asks at every step of every
    press); the next call reads the environment again."""
    seen = []

    @kernels.keeps_interrupts
    def roll_like():
        seen.append(kernels.kernel_mode())
        monkeypatch.setenv(kernels.ENV_VAR, "numpy")  # changed mid-call: not for this call
        seen.append(kernels.kernel_mode())

    monkeypatch.delenv(kernels.ENV_VAR, raising=False)
    roll_like()
    assert seen == ["compiled", "compiled"]
    assert kernels.kernel_mode() == "numpy"
    with kernels.kernel_path("compiled"):  # a forced path stays what it was, inside and after
        roll_like()
        assert kernels.kernel_mode() == "compiled"
    assert seen[2:] == ["compiled", "compiled"]


def test_a_kernel_without_a_cache_directory_still_compiles(monkeypatch):
    """numba refuses cache=True where it finds no writable cache directory (here: a function with
    no source file); compiled.jit then compiles it without a cache instead of failing the import."""
    namespace: dict = {}
    exec("def add_one(x):\n    return x + 1.0\n", namespace)  # noqa: S102
    monkeypatch.setattr(compiled, "_warned_uncached", False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        add_one = compiled.jit(namespace["add_one"])
        add_two = compiled.jit(namespace["add_one"])
    assert [str(w.message) for w in caught if "compiled in every process" in str(w.message)] != []
    assert len(caught) == 1  # one warning, not one per kernel
    assert add_one(1.0) == 2.0 and add_two(2.0) == 3.0


@pytest.mark.skipif(kernels.solve_press._cache.__class__.__name__ == "NullCache", reason="no on-disk cache")
def test_a_fresh_process_loads_the_compiled_press_from_the_cache():
    log = cylinder_log(dough("A"), SIM.band, SIM.numerics, 0.1)
    contact = log.press(0.0, 0.01, 0.064, 0.05)  # compiles (or loads) and saves the kernels here first
    assert contact is not None and contact.plastic.size  # so the press did cut
    probe = (
        "from pathlib import Path\n"
        "from dough_cli.backends.sim import kernels\n"
        "from dough_cli.backends.sim.physics import cylinder_log\n"
        "from dough_cli.config import DoughConfig, SimBackendConfig, load_config\n"
        f"c = Path({str(CONFIGS)!r})\n"
        "sim = load_config(SimBackendConfig, c / 'sim.yaml')\n"
        "log = cylinder_log(load_config(DoughConfig, c / 'doughs' / 'A.yaml'), sim.band, sim.numerics, 0.1)\n"
        "log.press(0.0, 0.01, 0.064, 0.05)\n"
        "from dough_cli.backends.sim import kernels_cut\n"
        "for kernel in (kernels.solve_press, kernels_cut.cut, kernels_cut.lab, kernels_cut.near):\n"
        "    stats = kernel.stats\n"
        "    print(sum(stats.cache_misses.values()), sum(stats.cache_hits.values()))\n"
    )
    env = {**os.environ}
    env.pop(kernels.ENV_VAR, None)
    run = [sys.executable, "-c", probe]
    out = subprocess.run(run, capture_output=True, text=True, timeout=120, env=env, check=True)
    counts = [tuple(int(x) for x in line.split()) for line in out.stdout.splitlines()]
    assert counts == [(0, 1)] * 4  # each kernel loaded once from the cache, none compiled


def test_ctrl_c_inside_a_kernel_call_stays_a_keyboard_interrupt(monkeypatch):
    """numba turns a SIGINT that lands while it converts a kernel's results into a SystemError caused
    by the KeyboardInterrupt; a roll gives the KeyboardInterrupt back, and leaves other errors be."""

    def interrupted(*args):  # as numba raises it: one SystemError wrapped in another
        try:
            raise SystemError("_numba_unpickle returned a result with an exception set") from (
                KeyboardInterrupt()
            )
        except SystemError as inner:
            raise SystemError("CPUDispatcher returned a result with an exception set") from inner

    log = DoughLog(dough("A"), SIM.band, SIM.numerics, np.random.default_rng(0))
    _, _, height, s_h, _ = log.local_state()

    def broken(*args):
        raise SystemError("a real fault")

    with kernels.kernel_path("compiled"):
        monkeypatch.setattr(contact_module.kernels, "solve_press", interrupted)
        with pytest.raises(KeyboardInterrupt):
            log.roll(s_h, 0.5 * height, 0.06, 1, SIM.press_speed, SIM.roll_speed)
        monkeypatch.setattr(contact_module.kernels, "solve_press", broken)
        with pytest.raises(SystemError, match="a real fault"):
            log.roll(s_h, 0.5 * height, 0.06, 1, SIM.press_speed, SIM.roll_speed)
