"""fanfive's world in the browser's: the one place the two frames meet.

fanfive's world is Unity's: y up, x right, z forward, left-handed. three.js (and so viser) is
right-handed with y up. Mirroring z maps one onto the other keeping up up and a viewer's right
on their right: a participant looking along fanfive's +z (x on their right) looks along
three.js's -z, where x is on the right too. Positions are metres in both; quaternions are
fanfive's (x, y, z, w) and viser's (w, x, y, z).
"""

from __future__ import annotations

import numpy as np

_MIRROR = np.array([1.0, 1.0, -1.0])


def to_three(points: np.ndarray) -> np.ndarray:
    """World points (..., 3) in three.js's frame."""
    return np.asarray(points, dtype=float) * _MIRROR


def from_three(points: np.ndarray) -> np.ndarray:
    """three.js points (..., 3) in fanfive's world."""
    return np.asarray(points, dtype=float) * _MIRROR


def quaternion_to_three(xyzw: np.ndarray) -> np.ndarray:
    """World rotations (..., 4) as (x, y, z, w) to three.js rotations as viser's (w, x, y, z).

    Mirroring z conjugates a rotation by the mirror: the angle stays, the axis (ax, ay, az)
    becomes (-ax, -ay, az)."""
    q = np.asarray(xyzw, dtype=float)
    return np.stack([q[..., 3], -q[..., 0], -q[..., 1], q[..., 2]], axis=-1)


def quaternion_from_three(wxyz: np.ndarray) -> np.ndarray:
    """viser's (w, x, y, z) three.js rotations (..., 4) to world rotations (x, y, z, w)."""
    q = np.asarray(wxyz, dtype=float)
    return np.stack([-q[..., 1], -q[..., 2], q[..., 3], q[..., 0]], axis=-1)
