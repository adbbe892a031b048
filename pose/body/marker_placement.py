"""Where on the body each of the six markers is worn: its nominal offset from its joint.

A marker sits on the skin (or a cap), not at the joint centre the skeleton turns about: the
head marker on the forehead, the crown or a cap, the hand markers on the backs of the hands,
the waist marker on the belt buckle, the foot markers on the insteps. The solver wants the
joints, so it moves each measured point by its offset, turned with its bone:

    joint = marker + bone_rotation · offset

with ``offset`` the joint's place relative to the marker in the bone's rest frame (the
skeleton's T-pose facing +z, metres), scaled with the performer's height. These are the places
fanfive tells users to wear the markers; the head marker's place is the user's choice
(``--head-marker``: :data:`HEAD_PLACES` or ``X,Y,Z`` metres) and the least certain, as a
marker on the forehead sits about 10 cm in front of and above the neck's top.
"""

from __future__ import annotations

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import HEAD, N_POINTS

REFERENCE_HEIGHT_M = 1.70
"""The places below are for an adult of this height; they scale with the performer's."""
HEAD_PLACES: dict[str, tuple[float, float, float]] = {
    "forehead": (0.0, 0.09, 0.095),
    "crown": (0.0, 0.175, 0.0),
    "cap": (0.0, 0.195, 0.045),
    "ears": (0.0, 0.085, 0.0),
    "joint": (0.0, 0.0, 0.0),
}
"""The head marker relative to the Head joint (the top of the neck), metres, head rest frame:
on the middle of the forehead, on top of the head, on a cap's crown; ``ears`` the midpoint of
the ears, a pose model's head point (:mod:`fanfive.pose.model.six_points`; the ear canals at
about 0.925 of the height, Drillis & Contini's eyes at 0.936, the Head joint at 0.875 of it);
``joint`` for points that already are the joint (a ground truth)."""
_PLACES = np.array(
    [
        (0.0, 0.0, 0.0),  # head: HEAD_PLACES
        (-0.04, 0.03, 0.0),  # left hand: back of the hand (T-pose, palm down)
        (0.04, 0.03, 0.0),
        (0.0, 0.02, 0.11),  # waist: belt buckle, in front of the pelvis
        (0.0, 0.04, 0.065),  # feet: on the instep, in front of and above the ankle
        (0.0, 0.04, 0.065),
    ]
)


POINT_KINDS: tuple[str, ...] = ("markers", "joints", "model")
"""What the six points are: markers on the skin (:data:`HEAD_PLACES` and the nominal places
above), the joints themselves (a ground truth), or a pose model's landmarks
(:data:`MODEL_PLACES`)."""
MODEL_PLACES = np.array(
    [
        HEAD_PLACES["ears"],  # head: the ears' midpoint
        (0.0, 0.0, 0.0),  # hands: the wrists
        (0.0, 0.0, 0.0),
        (0.0, -0.068, 0.0),  # waist: the hip joints' midpoint, below the Hips joint
        (0.0, 0.0, 0.0),  # feet: the ankles
        (0.0, 0.0, 0.0),
    ]
)
"""A pose model's six points (:mod:`fanfive.pose.model.six_points`) relative to the joints
they stand for, metres, bone rest frame, for a 1.70 m adult: the wrists and ankles are the Hand
and Foot joints; the waist, the midpoint of the hip landmarks, lies between the hip joints, as
far below the Hips joint as the template skeleton's (:meth:`~.skeleton.Skeleton.from_height`)
are; the head is the midpoint of the ears."""


def parse_head_marker(text: str) -> np.ndarray:
    """``--head-marker``: a name of :data:`HEAD_PLACES` or ``X,Y,Z`` (metres, head rest frame,
    for a 1.70 m adult) -> the marker's place relative to the Head joint (3,)."""
    if text in HEAD_PLACES:
        return np.array(HEAD_PLACES[text])
    try:
        xyz = np.array([float(v) for v in text.split(",")])
    except ValueError:
        xyz = np.zeros(0)
    if xyz.shape != (3,) or not np.all(np.isfinite(xyz)) or np.linalg.norm(xyz) > 0.4:
        names = ", ".join(HEAD_PLACES)
        raise InputError(f"--head-marker '{text}': expected one of {names}, or X,Y,Z metres")
    return xyz


def marker_offsets(height: float, head_place: np.ndarray | None = None) -> np.ndarray:
    """(6, 3) each joint relative to its marker, bone rest frame, metres, for a performer of
    ``height`` metres; ``head_place`` the head marker's place (default: forehead)."""
    places = _PLACES.copy()
    places[HEAD] = HEAD_PLACES["forehead"] if head_place is None else head_place
    return -places * (height / REFERENCE_HEIGHT_M)


def point_offsets(
    height: float, head_place: np.ndarray | None = None, points: str = "markers"
) -> np.ndarray:
    """(6, 3) each joint relative to its point, bone rest frame, metres, for a performer of
    ``height`` metres and ``points`` of that kind (:data:`POINT_KINDS`): markers at their
    nominal places (:func:`marker_offsets`), joints (zeros), a pose model's landmarks
    (:data:`MODEL_PLACES`); ``head_place``, when given, is the head point's place instead."""
    if points == "markers":
        return marker_offsets(height, head_place)
    places = MODEL_PLACES.copy() if points == "model" else np.zeros((N_POINTS, 3))
    if head_place is not None:
        places[HEAD] = head_place
    return -places * (height / REFERENCE_HEIGHT_M)


def head_place_of(points: str, head_place: np.ndarray | None = None) -> np.ndarray:
    """(3,) the head point's place from the Head joint for ``points`` of that kind: the given
    one, else a marker's on the forehead, the joint itself, or a pose model's ears."""
    if head_place is not None:
        return np.asarray(head_place, float)
    return -point_offsets(REFERENCE_HEIGHT_M, None, points)[HEAD]
