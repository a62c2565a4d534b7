"""What the rig reports of one roll: where the TCP was sent and where the arm says it got to, and
where the gripper was asked to go and stopped. A roll session keeps it in rig.csv
(recording.roll_records) and `dough view` draws it. The Axia80 sits under the indenter, not under
the dough, so a roll has no force reading: the force is read by the indenter presses of `dough
calibrate-stiffness --force-model` (force_data.csv)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RigReading:
    """One roll's moves, in order: `labels` (K,) and `commanded` (K, 3), the TCP positions sent (m,
    base frame = world frame); `actual` (K, 3), the TCP position the arm reported once each move
    ended (NaN in a dry run, which moves nothing). The gripper: `requested` (0-255) for the band
    length, and on the rig where it stopped (`position`, 0-255) and its object flag (`object`, OBJ
    0-3); None in a dry run."""

    labels: tuple[str, ...]
    commanded: np.ndarray
    actual: np.ndarray
    requested: int
    position: int | None = None
    object: int | None = None
