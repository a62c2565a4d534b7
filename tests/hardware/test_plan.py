"""The rig's pure geometry: UR5 kinematics, the paper's roll as waypoints across the perceived log
axis, the gripper table, and the checks every waypoint passes before anything is sent."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dough_cli.backends.hardware import kinematics
from dough_cli.backends.hardware.plan import (
    check_path,
    gripper_command,
    gripper_ell,
    gripper_position,
    move_kind,
    move_profile,
    press_plan,
    roll_direction,
    roll_plan,
    segments,
    tool_rotvec,
)
from dough_cli.errors import ConfigError, SafetyError
from dough_cli.types import DoughState, RollAction, RollMotion

from .conftest import BOUNDS, rig_config

CFG = rig_config()
TCP = CFG.arm.tcp


def test_the_inverse_kinematics_inverts_the_forward_kinematics():
    rng = np.random.default_rng(1)
    found = 0
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 6)
        flange = kinematics.forward(q)
        wrist = flange @ np.array([0.0, 0.0, -kinematics.D[5], 1.0])
        shoulder = kinematics.D[3] / math.hypot(wrist[0], wrist[1])
        if abs(math.sin(q[4])) < 0.1 or abs(math.cos(q[2])) > 0.99 or shoulder > 0.99:
            continue  # near a singularity the inverse refuses by design
        solutions = kinematics.inverse(flange)
        assert solutions and all(
            np.allclose(kinematics.forward(s), kinematics.forward(q), atol=1e-6) for s in solutions
        )
        found += any(
            np.allclose((s - q + math.pi) % (2 * math.pi) - math.pi, 0, atol=1e-6) for s in solutions
        )
    assert found > 150


def test_reach_and_the_workspace():
    down = (math.pi, 0.0, 0.0)
    assert kinematics.reachable((0.45, 0.0, 0.02, *down), TCP)  # the dough, fingertips near the table
    assert not kinematics.reachable((1.2, 0.0, 0.02, *down), TCP)  # past the UR5's 0.85 m reach
    assert not kinematics.reachable((0.0, 0.0, 0.3, *down), TCP)  # the wrist over the base axis


def motion(x=0.45, y=0.0, h=0.03, ell=0.06, delta=0.012, alpha=1) -> RollMotion:
    state = DoughState(l=0.12, w=0.04, h=h, x_h=x, y_h=y)
    return RollMotion(RollAction(ell, delta), state, x, y, h - delta, alpha)


def test_the_roll_is_the_papers_motion_across_the_given_direction():
    m = motion(alpha=-1)
    theta = math.radians(30)
    plan = roll_plan(m, theta, CFG.arm, CFG.gripper, table_z=0.0)
    labels = [w.label for w in plan.waypoints]
    assert labels == ["above", "near", "down", "out", "back", "return", "up", "clear", "park"]
    p = {w.label: w.position for w in plan.waypoints}
    u = np.array([math.cos(theta), math.sin(theta), 0.0])
    assert p["above"][2] == pytest.approx(m.state.h + CFG.arm.safe_height)
    np.testing.assert_allclose(p["near"], [m.x, m.y, m.state.h + CFG.arm.standoff])
    np.testing.assert_allclose(p["up"], p["near"])
    np.testing.assert_allclose(p["clear"], p["above"])
    np.testing.assert_allclose(p["down"], [m.x, m.y, m.z_tip])
    np.testing.assert_allclose(p["out"] - p["down"], -m.action.ell / 2 * u, atol=1e-12)  # alpha = -1 first
    np.testing.assert_allclose(p["back"] - p["out"], m.action.ell * u, atol=1e-12)
    np.testing.assert_allclose(p["return"], p["down"])
    np.testing.assert_allclose(p["park"], CFG.arm.park)
    speeds = {w.label: w.speed for w in plan.waypoints}
    assert speeds["out"] == speeds["back"] == CFG.arm.roll_speed and speeds["down"] == CFG.arm.press_speed
    assert speeds["near"] == speeds["clear"] == CFG.arm.approach_speed and speeds["up"] == CFG.arm.press_speed
    # the fingers open along the roll: the tool's axes are the configured ones turned by theta about z
    rot = tool_rotvec(theta, CFG.arm.tool_orientation)
    assert all(np.allclose(w.pose[3:], rot) for w in plan.waypoints)
    assert plan.gripper_position == gripper_position(0.06, CFG.gripper.table)


def test_the_direction_runs_across_the_perceived_length():
    corners = np.array([[0.40, 0.0, 0], [0.50, 0.0, 0], [0.50, 0.03, 0], [0.40, 0.03, 0]])  # length along x
    assert roll_direction(corners, 0.10, 0.03, 1.3) == pytest.approx(math.pi / 2)
    along_y = corners[:, [1, 0, 2]]
    assert roll_direction(along_y, 0.10, 0.03, 1.3) == pytest.approx(0.0, abs=1e-12)
    tilted = np.array([[0, 0, 0], [math.cos(0.3), math.sin(0.3), 0], [0, 0, 0], [0, 0, 0]])
    assert roll_direction(tilted, 0.10, 0.03, 1.3) == pytest.approx(0.3 + math.pi / 2 - math.pi)
    assert roll_direction(corners, 0.05, 0.045, 1.3) == 0.0  # a ball: world x, the paper's direction


def test_the_gripper_table_interpolates_and_never_extrapolates():
    table = CFG.gripper.table
    for ell, position in table:
        assert gripper_position(ell, table) == position
    middle = gripper_position((table[1][0] + table[2][0]) / 2, table)
    assert min(table[1][1], table[2][1]) <= middle <= max(table[1][1], table[2][1])
    assert gripper_ell(gripper_position(0.05, table), table) == pytest.approx(0.05, abs=5e-4)
    with pytest.raises(SafetyError, match="outside the gripper table"):
        gripper_position(table[-1][0] + 0.001, table)
    with pytest.raises(SafetyError, match="outside the gripper table"):
        gripper_position(table[0][0] / 2, table)


def park_pose():
    return np.array([*CFG.arm.park, *tool_rotvec(0.0, CFG.arm.tool_orientation)])


def test_a_roll_inside_the_envelope_passes_every_check():
    plan = roll_plan(motion(), 0.0, CFG.arm, CFG.gripper, 0.0)
    check_path(park_pose(), plan, CFG.envelope, 0.0, BOUNDS.tip_clearance, TCP)


@pytest.mark.parametrize(
    ("case", "change", "match"),
    [
        ("leaves the envelope", dict(x=CFG.envelope.x[1] - 0.01), "leaves the envelope"),
        ("fingertips at the table", dict(h=0.012, delta=0.010), "below the tip clearance"),
    ],
)
def test_a_waypoint_that_breaks_a_rule_is_refused_before_anything_moves(case, change, match):
    plan = roll_plan(motion(**change), 0.0, CFG.arm, CFG.gripper, 0.0)
    with pytest.raises(SafetyError, match=match):
        check_path(park_pose(), plan, CFG.envelope, 0.0, BOUNDS.tip_clearance, TCP)


def test_an_unreachable_move_and_an_arm_outside_the_envelope_are_refused():
    wide = rig_config(**{"envelope.x": [0.25, 1.5], "arm.park": [1.3, 0.0, 0.30]})
    plan = roll_plan(motion(), 0.0, wide.arm, wide.gripper, 0.0)
    with pytest.raises(SafetyError, match="cannot reach"):
        check_path(park_pose(), plan, wide.envelope, 0.0, BOUNDS.tip_clearance, TCP)
    outside = park_pose().copy()
    outside[2] = CFG.envelope.z[1] + 0.05
    with pytest.raises(SafetyError, match="jog it into the envelope"):
        check_path(
            outside, roll_plan(motion(), 0.0, CFG.arm, CFG.gripper, 0.0), CFG.envelope, 0.0, 0.005, TCP
        )


def test_an_indenter_press_outside_the_envelope_points_at_the_indenters_place_not_the_dough():
    top = (0.30, CFG.envelope.y[1] + 0.05, 0.05)  # the indenter's apex past the envelope's y+ face
    plan = press_plan("press", *top, top[2] + 0.04, 0.05, CFG.arm, CFG.gripper, park=False)
    with pytest.raises(SafetyError, match="press waypoint above .* check force.indenter_top") as refused:
        check_path(park_pose(), plan, CFG.envelope, 0.0, BOUNDS.tip_clearance, TCP)
    assert "re-centre the dough" not in str(refused.value)


def test_a_press_goes_straight_down_and_up():
    plan = press_plan("press", 0.3, 0.2, 0.045, 0.09, 0.05, CFG.arm, CFG.gripper, park=False)
    assert [w.label for w in plan.waypoints] == ["above", "down", "up"]
    assert [w.position[2] for w in plan.waypoints] == [0.09, 0.045, 0.09]
    assert all(w.position[0] == 0.3 and w.position[1] == 0.2 for w in plan.waypoints)
    assert plan.lines()[0].startswith("press: gripper SET POS")


def roll_seconds(plan, start) -> float:
    return sum(move_profile(d, w.speed, w.acceleration)[0] for w, d in segments(start, plan))


@pytest.mark.parametrize("delta", [0.005, 0.012, 0.024])
def test_a_roll_presses_at_press_speed_only_over_the_standoff_and_the_depth(delta):
    m = motion(h=0.03, delta=delta)
    plan = roll_plan(m, 0.0, CFG.arm, CFG.gripper, table_z=0.0)
    check_path(park_pose(), plan, CFG.envelope, 0.0, BOUNDS.tip_clearance, TCP)
    slow = [(w.label, d) for w, d in segments(park_pose(), plan) if w.speed == CFG.arm.press_speed]
    assert [label for label, _ in slow] == ["down", "up"]
    assert all(d <= CFG.arm.standoff + delta + 1e-12 for _, d in slow)
    assert sum(d for _, d in slow) == pytest.approx(2 * (CFG.arm.standoff + delta))
    # standoff = safe_height is the slow descent all the way, and takes longer
    slow_all_the_way = rig_config(**{"arm.standoff": CFG.arm.safe_height})
    full = roll_plan(m, 0.0, slow_all_the_way.arm, CFG.gripper, table_z=0.0)
    assert [w.label for w in full.waypoints] == ["above", "down", "out", "back", "return", "up", "park"]
    saved = roll_seconds(full, park_pose()) - roll_seconds(plan, park_pose())
    air = CFG.arm.safe_height - CFG.arm.standoff  # each way, now at approach speed
    assert saved == pytest.approx(
        2
        * (
            air / CFG.arm.press_speed
            - move_profile(air, CFG.arm.approach_speed, CFG.arm.approach_acceleration)[0]
        ),
        rel=1e-9,
    )


def test_the_standoff_cannot_lie_above_the_safe_height():
    with pytest.raises(ConfigError, match=r"arm: standoff \(0.041 m\) must not exceed safe_height"):
        rig_config(**{"arm.standoff": CFG.arm.safe_height + 0.001})


def test_a_moves_time_is_its_trapezoidal_or_triangular_profile():
    # long enough to cruise: accelerate v/a, cruise, brake v/a
    assert move_profile(0.3, 0.1, 0.5) == pytest.approx((0.3 / 0.1 + 0.1 / 0.5, 0.1))
    # too short to reach 0.1 m/s: up to sqrt(d a) and down again, 2 sqrt(d / a)
    seconds, peak = move_profile(0.004, 0.1, 0.5)
    assert peak == pytest.approx(math.sqrt(0.004 * 0.5)) and seconds == pytest.approx(
        2 * math.sqrt(0.004 / 0.5)
    )
    assert move_profile(0.0, 0.1, 0.5) == (0.0, 0.0)
    # continuous where the two meet (d = v^2 / a)
    assert move_profile(0.02, 0.1, 0.5)[0] == pytest.approx(move_profile(0.02 - 1e-12, 0.1, 0.5)[0])


def test_the_gripper_line_and_the_move_kinds():
    assert (
        gripper_command(85, CFG.gripper)
        == f"SET POS 85 SPE {CFG.gripper.speed} FOR {CFG.gripper.force} GTO 1"
    )
    kinds = [move_kind(w.label) for w in roll_plan(motion(), 0.0, CFG.arm, CFG.gripper, 0.0).waypoints]
    assert kinds == ["approach", "approach", "press", "roll", "roll", "roll", "press", "approach", "approach"]
