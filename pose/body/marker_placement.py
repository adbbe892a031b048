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
    "joint": (0.0, 0.0, 0.0),
}
"""The head marker relative to the Head joint (the top of the neck), metres, head rest frame:
on the middle of the forehead, on top of the head, on a cap's crown; ``joint`` for points that
already are the joint (a pose model's, a ground truth)."""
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


def no_offsets() -> np.ndarray:
    """(6, 3) zeros: points that are their joints."""
    return np.zeros((N_POINTS, 3))
