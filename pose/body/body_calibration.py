"""A performer's skeleton and marker mounting from what users really do at the start of a show.

:func:`calibrate_body` takes the first :data:`WINDOW_S` of six points (world frame, metres) and
works with whatever the performer did:

1. A still start (:data:`STILL_S` or longer, every point within :data:`STILL_RADIUS_M` of where
   it began) is a calibration pose, told apart by the hands: a T-pose (wrists level with the
   shoulders, span near the height), an A-pose, or arms down. Otherwise the calibration is
   ``motion``: everything is measured from ordinary movement.
2. Mounting (marker axes -> bone axes): from the still pose, or from the most still moments of
   the motion (:func:`~fanfive.pose.body.calibration.measure_mounting`).
3. Markers -> joints: each point moved by where its marker is worn
   (:mod:`fanfive.pose.body.marker_placement`; the head marker's place is the user's choice).
4. Measured from the joints: head and Hips heights while standing upright (both ankles at the
   floor, head high); each leg's length as the hip joint to ankle distance when the leg is
   straight (a still stand: its median; motion: its 90th percentile, as legs straighten at
   every step), split at the knee in Drillis & Contini's proportion (:data:`THIGH_SHARE`);
   each arm's as the shoulder to wrist distance when the arm is straight (a still pose's
   median; motion: 95th percentile), the shoulders where a provisional solve places them
   (twice, so the clavicle's share of a reach follows the arm length); in a T-pose the shoulder
   height is the wrists'. Segment lengths never change, so a high percentile of a distance that
   only a straight limb reaches is that limb's length.
5. Shoulders and arm segments from the hands' motion, when the hands' rotations are known
   (:mod:`fanfive.pose.body.arm_fit`): the elbows, found from each wrist and hand rotation,
   lie on a sphere about the shoulder in the thorax's frame; its centre places the shoulders
   (the template's place misses by 5-11 cm), its radius is the upper arm, the wrist-to-elbow
   distance the forearm. From positions alone the shoulders stay the template's.
6. Joint hints (:mod:`fanfive.pose.body.joint_hints`), when given, measure what the points
   cannot: upper and lower segment lengths, shoulder and hip widths, the shoulders' drop below
   the head and the hip joints' below the Hips.

The result (:class:`BodyCalibration`) says which calibration it was and how sure it is (the
scatter of the per-frame measurements it used), and is frozen: the same calibration is written
into the BVH, the calibration file (:mod:`fanfive.pose.body.calibration_file`) and a live
recording, and a show restarted with it needs no new pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import (
    HEAD,
    LEFT_FOOT,
    LEFT_HAND,
    N_POINTS,
    RIGHT_FOOT,
    RIGHT_HAND,
    WAIST,
    PointsTrack,
)

from . import limb_swivel
from . import quaternion as quat
from .arm_fit import MIN_SAMPLES, ArmFit, WristsFree, fit_arms
from .calibration import T_POSE_SPAN_RATIO, mean_rotation, measure_mounting
from .ik import PoseSolver, marker_joints
from .joint_hints import HintsTrack
from .marker_placement import REFERENCE_HEIGHT_M, head_place_of, point_offsets
from .skeleton import _TEMPLATE_FRACTIONS, BONE, Skeleton

WINDOW_S = 10.0
"""The calibration uses the points' first seconds, then is frozen."""
MAX_RATE = 30.0
"""Samples per second the calibration uses at most."""
STILL_S = 1.0
"""A pose held at least this long at the start counts as a calibration pose."""
STILL_RADIUS_M = 0.04
"""Held still: every point within this distance of where it was at the start."""
ARMS_DOWN_SPAN_RATIO = 0.5
"""A wrist-to-wrist span below this fraction of the Head joint's height is arms down (hanging:
about a third; a 45 degree A-pose about 0.72, see :data:`T_POSE_SPAN_RATIO`)."""
ARM_PERCENTILE = 95
"""From ordinary motion, an arm's length is this percentile of its shoulder-to-wrist distance
(a leg's the 90th: legs straighten at every step, arms only now and then)."""
THIGH_SHARE = 0.245 / (0.245 + 0.246)
"""The thigh's share of a measured leg (hip joint to knee over hip joint to ankle): Drillis &
Contini's proportions as Winter tabulates them (fig. 4.1: hip 0.530, knee 0.285, ankle 0.039
of the height). The template's own joints (:mod:`.skeleton`) put the hip lower, which makes its
thigh 0.48 of the leg; with that split the knees sat 4.5 cm off on the tuning bodies, 3.4 with
this one."""
HELD_POSES = ("T-pose", "A-pose", "arms down")
"""The calibration kinds measured from a pose held still."""
KINDS = ("T-pose", "A-pose", "arms down", "motion", "height", "file")
_HEAD_FRACTION = _TEMPLATE_FRACTIONS["Head"][1]
_SIDES = ("Left", "Right")


@dataclass(frozen=True)
class BodyCalibration:
    """A performer's calibration: what the solver needs, and what it was measured from.

    Attributes:
        skeleton: the performer's skeleton.
        mounting: (6, 4) per point ``bone = marker * mounting`` (NaN rows: rotation unused).
        marker_offsets: (6, 3) each joint relative to its marker, bone rest frame, metres.
        kind: one of :data:`KINDS`: the pose held, ``motion`` (none held), ``height`` (the
            average adult of a given height), ``file`` (read back).
        seconds: length of the samples it used.
        scatter: (3,) metres: the scatter (median absolute deviation) of the per-frame head
            height, arm length and leg length it used; NaN where not measured.
        hinted: whether joint hints measured the segments.
        shoulder_fit: metres, the scatter of the shoulder and arm fit
            (:class:`~fanfive.pose.body.arm_fit.ArmFit`) when the shoulders were placed from
            the hands' motion; NaN where they sit at the template's place.
        wrists_free: the arm fit found that the hands' rotations do not carry the forearms
            (:class:`~fanfive.pose.body.arm_fit.WristsFree`): the solve then places the
            elbows from the wrists' places alone (the hands still turn as measured).
    """

    skeleton: Skeleton
    mounting: np.ndarray
    marker_offsets: np.ndarray
    kind: str
    seconds: float
    scatter: np.ndarray
    hinted: bool = False
    shoulder_fit: float = float("nan")
    wrists_free: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InputError(f"calibration kind '{self.kind}': expected one of {', '.join(KINDS)}")
        for name, shape in (("mounting", (N_POINTS, 4)), ("marker_offsets", (N_POINTS, 3))):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != shape:
                raise InputError(f"calibration {name} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, name, a)
        if not np.all(np.isfinite(self.marker_offsets)):
            raise InputError("calibration marker_offsets must be finite")
        object.__setattr__(self, "scatter", np.asarray(self.scatter, dtype=float).reshape(3))

    @property
    def sure(self) -> str:
        """``high`` (a pose held, or hints, and every scatter under 1 cm), ``medium`` (under
        2.5 cm) or ``low``; ``assumed`` for a calibration not measured here."""
        if self.kind in ("height", "file"):
            return "assumed" if self.kind == "height" else "as saved"
        worst = float(np.nanmax(self.scatter)) if np.any(np.isfinite(self.scatter)) else np.inf
        if worst < 0.01 and (self.kind != "motion" or self.hinted):
            return "high"
        return "medium" if worst < 0.025 else "low"

    def solver(self) -> PoseSolver:
        """The pose solver of this calibration (the arms' swivel model fitted to calibrated
        markers, :data:`~fanfive.pose.body.limb_swivel.MARKER_ARM_WEIGHTS`)."""
        return PoseSolver(
            self.skeleton,
            self.mounting,
            self.marker_offsets,
            limb_swivel.MARKER_ARM_WEIGHTS,
            arm_rotations=not self.wrists_free,
        )

    def line(self) -> str:
        """One line for the user: which calibration, its main lengths and how sure it is."""
        s = self.skeleton
        arm = s.length("LeftLowerArm") + s.length("LeftHand")
        leg = s.length("LeftLowerLeg") + s.length("LeftFoot")
        how = {"motion": "ordinary motion", "height": "a given height", "file": "a saved file"}
        source = how.get(self.kind, f"{self.kind} held")
        scatter = ", ".join(
            f"{name} +-{v * 100:.1f} cm"
            for name, v in zip(("head", "arms", "legs"), self.scatter, strict=True)
            if np.isfinite(v)
        )
        hints = ", joint hints" if self.hinted else ""
        if np.isfinite(self.shoulder_fit):
            hints += f", shoulders from the hands' motion +-{self.shoulder_fit * 100:.1f} cm"
        if self.wrists_free:
            hints += ", elbows from the wrists' places (the hands turn freely about them)"
        return (
            f"calibration from {source} ({self.seconds:.1f} s{hints}): height {s.height:.3f} m, "
            f"arms {arm:.3f} m, legs {leg:.3f} m; sure: {self.sure}"
            + (f" (scatter {scatter})" if scatter else "")
        )


def height_calibration(
    height: float, head_place: np.ndarray | None = None, points: str = "markers"
) -> BodyCalibration:
    """The average adult of ``height`` metres, the points of their kind at their nominal places
    (:func:`~fanfive.pose.body.marker_placement.point_offsets`), their rotations taken as the
    bones' own."""
    return BodyCalibration(
        Skeleton.from_height(height),
        np.broadcast_to(quat.IDENTITY, (N_POINTS, 4)).copy(),
        point_offsets(height, head_place, points),
        "height",
        0.0,
        np.full(3, np.nan),
    )


def _frames(track: PointsTrack, keep: np.ndarray) -> PointsTrack:
    return PointsTrack(
        track.t[keep], track.positions[keep], track.rotations[keep], track.confidence[keep]
    )


def _still_start(track: PointsTrack) -> int:
    """How many samples from the first the performer holds still (0 if they do not)."""
    p = track.positions
    seen = np.all(np.isfinite(p), axis=(1, 2))
    if len(track) == 0 or not seen[0]:
        return 0
    start = p[seen & (track.t <= track.t[0] + 0.5)]
    ref = np.median(start, axis=0)
    far = np.any(np.linalg.norm(p - ref, axis=-1) > STILL_RADIUS_M, axis=1) | ~seen
    n = int(np.argmax(far)) if far.any() else len(track)
    return n if track.t[max(n - 1, 0)] - track.t[0] >= STILL_S else 0


def _mad(values: np.ndarray) -> float:
    v = values[np.isfinite(values)]
    return float(np.median(np.abs(v - np.median(v)))) if v.size else float("nan")


@dataclass(frozen=True)
class _Body:
    """Measured proportions (metres, rest frame) that the skeleton is built from."""

    head_height: float
    waist_height: float
    shoulder: np.ndarray  # right shoulder (UpperArm) joint from the UpperChest joint
    hip: np.ndarray  # right hip (UpperLeg) joint from the Hips joint
    arm: tuple[float, float]  # upper arm, forearm
    leg: tuple[float, float]  # thigh, shin


_MIRROR = np.array([-1.0, 1.0, 1.0])


def _template_body(height: float) -> _Body:
    rest = Skeleton.from_height(height).rest_positions()

    def length(a: str, b: str) -> float:
        return float(np.linalg.norm(rest[BONE[a]] - rest[BONE[b]]))

    return _Body(
        head_height=float(rest[BONE["Head"], 1]),
        waist_height=float(rest[0, 1]),
        shoulder=rest[BONE["RightUpperArm"]] - rest[BONE["UpperChest"]],
        hip=rest[BONE["RightUpperLeg"]] - rest[0],
        arm=(length("LeftUpperArm", "LeftLowerArm"), length("LeftLowerArm", "LeftHand")),
        leg=(length("LeftUpperLeg", "LeftLowerLeg"), length("LeftLowerLeg", "LeftFoot")),
    )


def _skeleton(b: _Body) -> Skeleton:
    """The template's rest pose (T-pose facing +z) moved to the measured proportions: torso
    stretched between the Hips and Head heights, shoulders and hip joints where measured, each
    clavicle's base as far in from its shoulder as the template's for its width."""
    height = b.head_height / _HEAD_FRACTION
    rest = Skeleton.from_height(float(np.clip(height, 0.5, 2.5))).rest_positions()
    hips = rest[0].copy()
    hips[1] = b.waist_height
    torso = [BONE[n] for n in ("Spine", "Chest", "UpperChest", "Neck", "Head")]
    stretch = (b.head_height - b.waist_height) / (rest[BONE["Head"], 1] - rest[0, 1])
    p = rest.copy()
    p[0] = hips
    p[torso] = hips + (rest[torso] - rest[0]) * np.array([1.0, stretch, 1.0])
    chest = p[BONE["UpperChest"]]
    template_shoulder = rest[BONE["RightUpperArm"]] - rest[BONE["UpperChest"]]
    for side, mirror in (("Left", _MIRROR), ("Right", np.ones(3))):
        clavicle, upper = BONE[side + "Shoulder"], BONE[side + "UpperArm"]
        p[upper] = chest + b.shoulder * mirror
        inward = (rest[clavicle] - rest[upper]) * np.array(
            [b.shoulder[0] / template_shoulder[0], 1.0, 1.0]
        )
        p[clavicle] = p[upper] + inward
        direction = mirror * np.array([1.0, 0.0, 0.0])
        p[BONE[side + "LowerArm"]] = p[upper] + b.arm[0] * direction
        p[BONE[side + "Hand"]] = p[BONE[side + "LowerArm"]] + b.arm[1] * direction
        hip = BONE[side + "UpperLeg"]
        p[hip] = hips + b.hip * mirror
        p[BONE[side + "LowerLeg"]] = p[hip] - np.array([0.0, b.leg[0], 0.0])
        foot = BONE[side + "Foot"]
        p[foot] = p[BONE[side + "LowerLeg"]] - np.array([0.0, b.leg[1], 0.0])
        toes = BONE[side + "Toes"]
        p[toes] = p[foot] + (rest[toes] - rest[foot])
    return Skeleton.from_rest_positions(p)


def _kind(joints: np.ndarray, skeleton: Skeleton) -> str:
    """The still pose's kind from its joints (6, 3), by the wrists' span over the Head joint's
    height: a T-pose (above :data:`T_POSE_SPAN_RATIO`), arms down (below
    :data:`ARMS_DOWN_SPAN_RATIO`), else an A-pose."""
    span = float(np.linalg.norm(joints[LEFT_HAND] - joints[RIGHT_HAND]))
    head = skeleton.rest_positions()[BONE["Head"], 1]
    if span > T_POSE_SPAN_RATIO * head:
        return "T-pose"
    return "arms down" if span < ARMS_DOWN_SPAN_RATIO * head else "A-pose"


STRAIGHT_ARM = 0.95
"""An arm reaching farther than this fraction of its length counts as straight: its hand is
taken to be in line with it (how :func:`_motion_mounting` finds a hand marker's mounting)."""


def _motion_mounting(track: PointsTrack, skeleton: Skeleton, offsets: np.ndarray) -> np.ndarray:
    """:func:`~fanfive.pose.body.calibration.measure_mounting` from ordinary motion: in every
    sample the head, pelvis and feet are taken to be upright and facing the way the body faces
    (the heading a positions-only solve finds) in the slowest third of the samples, and a hand
    in line with its arm whenever that arm is straight; each marker's mounting is the mean over
    those samples."""
    positions_only = PointsTrack(
        track.t, track.positions, np.full_like(track.rotations, np.nan), track.confidence
    )
    solved = PoseSolver(skeleton, None, offsets).solve_track(positions_only)
    world = skeleton.world_rotations(solved.local_rotations)
    heading = world[:, 0]
    bones = np.repeat(heading[:, None], N_POINTS, axis=1)
    # Standing moments: the slowest third of the samples (walking tilts pelvis and feet).
    speed = np.full(len(track), np.inf)
    speed[1:] = np.linalg.norm(np.diff(solved.root_positions, axis=0), axis=-1) / np.maximum(
        np.diff(track.t), 1e-9
    )
    bones[speed > np.percentile(speed[np.isfinite(speed)], 33)] = np.nan
    rest = skeleton.rest_positions()
    at = solved.joint_positions
    for point, side in ((LEFT_HAND, "Left"), (RIGHT_HAND, "Right")):
        upper, hand = BONE[side + "UpperArm"], BONE[side + "Hand"]
        reach = at[:, hand] - at[:, upper]
        length = skeleton.length(side + "LowerArm") + skeleton.length(side + "Hand")
        swing = quat.between(
            np.broadcast_to(rest[hand] - rest[upper], reach.shape),
            quat.rotate(quat.conjugate(heading), reach),
        )
        straight = np.linalg.norm(reach, axis=-1) > STRAIGHT_ARM * length
        bones[:, point] = np.where(straight[:, None], quat.multiply(heading, swing), np.nan)
    return mean_rotation(quat.multiply(quat.conjugate(track.rotations), bones))


def _in_frame(q: np.ndarray, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``points`` (T, 2, 3) (left, right) in the frames (T, 4) at ``origin`` (T, 3), each
    left one mirrored to a right one."""
    local = quat.rotate(quat.conjugate(q)[:, None], points - origin[:, None])
    return local * np.stack((_MIRROR, np.ones(3)))


def calibrate_body(
    track: PointsTrack,
    head_place: np.ndarray | None = None,
    hints: HintsTrack | None = None,
    points: str = "markers",
) -> BodyCalibration:
    """A performer's calibration from the first :data:`WINDOW_S` of ``track`` (see the module
    docstring). ``head_place``: where the head point is worn
    (:func:`~fanfive.pose.body.marker_placement.parse_head_marker`; default that of the points'
    kind); ``hints``: joint hints for the same samples as ``track``; ``points``: what the
    points are (:data:`~fanfive.pose.body.marker_placement.POINT_KINDS`: markers on the skin,
    the joints themselves, a pose model's landmarks)."""
    if len(track) == 0:
        raise InputError("calibration: no samples")
    if hints is not None and len(hints) != len(track):
        raise InputError("calibration: joint hints and points differ in length")
    window = track.t <= track.t[0] + WINDOW_S
    # At most MAX_RATE samples a second (the first of each 1/MAX_RATE s): medians and
    # percentiles of a body's proportions need no more, and a live frame waits for this.
    slot = np.floor((track.t - track.t[0]) * MAX_RATE)
    window &= np.concatenate(([True], slot[1:] != slot[:-1]))
    track = _frames(track, window)
    if hints is not None:
        hints = hints.frames(window)
    all_seen = np.all(np.isfinite(track.positions), axis=(1, 2))
    if all_seen.sum() < 10:
        raise InputError("calibration: fewer than 10 samples where all six points are seen")
    n_still = _still_start(track)
    still = np.arange(len(track)) < n_still
    place = head_place_of(points, head_place)
    # 1. A first height: the head marker's height over the Head joint's and the marker's own
    # fractions of it, standing (a still pose, or the head's 90th percentile height).
    head_y = track.positions[all_seen, HEAD, 1]
    head_marker_y = np.median(head_y[:n_still]) if n_still else np.percentile(head_y, 90)
    height = float(head_marker_y / (_HEAD_FRACTION + place[1] / REFERENCE_HEIGHT_M))
    if not 0.5 <= height <= 2.5:
        raise InputError(f"calibration: a head {head_marker_y:.2f} m high is not a standing body")
    body = _template_body(height)
    offsets = point_offsets(height, place, points)
    if n_still:
        mounting = measure_mounting(_frames(track, still), _skeleton(body))
    else:
        mounting = _motion_mounting(track, _skeleton(body), offsets)
    bone_q = quat.multiply(track.rotations, mounting)
    joints = marker_joints(_skeleton(body), track.positions, bone_q, offsets)
    # 2. Standing upright: both ankles at the floor and the head high.
    if n_still:
        upright = still
    else:
        ankle_y = joints[:, [LEFT_FOOT, RIGHT_FOOT], 1]
        floor = np.nanpercentile(ankle_y, 5)
        upright = all_seen & np.all(ankle_y < floor + 0.04, axis=1)
        upright &= joints[:, HEAD, 1] >= np.nanpercentile(joints[upright, HEAD, 1], 60)
    head_heights = joints[upright, HEAD, 1]
    head_height = float(np.median(head_heights))
    waist_height = float(np.median(joints[upright, WAIST, 1]))
    if not 0.3 * head_height < waist_height < 0.8 * head_height:
        raise InputError("calibration: the waist is not between the floor and the head (standing?)")
    body = _with(_template_body(head_height / _HEAD_FRACTION), waist_height=waist_height)
    held = np.median(joints[still], axis=0) if n_still else None
    kind = _kind(held, _skeleton(body)) if held is not None else "motion"
    if kind == "T-pose" and held is not None:
        # Arms out level: the shoulders are as high as the wrists.
        chest_y = _skeleton(body).rest_positions()[BONE["UpperChest"], 1]
        shoulder = body.shoulder.copy()
        shoulder[1] = 0.5 * (held[LEFT_HAND, 1] + held[RIGHT_HAND, 1]) - chest_y
        body = _with(body, shoulder=shoulder)
    # 3. Limb lengths: how far the wrists and ankles get from the shoulders and hip joints
    # where a solve places them; from motion twice, as the solve's shoulders follow the arms'
    # length (a held pose's straight arms move them by under a millimetre).
    hands, feet = [LEFT_HAND, RIGHT_HAND], [LEFT_FOOT, RIGHT_FOOT]
    roots = [BONE[b] for b in ("LeftUpperArm", "RightUpperArm", "LeftUpperLeg", "RightUpperLeg")]
    scatter = [float("nan")] * 2
    for _ in range(1 if n_still else 2):
        at = PoseSolver(_skeleton(body), mounting, offsets).solve_track(track).joint_positions
        reach = np.linalg.norm(at[:, roots] - joints[:, hands + feet], axis=-1)[all_seen]
        arms, legs = reach[:, :2].ravel(), reach[:, 2:].ravel()
        arm, leg = float(np.percentile(arms, ARM_PERCENTILE)), float(np.percentile(legs, 90))
        if n_still:
            # A pose held: its straight limbs, unless the motion after it reaches farther.
            arms, legs = reach[still[all_seen], :2].ravel(), reach[still[all_seen], 2:].ravel()
            arm, leg = max(float(np.median(arms)), arm), float(np.median(legs))
        scatter = [_mad(arms[arms > 0.97 * arm]), _mad(legs[legs > 0.97 * leg])]
        body = _with(
            body, arm=_split(body.arm, arm), leg=(THIGH_SHARE * leg, (1 - THIGH_SHARE) * leg)
        )
    # 4. Shoulders and arm segments from the hands' motion, when their rotations are known.
    body, shoulder_fit, wrists_free = _arms_fitted(body, joints, bone_q, mounting, offsets, track)
    if hints is not None:
        body = _hinted(body, joints, hints, _skeleton(body), mounting, offsets, track)
    skeleton = _skeleton(body)
    seconds = float(track.t[still][-1] - track.t[0]) if n_still else float(track.t[-1] - track.t[0])
    return BodyCalibration(
        skeleton,
        mounting,
        offsets,
        kind,
        seconds,
        np.array([_mad(head_heights), *scatter]),
        hints is not None,
        shoulder_fit,
        wrists_free,
    )


def _arms_fitted(
    b: _Body,
    joints: np.ndarray,
    bone_q: np.ndarray,
    mounting: np.ndarray,
    offsets: np.ndarray,
    track: PointsTrack,
) -> tuple[_Body, float, bool]:
    """``b`` with the shoulders and arm segments :func:`~fanfive.pose.body.arm_fit.fit_arms`
    finds from the wrists ``joints`` and hand bone rotations ``bone_q`` in the thorax frame a
    solve with ``b``'s skeleton places, the fit's scatter (metres) and whether the fit found the
    wrists free (:class:`~fanfive.pose.body.arm_fit.WristsFree`); ``b``, NaN and False without
    enough known hand rotations."""
    hands = [LEFT_HAND, RIGHT_HAND]
    known = np.all(np.isfinite(joints[:, hands]), axis=(1, 2))
    known &= np.all(np.isfinite(bone_q[:, hands]), axis=(1, 2))
    if known.sum() < MIN_SAMPLES:  # positions only (a pose model's): no solve for a thorax
        return b, float("nan"), False
    skeleton = _skeleton(b)
    solved = PoseSolver(skeleton, mounting, offsets).solve_track(track)
    uc = BONE["UpperChest"]
    thorax = skeleton.world_rotations(solved.local_rotations)[:, uc]
    inverse = quat.conjugate(thorax)[:, None]
    wrists = quat.rotate(inverse, joints[:, hands] - solved.joint_positions[:, uc, None])
    rest = skeleton.rest_positions()
    elbow_in_hand = np.stack([rest[BONE[s + "LowerArm"]] - rest[BONE[s + "Hand"]] for s in _SIDES])
    fit = fit_arms(
        wrists, quat.multiply(inverse, bone_q[:, hands]), b.shoulder, b.arm[0], elbow_in_hand
    )
    if not isinstance(fit, ArmFit):
        return b, float("nan"), isinstance(fit, WristsFree)
    return _with(b, shoulder=fit.shoulder, arm=(fit.upper_arm, fit.forearm)), fit.scatter, False


def _with(b: _Body, **changes: object) -> _Body:
    values = {**b.__dict__, **changes}
    return _Body(**values)


def _split(template: tuple[float, float], total: float) -> tuple[float, float]:
    """A limb's two segments at ``total`` length in the template's proportion."""
    k = total / (template[0] + template[1])
    return (template[0] * k, template[1] * k)


def _hinted(
    b: _Body,
    joints: np.ndarray,
    hints: HintsTrack,
    skeleton: Skeleton,
    mounting: np.ndarray,
    offsets: np.ndarray,
    track: PointsTrack,
) -> _Body:
    """``b`` with what the joint hints measure (medians over the samples they are seen):
    segment lengths, and the shoulders and hip joints in the chest's and pelvis' frames."""
    h = np.where(hints.usable()[..., None], hints.positions, np.nan)
    shoulders, elbows, hips, knees = h[:, 0:2], h[:, 2:4], h[:, 4:6], h[:, 6:8]
    wrists = joints[:, [LEFT_HAND, RIGHT_HAND]]
    ankles = joints[:, [LEFT_FOOT, RIGHT_FOOT]]

    def median(d: np.ndarray, fallback: float) -> float:
        d = d[np.isfinite(d)]
        return float(np.median(d)) if d.size >= 5 else fallback

    def dist(a: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.linalg.norm(a - c, axis=-1)

    solved = PoseSolver(skeleton, mounting, offsets).solve_track(track)
    world = skeleton.world_rotations(solved.local_rotations)
    at = solved.joint_positions
    uc = BONE["UpperChest"]
    in_chest = _in_frame(world[:, uc], at[:, uc], shoulders).reshape(-1, 3)
    in_pelvis = _in_frame(world[:, 0], at[:, 0], hips).reshape(-1, 3)

    def centre(points: np.ndarray, fallback: np.ndarray) -> np.ndarray:
        seen = np.all(np.isfinite(points), axis=-1)
        return np.median(points[seen], axis=0) if seen.sum() >= 5 else fallback

    return _with(
        b,
        arm=(median(dist(shoulders, elbows), b.arm[0]), median(dist(elbows, wrists), b.arm[1])),
        leg=(median(dist(hips, knees), b.leg[0]), median(dist(knees, ankles), b.leg[1])),
        shoulder=centre(in_chest, b.shoulder),
        hip=centre(in_pelvis, b.hip),
    )
