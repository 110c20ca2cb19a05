"""A motion capture clip as read from a file: joint tree and global joint positions."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MocapError(ValueError):
    """A motion capture file that cannot be read or mapped; the message names the file and why."""


@dataclass
class MocapClip:
    """Joint positions of a clip in the file's own units and axes.

    End sites are included as joints named ``<parent>_end``.
    """

    name: str                  #: clip name (file stem)
    path: str                  #: file the motion came from
    joint_names: list[str]     #: source joint names
    parents: list[int]         #: parent index per joint, -1 for the root
    positions: np.ndarray      #: (F, J, 3) global joint positions, file units
    fps: float                 #: frames per second
    rest_positions: np.ndarray  #: (J, 3) joint positions of the rest pose (all rotations zero)
    meters_per_unit: float | None = None   #: known length unit (ASF), else None: inferred from body height

    @property
    def frames(self) -> int:
        return int(self.positions.shape[0])

    def index(self, name: str) -> int:
        return self.joint_names.index(name)
