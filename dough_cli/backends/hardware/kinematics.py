"""Offline UR5 kinematics (pure numpy): poses, forward kinematics and the closed-form inverse, so a
waypoint is known to be reachable before anything is sent (the controller's own check,
`isPoseWithinSafetyLimits`, follows on the rig).

Standard Denavit-Hartenberg table of the UR5 (Universal Robots' published parameters, metres):
d = (0.089159, 0, 0, 0.10915, 0.09465, 0.0823), a = (0, -0.425, -0.39225, 0, 0, 0),
alpha = (pi/2, 0, 0, pi/2, -pi/2, 0). Every joint of a UR5 turns +-2 pi, so any angle is allowed;
what limits a pose is reach and the singularities (wrist: sin(q5) ~ 0; elbow: arm stretched out;
shoulder: the wrist over the base axis).

A pose is (x, y, z, rx, ry, rz): position (m) and axis-angle rotation (rad), as ur-rtde takes it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

D = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
A = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
ALPHA = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])

# Margins from the singularities, in the terms the inverse works with (dimensionless).
WRIST_MARGIN = 0.05  # |sin q5| at least this
ELBOW_MARGIN = 0.999  # |cos q3| at most this
SHOULDER_MARGIN = 0.999  # d4 / (wrist distance from the base axis) at most this


def pose_matrix(pose) -> np.ndarray:
    """Shape (4, 4): the homogeneous transform of a pose (6,) = (x, y, z) m + axis-angle rad."""
    pose = np.asarray(pose, dtype=float).reshape(6)
    out = np.eye(4)
    out[:3, :3] = Rotation.from_rotvec(pose[3:]).as_matrix()
    out[:3, 3] = pose[:3]
    return out


def _dh(theta: float, i: int) -> np.ndarray:
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(ALPHA[i]), math.sin(ALPHA[i])
    return np.array(
        [
            [ct, -st * ca, st * sa, A[i] * ct],
            [st, ct * ca, -ct * sa, A[i] * st],
            [0.0, sa, ca, D[i]],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def forward(q) -> np.ndarray:
    """Shape (4, 4): the flange in the base frame for joint angles q (6,) in radians."""
    out = np.eye(4)
    for i, theta in enumerate(np.asarray(q, dtype=float).reshape(6)):
        out = out @ _dh(float(theta), i)
    return out


def inverse(flange: np.ndarray) -> list[np.ndarray]:
    """All joint solutions (each (6,), rad, in (-pi, pi]) that put the flange at `flange` (4, 4),
    away from the singularities by the margins above; [] if there is none (out of reach)."""
    flange = np.asarray(flange, dtype=float)
    p05 = flange @ np.array([0.0, 0.0, -D[5], 1.0])
    rho = math.hypot(p05[0], p05[1])
    if rho < 1e-9 or D[3] / rho > SHOULDER_MARGIN:
        return []
    base = math.atan2(p05[1], p05[0]) + math.pi / 2
    spread = math.acos(D[3] / rho)
    solutions = []
    for q1 in (base + spread, base - spread):
        t16 = np.linalg.inv(_dh(q1, 0)) @ flange
        r = t16[:3, :3]
        # R16 = Rz(q2 + q3 + q4) Ry(-q5) Rz(q6): a ZYZ decomposition.
        c5 = float(np.clip(r[2, 2], -1.0, 1.0))
        for q5 in (math.acos(c5), -math.acos(c5)):
            s5 = math.sin(q5)
            if abs(s5) < WRIST_MARGIN:
                continue
            q6 = math.atan2(-r[2, 1] / s5, r[2, 0] / s5)
            q234 = math.atan2(-r[1, 2] / s5, -r[0, 2] / s5)
            t14 = t16 @ np.linalg.inv(_dh(q5, 4) @ _dh(q6, 5))
            px, py = t14[0, 3], t14[1, 3]
            c3 = (px * px + py * py - A[1] ** 2 - A[2] ** 2) / (2 * A[1] * A[2])
            if abs(c3) > ELBOW_MARGIN:
                continue
            for q3 in (math.acos(c3), -math.acos(c3)):
                q2 = math.atan2(py, px) - math.atan2(A[2] * math.sin(q3), A[1] + A[2] * math.cos(q3))
                q4 = q234 - q2 - q3
                q = np.array([q1, q2, q3, q4, q5, q6])
                q = (q + math.pi) % (2 * math.pi) - math.pi
                if np.allclose(forward(q), flange, atol=1e-6):
                    solutions.append(q)
    return solutions


def reachable(tcp_pose, tcp_offset) -> bool:
    """Whether the UR5 can put its TCP at `tcp_pose` (6,) away from singularities, with the TCP
    `tcp_offset` (6,) from the flange (both x, y, z m + axis-angle rad): whether the flange that
    puts it there has an inverse."""
    return bool(inverse(pose_matrix(tcp_pose) @ np.linalg.inv(pose_matrix(tcp_offset))))


def segment_reachable(start, end, tcp_offset, step: float = 0.01) -> bool:
    """Whether every pose on the moveL from `start` to `end` (each (6,)) is reachable: positions
    on the straight line every `step` m, orientations slerped between the two, as the controller
    interpolates them. A moveL needs the whole line, not only its end."""
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    n = max(int(math.ceil(np.linalg.norm(end[:3] - start[:3]) / step)), 1)
    turn = Slerp([0.0, 1.0], Rotation.from_rotvec(np.stack([start[3:], end[3:]])))
    for s in np.linspace(0.0, 1.0, n + 1):
        pose = np.concatenate([start[:3] + s * (end[:3] - start[:3]), turn(s).as_rotvec()])
        if not reachable(pose, tcp_offset):
            return False
    return True
