"""The high-five controller: orientation limits, the hand in the copy's frame, contact events
against scripted truth, joins and leaves, a second interaction beside the high-five, the CLI."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.errors import InputError
from fanfive.capture.points import SixPoints
from fanfive.control.commands.cli import main
from fanfive.control.controller.chosen import ChosenInteractions
from fanfive.control.controller.contact import ContactEvents, ContactThresholds
from fanfive.control.controller.copies_controller import CopiesController, PerformerUnseen
from fanfive.control.controller.high_five import HighFive
from fanfive.control.controller.interaction import CopyFrames, FrameContext, Interaction
from fanfive.control.controller.orientation import (
    OrientationController,
    OrientationLimits,
    yaw_pitch_quaternion,
)
from fanfive.control.controller.placement import BoothPlacement, InFrontPlacement, grid_slots
from fanfive.control.crowd.simulated import SimulatedCrowd
from fanfive.control.outputs.avatar_copies import avatar_copies_from
from fanfive.control.participants.table import Membership, ParticipantsSample, ParticipantTable

PERFORMER_AT = np.array([0.0, 0.0, 2.5])


def performer(t: float, push: float, hand_x: float = 0.1, hand_y: float = 1.4) -> SixPoints:
    """A performer facing the camera (-z), no rotations known; right hand ``push`` metres in
    front of the waist, ``hand_x`` to the performer's right (world -x), at ``hand_y``."""
    p = PERFORMER_AT + np.array(
        [
            [0.0, 1.55, 0.0],
            [0.3, 0.9, 0.0],
            [-hand_x, hand_y, -push],
            [0.0, 0.95, 0.0],
            [0.1, 0.08, 0.0],
            [-0.1, 0.08, 0.0],
        ]
    )
    return SixPoints(t, p, np.full((6, 4), np.nan), np.ones(6))


def controller(**kw) -> CopiesController:
    from fanfive.pose.body.skeleton import Skeleton

    return CopiesController(InFrontPlacement(0.9), Skeleton.from_height(1.7), **kw)


def one(t: float, pid: str, head: np.ndarray, hand: np.ndarray) -> ParticipantsSample:
    return ParticipantsSample(t, (pid,), np.asarray(head)[None], np.asarray(hand)[None])


# ---- orientation ------------------------------------------------------------------------------


def test_yaw_pitch_quaternion_is_scipy_yx_euler() -> None:
    rng = np.random.default_rng(0)
    yaw, pitch = rng.uniform(-3, 3, 20), rng.uniform(-1.2, 1.2, 20)
    want = Rotation.from_euler("YX", np.stack([yaw, pitch], axis=1)).as_quat()
    got = yaw_pitch_quaternion(yaw, pitch)
    np.testing.assert_allclose(np.abs(np.sum(got * want, axis=1)), 1.0, atol=1e-12)
    # Positive pitch looks down; yaw a faces (sin a, 0, cos a).
    fwd = Rotation.from_quat(yaw_pitch_quaternion(np.array([0.5]), np.array([0.3]))).apply(
        [0, 0, 1]
    )
    np.testing.assert_allclose(
        fwd[0], [math.sin(0.5) * math.cos(0.3), -math.sin(0.3), math.cos(0.5) * math.cos(0.3)]
    )


def _orient(limits: OrientationLimits, roots, heads, head_offset):
    o = OrientationController(limits)
    table = ParticipantTable()
    change = table.sync(tuple(f"p{i}" for i in range(len(roots))))
    assert change is not None
    o.apply(change, roots, heads, head_offset)
    return o


def test_body_turn_is_speed_limited_and_converges() -> None:
    lim = OrientationLimits(body_tau=0.2, body_max_speed=1.0)
    roots = np.zeros((3, 3))
    offset = np.array([0.0, 1.5, 0.0])
    o = _orient(lim, roots, np.array([[0, 1.6, 1.0]] * 3), offset)  # all face +z
    assert np.allclose(o.body_yaw, 0.0)
    goal = np.array([math.pi / 2, -2.5, 0.3])  # participants move round the copies
    heads = np.stack([np.sin(goal), np.full(3, 1.6), np.cos(goal)], axis=1)
    dts = np.random.default_rng(1).uniform(1 / 120, 1 / 20, 400)  # uneven frame times
    prev = o.body_yaw.copy()
    for dt in dts:
        o.update(float(dt), roots, heads, offset)
        step = np.abs((o.body_yaw - prev + math.pi) % (2 * math.pi) - math.pi)
        assert np.all(step <= 1.0 * dt + 1e-9)
        prev = o.body_yaw.copy()
    np.testing.assert_allclose(o.body_yaw, goal, atol=1e-5)


def test_head_yaw_is_limited_relative_to_the_body_and_looks_at_the_head() -> None:
    lim = OrientationLimits(body_max_speed=1e-6, head_yaw_limit=math.radians(60))
    roots = np.zeros((2, 3))
    offset = np.array([0.0, 1.5, 0.1])
    o = _orient(lim, roots, np.array([[0, 1.5, 2.0], [0, 1.5, 2.0]]), offset)
    # Participant 0 moves 30 degrees to the side and lower; participant 1 behind the copy.
    heads = np.array([[2 * math.sin(0.5), 1.2, 2 * math.cos(0.5)], [0.3, 1.5, -2.0]])
    for _ in range(200):
        frames = o.update(1 / 60, roots, heads, offset)
    assert o.head_yaw[1] == pytest.approx(math.radians(60))
    # Head 0 looks exactly at the participant's head (independent geometry, body ~ yaw 0).
    copy_head = frames.to_world(offset)[0]
    d = heads[0] - copy_head
    want = Rotation.from_euler(
        "YX", [math.atan2(d[0], d[2]), math.atan2(-d[1], math.hypot(d[0], d[2]))]
    )
    got = Rotation.from_quat(yaw_pitch_quaternion(o.body_yaw + o.head_yaw, o.head_pitch)[0])
    assert (got.inv() * want).magnitude() < 1e-5


def test_head_turn_speed_limit() -> None:
    lim = OrientationLimits(head_tau=0.0, head_max_speed=2.0, body_max_speed=1e-6)
    roots = np.zeros((1, 3))
    offset = np.array([0.0, 1.5, 0.0])
    o = _orient(lim, roots, np.array([[0, 1.5, 2.0]]), offset)
    heads = np.array([[2.0, 1.5, 2.0]])  # 45 degrees to the side
    o.update(0.1, roots, heads, offset)
    assert o.head_yaw[0] == pytest.approx(0.2, abs=1e-6)  # 2 rad/s for 0.1 s


# ---- the hand --------------------------------------------------------------------------------


def test_hand_xy_follow_the_participant_in_the_copy_frame_and_z_is_the_performers() -> None:
    ctl = controller()
    head = np.array([0.4, 1.6, 5.0])
    hand = np.array([0.5, 1.3, 4.6])
    rng = np.random.default_rng(2)
    t = 0.0
    for _ in range(160):  # about 2 s, uneven frames
        push = 0.3 + 0.15 * math.sin(3 * t)
        out = ctl.update(t, performer(t, push), one(t, "a", head, hand)).copies
        arm = out.limbs["right_arm"]
        # z is exactly the performer's right-hand z in the performer's body frame.
        want_z = out.performer.points[2, 2]
        assert want_z == pytest.approx(push, abs=1e-12)
        assert arm.target_local[0, 2] == want_z
        # The world target is the copy-frame target, placed by the copy's frame.
        np.testing.assert_allclose(
            CopyFrames(out.roots, out.body_yaw).to_local(arm.target), arm.target_local, atol=1e-12
        )
        t += float(rng.uniform(1 / 90, 1 / 30))
    frames = CopyFrames(out.roots, out.body_yaw)
    theirs = frames.to_local(hand[None])[0]
    np.testing.assert_allclose(arm.target_local[0, :2], theirs[:2], atol=1e-3)
    # The copy stands 0.9 m in front of the participant, facing them.
    floor = head * [1, 0, 1]
    assert np.linalg.norm(out.roots[0] - floor) == pytest.approx(0.9)
    to_them = (floor - out.roots[0])[[0, 2]]
    assert math.atan2(*to_them) == pytest.approx(out.body_yaw[0], abs=1e-4)


def test_out_of_reach_hand_stops_at_arm_length_and_bones_match_the_joints() -> None:
    ctl = controller()
    head = np.array([0.0, 1.6, 5.0])
    far = np.array([1.5, 0.2, 4.8])  # low and far to the side
    for k in range(120):
        out = ctl.update(k / 60, performer(k / 60, 0.3), one(k / 60, "a", head, far)).copies
    arm = out.limbs["right_arm"]
    upper, lower = arm.rig.upper, arm.rig.lower
    reach = np.linalg.norm(arm.hand - arm.shoulder, axis=1)
    assert reach[0] == pytest.approx(upper + lower, abs=1e-6)
    p = arm.positions[0]
    assert np.linalg.norm(p[1] - p[0]) == pytest.approx(upper, abs=1e-6)
    assert np.linalg.norm(p[2] - p[1]) == pytest.approx(lower, abs=1e-6)
    # Bone rotations turn the rest bones (T-pose, right arm along +x) onto the solved bones.
    rot = Rotation.from_quat(arm.rotations[0])
    np.testing.assert_allclose(rot[0].apply([upper, 0, 0]), p[1] - p[0], atol=1e-6)
    np.testing.assert_allclose(rot[1].apply([lower, 0, 0]), p[2] - p[1], atol=1e-6)


def test_performer_unseen_then_stale() -> None:
    ctl = controller()
    head, hand = np.array([0.0, 1.6, 5.0]), np.array([0.0, 1.3, 4.6])
    with pytest.raises(PerformerUnseen):
        ctl.update(0.0, SixPoints.unseen(0.0), one(0.0, "a", head, hand))
    ctl.update(0.1, performer(0.1, 0.25), one(0.1, "a", head, hand))
    out = ctl.update(0.2, SixPoints.unseen(0.2), one(0.2, "a", head, hand)).copies
    assert out.performer_stale
    assert out.limbs["right_arm"].target_local[0, 2] == pytest.approx(0.25)


# ---- contact ---------------------------------------------------------------------------------


def test_contact_events_match_a_scripted_approach() -> None:
    """Participants hold their hands in front of their copy until the copy's hand has settled
    on them in x and y, then push straight toward it at constant speeds; the truth is the time
    the gap reaches the threshold, and the approach speed. The performer holds z = 0.40 m.
    "fast" passes through the contact zone within one 30 fps frame; "slow" closes below the
    closing-speed threshold."""
    th = ContactThresholds(distance=0.10, closing_speed=0.3, rearm_distance=0.2, refractory=0.4)
    ctl = controller(interactions=[ChosenInteractions([HighFive(th)])])
    ids = ("a", "b", "c", "fast", "slow")
    starts = np.array([2.0, 2.3, 2.6, 2.1, 2.0])
    speeds = np.array([1.0, 0.6, 1.7, 7.0, 0.2])
    z_a, start_z = 0.40, 0.85
    heads = np.stack([np.arange(5) * 1.5, np.full(5, 1.6), np.full(5, 5.0)], axis=1)
    t, rng = 0.0, np.random.default_rng(3)
    events = []
    frames = None  # hands are scripted in each copy's frame, known once the copies stand
    while t < 4.0:
        gap = start_z - speeds * np.clip(t - starts, 0.0, None)
        local = np.stack([np.full(5, 0.1), np.full(5, 1.4), gap], axis=1)
        hands = heads if frames is None else frames.to_world(local)
        out = ctl.update(t, performer(t, z_a), ParticipantsSample(t, ids, heads, hands))
        frames = CopyFrames(out.copies.roots, out.copies.body_yaw)
        events.append(out.events)
        t += float(rng.uniform(1 / 45, 1 / 28))
    ev = ContactEvents.concat(events)
    got = dict(zip(ev.participant, zip(ev.t, ev.speed, strict=True), strict=True))
    assert sorted(ev.participant) == ["a", "b", "c", "fast"]  # once each (debounced)
    for k, pid in enumerate(ids[:4]):
        t_true = starts[k] + (start_z - z_a - th.distance) / speeds[k]
        assert got[pid][0] == pytest.approx(t_true, abs=1e-6)
        assert got[pid][1] == pytest.approx(speeds[k], rel=1e-6)
    assert all(k == "highfive" for k in ev.kind)


# ---- membership ------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_participants_copy_does_not_depend_on_who_else_is_there() -> None:
    """Many participants join and leave; each one's copy (spot, yaw, hand) is exactly what it
    would be alone."""
    crowd = SimulatedCrowd(60, seed=9, churn=True)
    solo_id = crowd.ids[17]
    everyone, alone = controller(), controller()
    mine: list[np.ndarray] = []
    solo: list[np.ndarray] = []
    counts = set()
    for k in range(int(10.0 * 40)):
        t = k / 40
        s = crowd.sample(t)
        p = performer(t, 0.3 + 0.1 * math.sin(t))
        out = everyone.update(t, p, s).copies
        assert out.ids == everyone.table.ids and set(out.ids) == set(s.ids)
        counts.add(len(out))
        if solo_id in s.ids:
            i = s.ids.index(solo_id)
            o1 = alone.update(t, p, one(t, solo_id, s.head[i], s.right_hand[i])).copies
            row = int(everyone.table.rows([solo_id])[0])
            a1 = out.limbs["right_arm"]
            mine.append(np.r_[out.roots[row], out.body_yaw[row], a1.target_local[row]])
            a2 = o1.limbs["right_arm"]
            solo.append(np.r_[o1.roots[0], o1.body_yaw[0], a2.target_local[0]])
    assert len(counts) > 10 and min(counts) == 0  # joins and leaves happened, all left at the end
    assert len(mine) > 50
    np.testing.assert_allclose(np.array(mine), np.array(solo), atol=1e-12)


def test_a_frames_outputs_stay_as_they_were_after_later_updates() -> None:
    """Outputs may be kept (a recording queue, the browser's sender thread): every array of
    a frame's copies is the same after the following updates, a mixed crowd turning and
    reaching, as when it was made."""
    crowd = SimulatedCrowd(30, seed=4, mix={"high_five": 0.5, "handshake": 0.2, "head_pat": 0.3})
    c = controller()
    kept = []
    for k in range(90):
        t = k / 30
        out = c.update(t, performer(t, 0.3 + 0.2 * math.sin(2 * t)), crowd.sample(t)).copies
        arm = out.limbs["right_arm"]
        arrays = (out.body_yaw, out.head_yaw, out.head_pitch, arm.target_local, arm.hand_local)
        kept.append((arrays, [a.copy() for a in arrays]))
    for arrays, copies in kept:
        for a, b in zip(arrays, copies, strict=True):
            np.testing.assert_array_equal(a, b)


# ---- a second interaction --------------------------------------------------------------------


class _Wave(Interaction):
    """A toy second interaction: the left hand held up beside the head."""

    kind = "wave"
    limb = "left_arm"

    def reset(self) -> None:
        self.n = 0

    def apply(self, change: Membership, ctx: FrameContext) -> None:
        self.n = int(np.count_nonzero(change.keep)) + change.n_joined

    def targets(self, ctx: FrameContext) -> np.ndarray:
        return np.tile([-0.3, 1.8, 0.1], (self.n, 1))

    def events(self, ctx: FrameContext, reached: np.ndarray) -> ContactEvents:
        return ContactEvents.none()


def test_a_second_interaction_plugs_in_beside_the_high_five() -> None:
    crowd = SimulatedCrowd(10, seed=2)
    plain, both = controller(), controller(interactions=[ChosenInteractions(), _Wave()])
    for k in range(60):
        t = k / 30
        s, p = crowd.sample(t), performer(t, 0.3)
        a, b = plain.update(t, p, s), both.update(t, p, s)
    np.testing.assert_array_equal(
        a.copies.limbs["right_arm"].target_local, b.copies.limbs["right_arm"].target_local
    )
    wave = b.copies.limbs["left_arm"]
    np.testing.assert_allclose(wave.target_local, np.tile([-0.3, 1.8, 0.1], (10, 1)))
    with pytest.raises(InputError, match="same limb"):
        controller(interactions=[ChosenInteractions(), ChosenInteractions()])


# ---- the command -----------------------------------------------------------------------------


def _performer_file(path) -> None:
    from fanfive.capture.points import PointsTrack, write_points_csv

    times = np.arange(0.0, 4.0, 1 / 30)
    samples = [performer(t, 0.3 + 0.2 * math.sin(2 * t)) for t in times]
    write_points_csv(path, PointsTrack.from_samples(samples))


@pytest.mark.slow
def test_highfive_command_writes_avatars_events_and_plot(tmp_path, capsys) -> None:
    perf = tmp_path / "points.csv"
    _performer_file(perf)
    out = tmp_path / "out"
    rc = main(["highfive", "--performer", str(perf), "--crowd", "12", "--out", str(out), "-q"])
    assert rc == 0
    assert "12 participants" in capsys.readouterr().out
    with (out / "avatars.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 12 * 120
    assert {"root_x", "body_yaw", "right_hand_z"} <= set(rows[0])
    with (out / "events.csv").open() as f:
        assert next(csv.reader(f)) == ["t", "participant", "kind", "speed", "end", "count"]
    assert (out / "highfive.png").stat().st_size > 10_000


@pytest.mark.slow
def test_highfive_command_participants_file_and_errors(tmp_path, capsys) -> None:
    perf = tmp_path / "points.csv"
    _performer_file(perf)
    bad = tmp_path / "people.csv"
    bad.write_text("t,participant,head_x\n")
    rc = main(["highfive", "--performer", str(perf), "--participants", str(bad), "--out", "o"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "missing column 'head_y'" in err and "\n" not in err
    good = tmp_path / "good.csv"
    from fanfive.control.participants.file import write_participants_csv

    write_participants_csv(
        good, [one(t, "v1", [0.0, 1.6, 5.0], [0.1, 1.3, 4.6]) for t in np.arange(0, 4, 0.1)]
    )
    rc = main(
        ["highfive", "--performer", str(perf), "--participants", str(good), "--out",
         str(tmp_path / "o2"), "--placement", "booths", "-q"]
    )  # fmt: skip
    assert rc == 0


def test_copies_convert_to_the_vr_output_structure() -> None:
    ctl = controller()
    head, hand = np.array([0.3, 1.6, 5.0]), np.array([0.2, 1.4, 4.6])
    for k in range(30):
        out = ctl.update(k / 30, performer(k / 30, 0.3), one(k / 30, "v", head, hand)).copies
    vr = avatar_copies_from(out)
    assert vr.ids == ("v",)
    np.testing.assert_array_equal(vr.root_positions, out.roots)
    facing = Rotation.from_quat(vr.root_rotations[0]).apply([0, 0, 1])
    assert math.atan2(facing[0], facing[2]) == pytest.approx(out.body_yaw[0])
    k = vr.point_names.index("right_hand")
    np.testing.assert_allclose(vr.point_positions[0, k], out.right_hand[0])
    assert np.isnan(vr.point_rotations[0, vr.point_names.index("right_hand_target")]).all()
    np.testing.assert_allclose(vr.point_rotations[0, 0], out.head_rotation[0])


@pytest.mark.slow
def test_marker_performer_faces_the_right_way_through_the_mounting(tmp_path) -> None:
    """The synthetic performer's point rotations are its markers' (identity facing the camera,
    world -z); the run measures the mounting as `fanfive solve` does, so the performer's
    pushes come out forward (+z in the body frame) and the crowd gets high-fives."""
    from fanfive.capture.points import write_points_csv
    from fanfive.capture.synthetic.performer import Performer
    from fanfive.control.commands.highfive import run_highfive

    show = Performer("show")
    path = tmp_path / "show.csv"
    write_points_csv(path, show.truth(np.arange(0.0, show.duration, 1 / 30)))
    summary = run_highfive(path, tmp_path / "out", crowd=40, progress=False)
    assert len(summary.events) > 0
    with (tmp_path / "out" / "avatars.csv").open() as f:
        rows = [r for r in csv.DictReader(f) if r["participant"] == "p000000"]
    root = np.array([[float(r[f"root_{a}"]) for a in "xyz"] for r in rows])
    yaw = np.array([float(r["body_yaw"]) for r in rows])
    target = np.array([[float(r[f"target_{a}"]) for a in "xyz"] for r in rows])
    local = CopyFrames(root, yaw).to_local(target)
    assert local[:, 2].max() > 0.2  # the performer's push reaches forward


@pytest.mark.slow
def test_whole_controller_is_frame_rate_independent_within_2_mm() -> None:
    """The same crowd and performer at 30 and 240 fps: the copies' hand targets agree at the
    common times within 2 mm (the issue's figure for the minimum-jerk hand, here end to end)."""
    crowd = SimulatedCrowd(30, seed=4)
    runs = {}
    for fps in (30, 240):
        ctl = controller()
        kept = []
        for k in range(4 * fps + 1):
            t = k / fps
            out = ctl.update(t, performer(t, 0.3 + 0.15 * math.sin(2 * t)), crowd.sample(t))
            if k % (fps // 30) == 0:
                kept.append(out.copies.right_hand_target)
        runs[fps] = np.array(kept)
    assert np.abs(runs[30] - runs[240]).max() < 0.002


def test_orientation_limits_are_checked() -> None:
    with pytest.raises(InputError, match="head_yaw_limit"):
        OrientationLimits(head_yaw_limit=math.radians(120))
    with pytest.raises(InputError, match="body_max_speed"):
        OrientationLimits(body_max_speed=0.0)


def test_more_participants_than_booths_fails_that_frame_only() -> None:
    """A frame with more participants than booths is refused before anything changes: the
    next frame, with as many as there are booths, is served with one copy per participant."""
    from fanfive.pose.body.skeleton import Skeleton

    ctl = CopiesController(BoothPlacement(grid_slots(2)), Skeleton.from_height(1.7))

    def crowd(t: float, ids: tuple[str, ...]) -> ParticipantsSample:
        heads = np.array([[0.5 * k, 1.6, 4.0] for k in range(len(ids))])
        return ParticipantsSample(t, ids, heads, heads - [0.0, 0.4, 0.3])

    ctl.update(0.0, performer(0.0, 0.1), crowd(0.0, ("a",)))
    with pytest.raises(InputError, match="only 2 booths"):
        ctl.update(1 / 30, performer(1 / 30, 0.1), crowd(1 / 30, ("a", "b", "c")))
    out = ctl.update(2 / 30, performer(2 / 30, 0.1), crowd(2 / 30, ("a", "b"))).copies
    assert out.ids == ("a", "b") and out.roots.shape == (2, 3) and out.right_hand.shape == (2, 3)
    assert len({tuple(r) for r in out.roots.tolist()}) == 2
