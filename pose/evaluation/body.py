"""How right the avatar's body is on bodies and motions fanfive has never seen (``fanfive
body-accuracy``), through the user's own path.

Every figure comes from :func:`fanfive.pose.body.solve.solve_points` — what ``fanfive solve``
calls — given the six points alone (:mod:`.body_motion` makes them: markers on the skin of
retargeted bodies, each starting with a calibration kind), never a true skeleton. Scored over
the clip's own motion (not the calibration pose), against the body's true joints:

* elbows, knees (the LowerArm / LowerLeg joints): median and 95th percentile;
* shoulders, hips (UpperArm / UpperLeg joints): median;
* end effectors (Head, Hands, Feet joints): the share within 1 cm, over the samples where the
  joint the point is worn on lies within the calibrated limb's reach, and how often it does not;
* height: the calibrated skeleton's against the body's own.

Sets: ``test.bvh`` (the clip's own body) per calibration kind with rotations and positions
only; :data:`HELD_OUT_BODIES` retargeted bodies never used for any fit (per kind, their
median over bodies and the worst body); the kinds of motion held out from every fit
(:data:`~.body_motion.HELD_OUT_KINDS`); and with joint hints simulated from the true joints
and filtered as the user's path filters them (:func:`model_hints`), on ``test.bvh`` and,
positions only as a pose model gives them, on the held-out bodies; beside them, labelled, the
calibrated height of fanfive's own
synthetic performers and the IK alone on the clip's true skeleton (:mod:`.body_reference`).
Metres inside, centimetres in the report.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
from fanfive.pose.body import quaternion as quat
from fanfive.pose.body.joint_hints import HINT_BONE_INDEX, N_HINTS, HintsTrack
from fanfive.pose.body.marker_placement import parse_head_marker
from fanfive.pose.body.skeleton import BONE, POINT_BONES
from fanfive.pose.body.solve import solve_points
from fanfive.pose.filter.hints_filter import HintsFilter

from .body_motion import (
    CALIBRATION_KINDS,
    HELD_OUT_KINDS,
    MOTION_KINDS,
    BodyShape,
    Clip,
    Performance,
    make_bodies,
    motion_kinds,
    perform,
    read_clip,
)
from .body_reference import ik_alone_row, synthetic_heights_row

HELD_OUT_BODIES = 20
STRIDE = 2
"""The clip is used at every second frame (15 fps): the calibration and the IK see motion as a
camera at 15 fps would; scoring every frame would only repeat neighbours."""
REACH_TOLERANCE_M = 0.01
GROUPS: dict[str, tuple[str, ...]] = {
    "elbows": ("LeftLowerArm", "RightLowerArm"),
    "knees": ("LeftLowerLeg", "RightLowerLeg"),
    "shoulders": ("LeftUpperArm", "RightUpperArm"),
    "hips": ("LeftUpperLeg", "RightUpperLeg"),
}
# Per point: the root joint of the limb that must reach it (head and waist: none).
_REACH_ROOT = {1: "LeftUpperArm", 2: "RightUpperArm", 4: "LeftUpperLeg", 5: "RightUpperLeg"}
_REACH_LIMB = {
    1: ("LeftLowerArm", "LeftHand"),
    2: ("RightLowerArm", "RightHand"),
    4: ("LeftLowerLeg", "LeftFoot"),
    5: ("RightLowerLeg", "RightFoot"),
}
# BlazePose (full) visibility of shoulders, elbows, hips, knees: how often each is reported
# above 0.5 in a front view of a whole standing body; elbows and knees turned away from the
# camera drop out more (measured shares are the pose-model engineer's; these are round values).
_HINT_SEEN = np.array([0.98, 0.98, 0.9, 0.9, 0.97, 0.97, 0.92, 0.92])


@dataclass(frozen=True)
class Score:
    """One performance's errors, metres, over its scored samples."""

    name: str
    errors: dict[str, np.ndarray]
    end_hit: float  # share of end-effector targets in reach that the solve meets within 1 cm
    end_within: float  # share of reachable end-effector samples within REACH_TOLERANCE_M
    out_of_reach: float  # share of end-effector samples out of the calibrated limbs' reach
    height_error: float
    calibration: str

    def median(self, group: str) -> float:
        return float(np.median(self.errors[group]))

    def p95(self, group: str) -> float:
        return float(np.percentile(self.errors[group], 95))


_PIXEL_M = 2.0 * (2 * 3.0 * np.tan(np.radians(35.0)) / 1920)
MODEL_NOISE_M = np.array([_PIXEL_M, _PIXEL_M, 0.03])
"""A pose model's noise on each point, metres, world x, y, z (the camera looking along +z):
2 px of image noise at 1080p across the view (a 70 degree lens at 3 m: 2 px = 4 mm), 3 cm
along the depth; each frame its own."""


def simulated_hints(p: Performance, seed: int) -> HintsTrack:
    """Joint hints as a pose model would give them, from the true joints: with
    :data:`MODEL_NOISE_M`, seen in the full BlazePose model's pattern (each joint missing in
    runs of about half a second, more often for elbows and knees)."""
    rng = np.random.default_rng(seed)
    true = p.joints[:, HINT_BONE_INDEX]
    n = true.shape[0]
    noise = rng.normal(size=true.shape) * MODEL_NOISE_M
    run = 8  # samples (about half a second at 15 fps)
    blocks = -(-n // run)
    seen = rng.random((blocks, N_HINTS)) < _HINT_SEEN
    seen = np.repeat(seen, run, axis=0)[:n]
    conf = np.where(seen, rng.uniform(0.6, 1.0, size=seen.shape), 0.0)
    return HintsTrack(np.where(seen[..., None], true + noise, np.nan), conf)


def model_hints(p: Performance, seed: int) -> HintsTrack:
    """The hints a user's path hands the IK: :func:`simulated_hints` (what the model sees
    each frame) through the filter ``fanfive track`` and the live loop put them through
    (:class:`~fanfive.pose.filter.hints_filter.HintsFilter`)."""
    return HintsFilter().track(p.points.t, simulated_hints(p, seed))


MODEL_EARS_M = np.array([0.0, 0.08, 0.01])
"""Where the test bodies' ears' midpoint (a pose model's head point) sits from the Head joint,
metres, head rest frame, for a 1.70 m adult; deliberately not the solver's own
(:data:`~fanfive.pose.body.marker_placement.MODEL_PLACES`)."""


def model_points(p: Performance, seed: int) -> PointsTrack:
    """The six points as a pose model gives them, from the true joints: the wrists and ankles
    (the Hand and Foot joints), the hip joints' midpoint, the ears' midpoint
    (:data:`MODEL_EARS_M`, scaled with the body), no rotations, with
    :data:`MODEL_NOISE_M`, unfiltered (as ``fanfive track
    --raw`` writes them: the ``model`` preset of
    :class:`~fanfive.pose.filter.point_filter.PointFilter` scales its noise with the distance
    to one camera, which a clip walking about a 10 m stage leaves far behind)."""
    rng = np.random.default_rng(seed)
    j = p.joints
    at = j[:, POINT_BONES].copy()
    at[:, WAIST] = 0.5 * (j[:, BONE["LeftUpperLeg"]] + j[:, BONE["RightUpperLeg"]])
    head = quat.rotate(p.world[:, BONE["Head"]], MODEL_EARS_M * (p.skeleton.height / 1.70))
    at[:, HEAD] = j[:, BONE["Head"]] + head
    at += rng.normal(size=at.shape) * MODEL_NOISE_M
    n = len(at)
    return PointsTrack(p.points.t, at, np.full((n, N_POINTS, 4), np.nan), np.ones((n, N_POINTS)))


def score(
    p: Performance,
    body: BodyShape,
    frames: np.ndarray | None = None,
    hints: HintsTrack | None = None,
    seen: PointsTrack | None = None,
) -> Score:
    """``p`` (of ``body``) solved through the user's path, told where the head marker is worn
    (``--head-marker``), scored on its motion's samples (all of them, or those of ``frames``:
    a (T,) mask); with ``seen``, a pose model's points (:func:`model_points`) solved as such
    instead of the markers'."""
    if seen is None:
        head = parse_head_marker(body.head_marker)
        solved = solve_points(p.points, hints=hints, head_place=head)
    else:
        solved = solve_points(seen, hints=hints, points="model")
    mask = p.clip_frame >= 0
    if frames is not None:
        mask &= frames
    joints = solved.poses.joint_positions
    err = np.linalg.norm(joints - p.joints, axis=-1)[mask]
    errors = {g: err[:, [BONE[b] for b in bones]].ravel() for g, bones in GROUPS.items()}
    skeleton = solved.calibration.skeleton
    ends = [HEAD, LEFT_HAND, RIGHT_HAND, LEFT_FOOT, RIGHT_FOOT]
    end_err = err[:, [POINT_BONES[i] for i in ends]]
    reachable = np.ones_like(end_err, bool)
    for k, i in enumerate(ends[1:], 1):
        reach = sum(skeleton.length(b) for b in _REACH_LIMB[i])
        root = BONE[_REACH_ROOT[i]]
        d = np.linalg.norm(p.joints[mask, POINT_BONES[i]] - joints[mask, root], axis=-1)
        reachable[:, k] = d <= reach
    within = float(np.mean(end_err[reachable] <= REACH_TOLERANCE_M))
    # The IK's own aim: the solved end joints against their targets, where those are in reach.
    aims = np.ones_like(end_err, bool)
    for k, i in enumerate(ends[1:], 1):
        reach = sum(skeleton.length(b) for b in _REACH_LIMB[i])
        root = joints[mask, BONE[_REACH_ROOT[i]]]
        aims[:, k] = np.linalg.norm(solved.targets[mask, i] - root, axis=-1) <= reach
    gap = solved.gap[mask][:, ends]
    return Score(
        body.name,
        errors,
        float(np.mean(gap[aims] <= REACH_TOLERANCE_M)),
        within,
        float(1.0 - reachable.mean()),
        skeleton.height - p.skeleton.height,
        solved.calibration.line(),
    )


def _row(label: str, s: list[Score]) -> str:
    """A table row: medians over the scores of each figure (one score: its own figures)."""

    def over(f: Iterable[float]) -> float:
        return float(np.median(list(f))) * 100

    return (
        f"{label:<34} {over(x.median('elbows') for x in s):5.1f}"
        f" {over(x.p95('elbows') for x in s):5.1f}"
        f" {over(x.median('knees') for x in s):5.1f} {over(x.p95('knees') for x in s):5.1f}"
        f" {over(x.median('shoulders') for x in s):5.1f} {over(x.median('hips') for x in s):5.1f}"
        f" {over(x.end_hit for x in s):5.0f}% {over(x.end_within for x in s):5.0f}%"
        f" {over(x.out_of_reach for x in s):4.1f}%"
        f" {over(x.height_error for x in s):+5.1f}"
    )


HEADER = (
    f"{'set':<34} {'elbow':>5} {'p95':>5} {'knee':>5} {'p95':>5} {'shld':>5} {'hip':>5}"
    f" {'aim':>6} {'<1cm':>6} {'far':>5} {'dH':>5}\n"
    f"{'':<34} {'cm':>5} {'cm':>5} {'cm':>5} {'cm':>5} {'cm':>5} {'cm':>5}"
    f" {'<1cm':>6} {'true':>6} {'':>5} {'cm':>5}"
)
"""elbow/knee: median and p95; shld/hip: median; aim <1cm: head, hands and feet within 1 cm of
the IK's targets (the joints the markers are worn on, as calibrated) where those are within the
calibrated limbs' reach; true <1cm: within 1 cm of the TRUE joints where those are in reach;
far: true end joints out of the calibrated reach; dH: calibrated height error."""


def _worst(scores: list[Score]) -> str:
    by_median = max(scores, key=lambda s: max(s.median("elbows"), s.median("knees")))
    by_p95 = max(scores, key=lambda s: max(s.p95("elbows"), s.p95("knees")))
    return (
        f"  worst body by median: {by_median.name} elbows {by_median.median('elbows') * 100:.1f} / "
        f"knees {by_median.median('knees') * 100:.1f} cm; by p95: {by_p95.name} elbows "
        f"{by_p95.p95('elbows') * 100:.1f} / knees {by_p95.p95('knees') * 100:.1f} cm"
    )


def body_accuracy(
    bvh: str | Path,
    bodies: int = HELD_OUT_BODIES,
    kinds: tuple[str, ...] = CALIBRATION_KINDS,
    progress: bool = False,
) -> str:
    """The whole report (see the module docstring) for the clip at ``bvh``, with ``bodies``
    held-out bodies per calibration kind."""
    start = time.perf_counter()
    clip = read_clip(bvh, STRIDE)
    own = BodyShape("test.bvh", clip.skeleton.height, 1.0, 1.0, 1.0, 1.0, "forehead", 7)
    lines = [HEADER]

    def say(line: str) -> None:
        lines.append(line)
        if progress:
            print(line, file=sys.stderr, flush=True)

    if progress:
        print(HEADER, file=sys.stderr, flush=True)
    for rotations in (True, False):
        for kind in kinds:
            p = perform(clip, own, kind, rotations)
            s = score(p, own)
            say(_row(f"test.bvh {kind}{'' if rotations else ' positions'}", [s]))
    landmark_rows = []  # the points as a pose model gives them, from the same performances
    for rotations in (True, False):
        for kind in kinds:
            p = perform(clip, own, kind, rotations)
            hints = model_hints(p, 3)
            hinted = score(p, own, hints=hints)
            say(_row(f"test.bvh {kind}{'' if rotations else ' positions'} + hints", [hinted]))
            if not rotations:
                at = score(p, own, hints=hints, seen=model_points(p, 4))
                landmark_rows.append(_row(f"test.bvh {kind} model's points + hints", [at]))
    for row in landmark_rows:
        say(row)
    say(_held_out_motions(clip, own))
    say(synthetic_heights_row())
    say(ik_alone_row(clip))
    heights: dict[str, list[float]] = {}
    held_out = make_bodies(bodies, True)
    for kind in kinds:
        scores = [score(perform(clip, b, kind), b) for b in held_out]
        say(_row(f"{bodies} held-out bodies, {kind}", scores))
        say(_worst(scores))
        for b, s in zip(held_out, scores, strict=True):
            heights.setdefault(b.head_marker, []).append(abs(s.height_error))
    say(
        "  height, worst |error| over the held-out bodies and kinds by head-marker place: "
        + ", ".join(f"{k} {max(v) * 100:.1f} cm" for k, v in heights.items())
    )
    # The pose model's case: the markers' places without rotations, and the points as the
    # model gives them (at its landmarks), each with the joint hints; one performance for both.
    skin: dict[str, list[Score]] = {kind: [] for kind in kinds}
    landmarks: dict[str, list[Score]] = {kind: [] for kind in kinds}
    for kind in kinds:
        for b in held_out:
            p = perform(clip, b, kind, False)
            hints = model_hints(p, 3)
            skin[kind].append(score(p, b, hints=hints))
            landmarks[kind].append(score(p, b, hints=hints, seen=model_points(p, 4)))
    for label, sets in (("positions", skin), ("model's points", landmarks)):
        for kind in kinds:
            say(_row(f"{bodies} held-out, {kind} {label} + hints", sets[kind]))
            say(_worst(sets[kind]))
    lines.append(f"({time.perf_counter() - start:.0f} s)")
    return "\n".join(lines)


def _held_out_motions(clip: Clip, body: BodyShape) -> str:
    """Rows of the kinds of motion no fit saw: the markers with rotations, and a pose model's
    points with its hints."""
    kinds = motion_kinds(clip)
    label = f"held-out motions ({', '.join(HELD_OUT_KINDS)})"
    rows = []
    for rotations in (True, False):
        p = perform(clip, body, "A-pose", rotations)
        frame_kind = np.where(p.clip_frame >= 0, kinds[np.maximum(p.clip_frame, 0)], -1)
        held = np.isin(frame_kind, [MOTION_KINDS.index(k) for k in HELD_OUT_KINDS])
        if rotations:
            rows.append(_row(label, [score(p, body, held)]))
        else:
            seen = model_points(p, 4)
            modelled = score(p, body, held, hints=model_hints(p, 3), seen=seen)
            rows.append(_row(f"{label}, model's points + hints", [modelled]))
    return "\n".join(rows)
