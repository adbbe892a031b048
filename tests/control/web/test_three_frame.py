"""fanfive's left-handed world and three.js's right-handed one: positions and rotations map so
that a participant's left stays their left, and a rotation does to a mapped point what it did
to the point."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.control.web.three_frame import (
    from_three,
    quaternion_from_three,
    quaternion_to_three,
    to_three,
)


def test_a_participants_left_stays_their_left():
    # A participant at the origin faces fanfive's +z; their left hand is at -x (x is right).
    eye, ahead, left_hand = np.zeros(3), np.array([0.0, 0.0, 1.0]), np.array([-0.3, 0.0, 0.2])
    # In three.js a camera's right is forward x up (right-handed): a point is on the left
    # when its offset has a negative component along that right vector.
    forward = to_three(ahead) - to_three(eye)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    assert np.dot(to_three(left_hand) - to_three(eye), right) < 0
    assert to_three([0.0, 1.6, 0.0])[1] == 1.6  # up stays up


def test_positions_and_rotations_round_trip_and_commute():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(50, 3))
    rotations = Rotation.random(50, random_state=1)
    np.testing.assert_allclose(from_three(to_three(points)), points)
    q = rotations.as_quat()
    np.testing.assert_allclose(quaternion_from_three(quaternion_to_three(q)), q)
    # rotating then mapping equals mapping then rotating by the mapped rotation
    wxyz = quaternion_to_three(q)
    mapped = Rotation.from_quat(np.roll(wxyz, -1, axis=1))
    np.testing.assert_allclose(
        to_three(rotations.apply(points)), mapped.apply(to_three(points)), atol=1e-12
    )
