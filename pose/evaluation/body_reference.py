"""Two figures of ``fanfive body-accuracy`` that are not the user's path, each labelled so.

* :func:`ik_alone_row`: the IK given the clip's TRUE skeleton and its true joints as the six
  points (positions and rotations) — information no user has. It bounds what the IK itself
  loses (elbow and knee swivel) apart from calibration and marker placement.
* :func:`synthetic_heights_row`: the body calibration on fanfive's own synthetic performers
  (:class:`~fanfive.capture.synthetic.performer.Performer`, its ``session`` script starting
  with an A-pose, the head marker on the forehead, the crown or a cap, the calibration told
  which), their height against the one they were built with.

Metres inside, centimetres (and metres for heights) in the report.
"""

from __future__ import annotations

import numpy as np

from fanfive.capture.points import N_POINTS, PointsTrack
from fanfive.capture.synthetic.performer import HEAD_MARKER_PLACES, Performer
from fanfive.pose.body.body_calibration import calibrate_body
from fanfive.pose.body.ik import PoseSolver
from fanfive.pose.body.marker_placement import parse_head_marker
from fanfive.pose.body.skeleton import BONE, POINT_BONES

from .body_motion import Clip

IK_ALONE_STRIDE = 6
"""Of the clip already read at every second frame: every 12th of the 30 fps original."""
SYNTHETIC_HEIGHTS_M = (1.55, 1.65, 1.75, 1.90)
_SYNTHETIC_SECONDS = 12.0
_SYNTHETIC_FPS = 30.0
_ENDS = ("Head", "LeftHand", "RightHand", "LeftFoot", "RightFoot")
_MIDDLES = {"elbows": ("LeftLowerArm", "RightLowerArm"), "knees": ("LeftLowerLeg", "RightLowerLeg")}


def ik_alone_row(clip: Clip) -> str:
    """The IK on the clip's true skeleton, fed its true joints (see the module docstring)."""
    frames = slice(0, None, IK_ALONE_STRIDE)
    joints, world = clip.joints()[frames], clip.world[frames]
    n = len(joints)
    track = PointsTrack(
        clip.t[frames], joints[:, POINT_BONES], world[:, POINT_BONES], np.ones((n, N_POINTS))
    )
    solved = PoseSolver(clip.skeleton).solve_track(track)
    err = np.linalg.norm(solved.joint_positions - joints, axis=-1)
    ends = err[:, [BONE[b] for b in _ENDS]].max() * 100
    parts = []
    for name, bones in _MIDDLES.items():
        e = err[:, [BONE[b] for b in bones]].ravel() * 100
        parts.append(f"{name} {np.median(e):.1f} / {np.percentile(e, 95):.1f} cm")
    return (
        f"IK alone (the clip's TRUE skeleton and joints as the points: no user has these), "
        f"{n} frames: head, hands, feet within {ends:.3f} cm; " + ", ".join(parts) + " median / p95"
    )


def synthetic_heights_row() -> str:
    """Calibrated height of each synthetic performer against its own, for each place of its
    head marker, the calibration told the place (see the module docstring)."""
    t = np.arange(0.0, _SYNTHETIC_SECONDS, 1.0 / _SYNTHETIC_FPS)
    parts = []
    for place in HEAD_MARKER_PLACES:
        found = []
        for height in SYNTHETIC_HEIGHTS_M:
            pose = Performer("session", height=height, head_marker=place).pose(t)
            seen = np.ones((len(t), N_POINTS))
            track = PointsTrack(pose.t, pose.points, pose.marker_rotations, seen)
            c = calibrate_body(track, head_place=parse_head_marker(place))
            found.append((height, c.skeleton.height))
        worst = max(abs(h - got) for h, got in found) * 100
        each = ", ".join(f"{got:.3f}" for _, got in found)
        parts.append(f"{place} {each} m (worst {worst:.1f} cm)")
    heights = " / ".join(f"{h:.2f}" for h in SYNTHETIC_HEIGHTS_M)
    return f"synthetic performers ({heights} m, session script's A-pose): " + "; ".join(parts)
