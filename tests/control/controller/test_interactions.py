"""Handshake, shoulder tap and head pat beside the high-five: targets against independent
geometry, events against the script and against contacts counted from avatars.csv, 30 vs
240 fps, a mixed crowd row by row, choices changing mid-show."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from fanfive.capture.points import PointsTrack, SixPoints, write_points_csv
from fanfive.control.commands.cli import main
from fanfive.control.controller.contact import ContactEvents
from fanfive.control.controller.copies_controller import CopiesController
from fanfive.control.controller.minimum_jerk import point_to_point
from fanfive.control.controller.placement import InFrontPlacement
from fanfive.control.crowd.simulated import SimulatedCrowd, parse_mix
from fanfive.control.participants.file import write_participants_csv
from fanfive.control.participants.table import INTERACTION_KINDS, ParticipantsSample
from fanfive.pose.body.skeleton import BONE, Skeleton

PERFORMER_AT = np.array([0.0, 0.0, 2.5])
SKELETON = Skeleton.from_height(1.7)
WAIST_Y = 0.95
# The performer's right shoulder in their body frame (rest skeleton standing at the waist, as
# the controller takes it when no solved pose is given).
REST = SKELETON.rest_positions()
SHOULDER = REST[BONE["RightUpperArm"]] + np.array([0.0, WAIST_Y, 0.0]) - REST[BONE["Hips"]]
# The participant's head and right hand (world, held still); their copy stands DISTANCE in
# front of them (toward the stage at the origin; close enough to reach with the arm as IK
# solves it), facing +z (yaw 0): copy frame = world - root.
# For a head pat the participant stands closer and bows (a 1.7 m copy's arm is 0.52 m long).
HEAD = {"head_pat": np.array([0.0, 1.45, 5.0])}
HAND = np.array([0.15, 1.05, 4.75])
DISTANCE = {"head_pat": 0.35}


def head_of(kind: str) -> np.ndarray:
    return HEAD.get(kind, np.array([0.0, 1.6, 5.0]))


def root_of(kind: str) -> np.ndarray:
    return np.array([0.0, 0.0, head_of(kind)[2] - DISTANCE.get(kind, 0.40)])


# Markers on a body facing the camera (-z): turned half a turn about y from the rest pose, which
# faces +z. (With the identity here, as before, `--height`'s nominal mounting, which takes a
# marker's rotation as its bone's own, read a performer facing away: the hand behind the
# body, no reach, no interaction; the calibrated path measures the mounting and did not mind.)
FACING_CAMERA = np.tile([0.0, 1.0, 0.0, 0.0], (6, 1))


def performer(t: float, hand: np.ndarray, rotations: bool = False) -> SixPoints:
    """The performer facing the camera (-z), right hand at ``hand`` in their body frame (x right,
    y up, z forward; world x = -x, world z = 2.5 - z); ``rotations``: the markers' too (as the
    marker tracker gives them), else none."""
    x, y, z = hand
    p = PERFORMER_AT + np.array(
        [[0, 1.55, 0], [0.3, 0.9, 0], [-x, y, -z], [0, WAIST_Y, 0], [0.1, 0.08, 0], [-0.1, 0.08, 0]]
    )
    return SixPoints(t, p, FACING_CAMERA if rotations else np.full((6, 4), np.nan), np.ones(6))


REST_HAND = np.array([0.2, 0.9, 0.06])
REACHED = SHOULDER + np.array([-0.05, 0.10, 0.44])  # forward, 10 cm above the shoulder


def _bump(t: float, t0: float, offset: np.ndarray, length: float = 0.2) -> np.ndarray:
    """A minimum-jerk excursion by ``offset`` from t0 and back, each way ``length`` s."""
    zero = np.zeros(3)
    there = point_to_point(zero, offset, length, t - t0)
    return there - point_to_point(zero, offset, length, t - t0 - length)


TAPS = (2.0, 2.5, 3.0)
STROKES = ((2.3, 0.10), (2.9, -0.10), (3.5, 0.10))  # (time, sideways move) while touching
SHAKES = (2.6, 2.9, 3.2)


REACH_END_S = 1.3  # the script's reach forward ends


def script(kind: str, t: float) -> np.ndarray:
    """The performer's right hand (body frame) doing ``kind`` once: reach forward over
    0.5-1.3 s, the action, back to rest over 4.5-5.3 s."""
    reach = point_to_point(REST_HAND, REACHED, REACH_END_S - 0.5, t - 0.5)
    # Withdrawing: back first, then down (lowering the hand first would tap once more).
    back = point_to_point(np.zeros(3), [0.0, 0.0, REST_HAND[2] - REACHED[2]], 0.4, t - 4.5)
    back += point_to_point(
        np.zeros(3), [REST_HAND[0] - REACHED[0], REST_HAND[1] - REACHED[1], 0.0], 0.4, t - 4.9
    )
    hand = reach + back
    if kind == "shoulder_tap":  # down to shoulder height and up, three times
        for t0 in TAPS:
            hand = hand + _bump(t, t0, np.array([0.0, -0.12, 0.0]))
    elif kind == "head_pat":  # down onto the head 1.9-4.1 s, stroking sideways meanwhile
        hand = hand + point_to_point(np.zeros(3), [-0.05, -0.12, 0], 0.3, t - 1.9)
        hand = hand - point_to_point(np.zeros(3), [0, -0.12, 0], 0.3, t - 4.1)
        for t0, dx in STROKES:
            hand = hand + point_to_point(np.zeros(3), [dx, 0, 0], 0.4, t - t0)
    elif kind == "handshake":  # lower to waist height, shake
        hand = hand + point_to_point(np.zeros(3), [0, -0.3, 0], 0.5, t - 1.0)
        hand = hand - point_to_point(np.zeros(3), [0, -0.3, 0], 0.5, t - 4.0)
        for t0 in SHAKES:
            hand = hand + _bump(t, t0, np.array([0.0, 0.03, 0.0]), 0.15)
    return hand


def run(kind: str, fps: float, seconds: float = 6.0, controller: CopiesController | None = None):
    """Run one participant choosing ``kind`` against the script; (times, hand targets, hands
    after IK, both copy frames (T, 3), events)."""
    ctl = controller or CopiesController(InFrontPlacement(DISTANCE.get(kind, 0.40)), SKELETON)
    code = np.array([INTERACTION_KINDS.index(kind)], np.int8)
    times = np.arange(0.0, seconds, 1.0 / fps)
    targets, hands, events = [], [], []
    for t in times:
        sample = ParticipantsSample(t, ("a",), head_of(kind)[None], HAND[None], interaction=code)
        out = ctl.update(t, performer(t, script(kind, t)), sample)
        arm = out.copies.limbs["right_arm"]
        targets.append(arm.target_local[0])
        hands.append(arm.hand_local[0])
        events.append(out.events)
    events.append(ctl.finish())
    return times, np.array(targets), np.array(hands), ContactEvents.concat(events)


def true_target(kind: str, t: float) -> np.ndarray:
    """Where the copy's hand should be (copy frame) once reaching, from the participant's
    geometry alone: their hand; their left shoulder 0.20 m below and 0.18 m to the left of
    the head (facing their copy, -z, their left is +x); 0.13 m above the head and 0.04 m
    toward the face, plus the performer's sideways stroke; plus the lift (hand above the
    performer's own shoulder)."""
    head = head_of(kind) - root_of(kind)
    hand = script(kind, t)
    lift = min(max(hand[1] - SHOULDER[1], 0.0), 0.15)
    if kind == "handshake":
        return HAND - root_of(kind)
    if kind == "shoulder_tap":
        return head + np.array([0.18, -0.20 + lift, 0.0])
    side = min(max(hand[0] - SHOULDER[0] + 0.05, -0.08), 0.08)
    return head + np.array([side, 0.13 + lift, -0.04])


@pytest.mark.parametrize("kind", ["handshake", "shoulder_tap", "head_pat"])
def test_the_hand_reaches_its_target_within_1_cm(kind: str, figure) -> None:
    times, _, hands, _ = run(kind, 60.0)
    want = np.array([true_target(kind, t) for t in times])
    # Reaching, the tracker settled on the target (for the handshake: before the shake).
    settled = (times > 2.0) & (times < (2.55 if kind == "handshake" else 4.0))
    err = np.linalg.norm(hands[settled] - want[settled], axis=1)
    figure(f"{kind}: the hand within {1e3 * err.max():.2f} mm of its target (largest, settled)")
    assert err.max() < 0.01, f"{kind}: {1e3 * err.max():.1f} mm"
    # Not reaching: the copy's hand mirrors the performer's own (tracked, settled).
    idle = times < 0.45
    np.testing.assert_allclose(hands[idle], np.tile(REST_HAND, (idle.sum(), 1)), atol=1e-9)


def _crossings(t: np.ndarray, d: np.ndarray, on: float, off: float) -> list[tuple[float, float]]:
    """Touches (start, end) of a distance series with hysteresis, crossings interpolated
    linearly (from or to an infinite distance: at the frame itself): an independent count."""
    out, start = [], None
    for k in range(1, len(t)):
        a, b, dt = d[k - 1], d[k], t[k] - t[k - 1]
        if start is None and b <= on < a:
            start = t[k] if np.isinf(a) else t[k - 1] + dt * (a - on) / (a - b)
        elif start is not None and b > off >= a:
            out.append((start, t[k - 1] if np.isinf(b) else t[k - 1] + dt * (off - a) / (b - a)))
            start = None
    return out


def _script_touches(kind: str, on: float, off: float) -> list[tuple[float, float]]:
    """The script's touches in continuous time (1 ms grid): the distance of the true target's
    lift above the surface (the hand sits on the target otherwise)."""
    t = np.arange(1.5, 4.4, 1e-3)
    height = np.array([true_target(kind, s)[1] for s in t]) + root_of(kind)[1]
    base = head_of(kind)[1] + {"shoulder_tap": -0.20, "head_pat": 0.13}[kind]
    return _crossings(t, height - base, on, off)


@pytest.mark.parametrize(
    ("kind", "count"), [("shoulder_tap", len(TAPS)), ("head_pat", len(STROKES))]
)
def test_taps_and_strokes_match_the_script(kind: str, count: int, figure) -> None:
    fps = 30.0
    _, _, _, ev = run(kind, fps)
    assert ev.kind == (kind,) and ev.participant == ("a",)  # one episode, nothing false
    touches = _script_touches(kind, 0.02, 0.04)
    figure(
        f"{kind} at {fps:.0f} fps: {len(ev.kind)} episode, count {int(ev.count[0])} (script "
        f"{count}); start {1e3 * abs(ev.t[0] - touches[0][0]):.2f} ms, end "
        f"{1e3 * abs(ev.end[0] - touches[-1][1]):.2f} ms from the script's touches"
    )
    assert int(ev.count[0]) == count
    if kind == "shoulder_tap":
        assert len(touches) == len(TAPS)
    assert abs(ev.t[0] - touches[0][0]) <= 1 / fps
    assert abs(ev.end[0] - touches[-1][1]) <= 1 / fps


def test_a_handshake_grip_matches_the_script() -> None:
    fps = 30.0
    times, _, hands, ev = run("handshake", fps)
    assert ev.kind == ("handshake",) and int(ev.count[0]) == 1
    gap = np.linalg.norm(hands - (HAND - root_of("handshake")), axis=1)
    grips = _crossings(times, gap, 0.02, 0.05)
    assert len(grips) == 1
    assert ev.t[0] == pytest.approx(grips[0][0], abs=1e-9)
    assert ev.end[0] == pytest.approx(grips[0][1], abs=1e-9)
    # The grip starts as the reach arrives and lasts until the performer withdraws at 4.5 s.
    assert 1.0 < ev.t[0] < 2.0 and 4.5 <= ev.end[0] < 5.0
    # While gripped, the hand shakes up and down with the performer's own shake.
    during = (times > 2.5) & (times < 3.5)
    assert np.ptp(hands[during, 1]) > 0.01


@pytest.mark.parametrize("kind", ["high_five", "handshake", "shoulder_tap", "head_pat"])
def test_30_and_240_fps_hand_paths_agree_within_2_mm(kind: str, figure) -> None:
    _, _, slow, _ = run(kind, 30.0)
    _, _, fast, _ = run(kind, 240.0)
    figure(f"{kind}: 30 vs 240 fps hand paths within {1e3 * np.abs(fast[::8] - slow).max():.3f} mm")
    assert np.abs(fast[::8] - slow).max() < 0.002


CALIBRATION_S = 2.5  # the command measures the markers' mounting over the first 2 s


def _write_inputs(tmp_path, kind: str, fps: float = 30.0):
    """The script after CALIBRATION_S of standing still, hands apart."""
    times = np.arange(0.0, 6.0 + CALIBRATION_S, 1 / fps)
    perf, part = tmp_path / "points.csv", tmp_path / "participants.csv"
    track = [performer(t, script(kind, t - CALIBRATION_S), rotations=True) for t in times]
    write_points_csv(perf, PointsTrack.from_samples(track))
    code = np.array([INTERACTION_KINDS.index(kind)], np.int8)
    head = head_of(kind)[None]
    samples = [ParticipantsSample(t, ("a",), head, HAND[None], interaction=code) for t in times]
    write_participants_csv(part, samples)
    return perf, part


def _read(path):
    with path.open() as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
@pytest.mark.parametrize("calibration", [[], ["--height", "1.7"]], ids=["measured", "height"])
@pytest.mark.parametrize("kind", ["shoulder_tap", "head_pat", "handshake"])
def test_events_equal_the_contacts_counted_in_avatars_csv(
    tmp_path, kind: str, calibration: list[str], figure
) -> None:
    """Through the command: events.csv against the contacts of the copy's hand with its target,
    counted by the test from avatars.csv and participants.csv geometry alone; the skeleton and
    the markers' mounting measured from the script's still start (the user's default path), or
    a given height with the markers at their nominal places."""
    perf, part = _write_inputs(tmp_path, kind)
    out = tmp_path / "out"
    args = ["highfive", "--performer", str(perf), "--participants", str(part), "--out", str(out)]
    distance = ["--distance", str(DISTANCE.get(kind, 0.40))]
    assert main([*args, *distance, *calibration, "-q"]) == 0
    rows = _read(out / "avatars.csv")
    assert {r["interaction"] for r in rows} == {kind}
    t = np.array([float(r["t"]) for r in rows])
    hand = np.array([[float(r[f"right_hand_{a}"]) for a in "xyz"] for r in rows])
    root = np.array([[float(r[f"root_{a}"]) for a in "xyz"] for r in rows])
    theirs = np.array([[float(r[f"participant_hand_{a}"]) for a in "xyz"] for r in rows])
    yaw = np.array([float(r["body_yaw"]) for r in rows])
    head = head_of(kind)
    face = (root - head) * [1, 0, 1]
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    left = np.stack([-face[:, 2], np.zeros(len(t)), face[:, 0]], axis=1)
    if kind == "handshake":
        d, on, off = np.linalg.norm(hand - theirs, axis=1), 0.02, 0.05
    elif kind == "shoulder_tap":
        shoulder = head + [0.0, -0.20, 0.0] + 0.18 * left
        d, on, off = np.linalg.norm(hand - shoulder, axis=1), 0.02, 0.04
    else:
        # Over the head (within 9 cm of its top's vertical line): the height above the top.
        rel = hand - (head + [0.0, 0.13, 0.0] + 0.04 * face)
        over = np.hypot(rel[:, 0], rel[:, 2]) <= 0.09
        d, on, off = np.where(over, np.abs(rel[:, 1]), np.inf), 0.02, 0.04
    touches = _crossings(t, d, on, off)
    if kind != "handshake":
        # A tap or a pat counts once the reach has arrived (reaching.TOUCH_FROM), not a brush
        # on the way there (with --height's skeleton the hand grazes the head at 3.6 s).
        touches = [c for c in touches if c[0] >= CALIBRATION_S + REACH_END_S]
    events = _read(out / "events.csv")
    assert [e["kind"] for e in events] == [kind]
    ev = events[0]
    assert float(ev["t"]) == pytest.approx(touches[0][0], abs=1e-6)
    assert float(ev["end"]) == pytest.approx(touches[-1][1], abs=1e-6)
    if kind == "shoulder_tap":
        assert int(ev["count"]) == len(touches) == len(TAPS)
    elif kind == "head_pat":
        # Strokes: sideways (the copy's x) sweeps of >= 3 cm while touching, counted here.
        x = hand[:, 0] * np.cos(yaw) - hand[:, 2] * np.sin(yaw)
        inside = (t >= touches[0][0]) & (t <= touches[-1][1])
        strokes, ext, direction = 0, x[inside][0], 0
        for v in x[inside][1:]:
            if direction == 0 and abs(v - ext) >= 0.03:
                strokes, direction, ext = 1, int(np.sign(v - ext)), v
            elif direction and (v - ext) * direction > 0:
                ext = v
            elif direction and (ext - v) * direction >= 0.03:
                strokes, direction, ext = strokes + 1, -direction, v
        # against the geometry; the script's own three strokes are checked with the script's
        # skeleton in test_taps_and_strokes_match_the_script (a calibrated one may stroke more)
        assert int(ev["count"]) == strokes >= len(STROKES)
    else:
        assert int(ev["count"]) == len(touches) == 1
    counted = strokes if kind == "head_pat" else len(touches)
    figure(
        f"{kind} through fanfive highfive {' '.join(calibration) or '(calibrated)'}: "
        f"events.csv count {ev['count']}, counted from "
        f"avatars.csv {counted} ({'strokes' if kind == 'head_pat' else 'contacts'})"
    )


@pytest.mark.slow
def test_in_a_mixed_crowd_each_copy_is_what_it_would_be_alone() -> None:
    """Sixty participants of every kind join and leave (rows grouped by kind every frame); the
    copies of one of each kind (spot, yaw, hand) are exactly what they are alone (with the
    same performer from the same start: what follows the performer alone is shared)."""

    mix = parse_mix("high_five=1,handshake=1,shoulder_tap=1,head_pat=1")
    crowd = SimulatedCrowd(60, seed=9, churn=True, mix=mix)
    codes = crowd.interaction
    assert codes is not None
    chosen = [crowd.ids[int(np.flatnonzero(codes == k)[0])] for k in range(4)]
    everyone = CopiesController(InFrontPlacement(), SKELETON)
    alone = {pid: CopiesController(InFrontPlacement(), SKELETON) for pid in chosen}
    got: dict[str, list[np.ndarray]] = {pid: [] for pid in chosen}
    want: dict[str, list[np.ndarray]] = {pid: [] for pid in chosen}
    for k in range(int(8.0 * 40)):
        t = k / 40
        s = crowd.sample(t)
        p = performer(t, script("shoulder_tap", t % 6.0))
        out = everyone.update(t, p, s).copies
        for pid in chosen:
            if pid not in s.ids:  # alone, but on the same clock (the performer's state)
                alone[pid].update(t, p, ParticipantsSample.empty(t))
                continue
            i = s.ids.index(pid)
            one = ParticipantsSample(
                t,
                (pid,),
                s.head[i : i + 1],
                s.right_hand[i : i + 1],
                interaction=s.interaction[i : i + 1],
            )
            solo = alone[pid].update(t, p, one).copies
            row = int(everyone.table.rows([pid])[0])
            got[pid].append(
                np.r_[out.roots[row], out.body_yaw[row], out.limbs["right_arm"].hand_local[row]]
            )
            want[pid].append(
                np.r_[solo.roots[0], solo.body_yaw[0], solo.limbs["right_arm"].hand_local[0]]
            )
            assert out.interaction is not None and out.interaction[row] == s.interaction[i]
    for pid in chosen:
        assert len(got[pid]) > 50
        np.testing.assert_allclose(np.array(got[pid]), np.array(want[pid]), atol=1e-12)


def test_changing_the_choice_closes_the_episode_and_moves_on_smoothly() -> None:
    """A participant tapped on the shoulder switches to a high-five mid-series: the series is
    reported at once (its taps so far), the hand goes on from where it is at human speed."""
    ctl = CopiesController(InFrontPlacement(0.40), SKELETON)
    tap, five = (
        np.array([INTERACTION_KINDS.index(k)], np.int8) for k in ("shoulder_tap", "high_five")
    )
    head = head_of("shoulder_tap")[None]
    events, hands = [], []
    fps = 60.0
    for t in np.arange(0.0, 4.0, 1 / fps):
        code = tap if t < 2.7 else five
        sample = ParticipantsSample(t, ("a",), head, HAND[None], interaction=code)
        out = ctl.update(t, performer(t, script("shoulder_tap", t)), sample)
        events.append(out.events)
        hands.append(out.copies.right_hand[0])
    ev = ContactEvents.concat(events)
    assert ev.kind == ("shoulder_tap",) and int(ev.count[0]) == 2  # the taps before 2.7 s
    assert ev.end[0] <= 2.7 + 1 / fps
    assert np.max(np.linalg.norm(np.diff(hands, axis=0), axis=1) * fps) <= 2.0 * (1 + 1e-5)
