"""A copy drawn as a cylinder per bone: every cylinder spans its bone exactly (checked by
rotating the unit cylinder's ends with scipy), and the copy stands where the controller put
it, turned to its yaw, with the interaction's arm."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from fanfive.control.web.body import BONES, bone_instances, unit_cylinder
from fanfive.control.web.three_frame import to_three


def test_each_cylinder_spans_its_bone():
    joints = np.random.default_rng(3).normal(size=(4, 22, 3))
    joints[0, 1] = joints[0, 0] - [0.0, 0.3, 0.0]  # a bone straight down (the -y corner case)
    positions, wxyzs, scales = bone_instances(joints)
    parent, child = (list(c) for c in zip(*BONES, strict=True))
    three = to_three(joints)
    turn = Rotation.from_quat(np.roll(wxyzs.reshape(-1, 4), -1, axis=1))
    half = turn.apply([0.0, 0.5, 0.0]) * scales.reshape(-1, 3)[:, 1:2]
    np.testing.assert_allclose(positions.reshape(-1, 3) + half, three[:, child].reshape(-1, 3))
    np.testing.assert_allclose(positions.reshape(-1, 3) - half, three[:, parent].reshape(-1, 3))


def test_the_unit_cylinder_has_radius_one_and_height_one():
    vertices, faces = unit_cylinder(16)
    assert np.allclose(np.linalg.norm(vertices[:32][:, [0, 2]], axis=1), 1.0)
    assert vertices[:, 1].min() == -0.5 and vertices[:, 1].max() == 0.5
    assert faces.max() == len(vertices) - 1 and len(faces) == 4 * 16


def test_instance_colours_are_sent_linear_so_the_page_shows_the_srgb_colour():
    from fanfive.control.web.body import instance_rgb

    sent = instance_rgb((235, 130, 70)).astype(float) / 255.0
    # three.js writes linear colours out through the sRGB transfer function (IEC 61966-2-1)
    shown = np.where(sent <= 0.0031308, 12.92 * sent, 1.055 * sent ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(255.0 * shown, (235, 130, 70), atol=2.5)
    assert tuple(instance_rgb((0, 0, 0))) == (0, 0, 0)
    assert tuple(instance_rgb((255, 255, 255))) == (255, 255, 255)
