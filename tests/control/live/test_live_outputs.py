"""The live pipeline's own poses reach real python-osc servers on loopback as VMC bones,
VRChat trackers and VMT devices, each decoding to what the pipeline computed."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fanfive.capture.sources.video import VideoFileSource
from fanfive.control.live.loop import LiveLoop
from fanfive.control.live.outputs import VmcOutput, VmtOutput, VrchatOutput
from fanfive.control.live.session import SessionSettings
from fanfive.control.live.show import build_pipeline
from fanfive.control.outputs.vmc import VmcSender
from fanfive.control.outputs.vmt import VmtSender
from fanfive.control.outputs.vrchat_osc import VrchatTrackerSender
from fanfive.fixtures import DEMO_RECORDING
from fanfive.pose.body.skeleton import BONE, BONE_NAMES

from osc_loopback import RecordingServer, bundle_messages

DEMO = DEMO_RECORDING


class Collect:
    def __init__(self) -> None:
        self.poses: list = []

    def send(self, result) -> None:
        if result.pose is not None:
            self.poses.append(result.pose)

    def close(self) -> None:
        pass


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (radians) between rotations given as (..., 4) quaternions x, y, z, w."""
    d = np.abs(np.sum(a * b, axis=-1)) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return 2 * np.arccos(np.clip(d, -1.0, 1.0))


def _messages(server: RecordingServer) -> list[tuple[str, list]]:
    return [m for d in server.datagrams for m in bundle_messages(d)]


@pytest.mark.slow
def test_pipeline_poses_decode_from_vmc_vrchat_and_vmt():
    collect = Collect()
    with RecordingServer() as vmc, RecordingServer() as vrchat, RecordingServer() as vmt:
        with VideoFileSource(DEMO / "video.mp4", realtime=True, end=3.5) as video:
            pipeline = build_pipeline(SessionSettings(source="demo"), video.camera)
            outputs = [
                VmcOutput(VmcSender("127.0.0.1", vmc.port, rate_hz=None)),
                VrchatOutput(VrchatTrackerSender("127.0.0.1", vrchat.port, rate_hz=None)),
                VmtOutput(VmtSender("127.0.0.1", vmt.port, rate_hz=None)),
                collect,
            ]
            LiveLoop(video, pipeline, outputs).run()
        assert len(collect.poses) >= 10
        sent = [o.sender.stats.datagrams_sent for o in outputs[:3]]  # type: ignore[union-attr]
        for server, n in zip((vmc, vrchat, vmt), sent, strict=True):
            server.wait_for_datagrams(n)
    skeleton = pipeline.skeleton
    assert skeleton is not None
    poses = collect.poses
    world = [skeleton.world_rotations(p.local_rotations) for p in poses]

    # VMC: one Root ... T run per frame; Hips at its world position, every bone's local rotation.
    frames, current = [], []
    for address, args in _messages(vmc):
        current.append((address, args))
        if address == "/VMC/Ext/T":
            frames.append(current)
            current = []
    assert len(frames) == len(poses)
    for msgs, pose in zip(frames, poses, strict=True):
        bones = {a[0]: np.array(a[1:], dtype=float) for m, a in msgs if m == "/VMC/Ext/Bone/Pos"}
        assert np.abs(bones["Hips"][:3] - pose.joint_positions[BONE["Hips"]]).max() < 1e-6
        q = np.array([bones[name][3:] for name in BONE_NAMES])
        assert _angle(q, pose.local_rotations).max() < 1e-4

    # VRChat: hip tracker at Hips, Unity Euler degrees applied z, then x, then y.
    hips = [a for m, a in _messages(vrchat) if m == "/tracking/trackers/1/position"]
    hip_rot = [a for m, a in _messages(vrchat) if m == "/tracking/trackers/1/rotation"]
    assert len(hips) == len(hip_rot) == len(poses)
    for p, euler, pose, w in zip(hips, hip_rot, poses, world, strict=True):
        assert np.abs(np.array(p) - pose.joint_positions[BONE["Hips"]]).max() < 1e-6
        x, y, z = euler
        q = Rotation.from_euler("zxy", [z, x, y], degrees=True).as_quat()
        assert _angle(q, w[BONE["Hips"]]) < 1e-4

    # VMT: device 1 is the right hand (index, enable, time offset, x, y, z, qx, qy, qz, qw).
    right = [a for m, a in _messages(vmt) if m == "/VMT/Room/Unity" and a[0] == 1]
    assert len(right) == len(poses)
    for args, pose, w in zip(right, poses, world, strict=True):
        assert args[1] == 6  # an Index-compatible right controller
        hand = BONE["RightHand"]
        assert np.abs(np.array(args[3:6]) - pose.joint_positions[hand]).max() < 1e-6
        assert _angle(np.array(args[6:10]), w[hand]) < 1e-4
