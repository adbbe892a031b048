"""A scripted performer: where the body and its six printed markers are at any time.

Frames and units: world frame (y up, left-handed, floor y = 0), metres, seconds, radians.
The performer's own "body" frame has the same axes as the world when unrotated, with the
performer FACING -z (toward the default camera at (0, 1.2, 0) looking +z): the performer's left
is body +x, up is +y, forward is -z. ``yaw`` turns the body about +y (Unity's sign: positive turns
+z toward +x); yaw = pi shows the back to the camera.

Each of the six points carries one square marker. Its pose is the marker's centre and a
rotation (quaternion x, y, z, w) mapping the marker's axes to world axes: x to the right and y
up as the marker is read face-on, z INTO the marker (the left-handed version of OpenCV's
x right, y up, z out, see :meth:`CameraModel.rotation_camera_to_world`). A marker on the chest
of an unrotated performer therefore has the identity rotation. The truth point of a marker is
its centre plus an optional offset given in the marker's own axes (zero by default).

Scripts (``SCRIPTS``), all repeating with their own period:

* ``show`` — idle sway, high-five with the right hand, then the left, arms crossed over the
  body, a full turn (back to the camera half-way), a side step and back;
* ``session`` — a live session's start: :data:`CALIBRATION_POSE_S` of A-pose (arms 45° down,
  palms to the camera), then the ``show``;
* ``idle`` — standing with a small natural sway;
* ``static`` — standing perfectly still (jitter tests: any output motion is noise);
* ``reach`` — the right hand sweeps across the chest and back on a straight line at a set
  constant speed (``hand_speed``, m/s; lag tests), no sway;
* ``turn`` — slow full turns on the spot.

Everything is vectorised over time: ``pose(t)`` takes any (T,) array of times.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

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

DEFAULT_HEIGHT_M = 1.65
HEAD_MARKER_PLACES: dict[str, tuple[float, float]] = {
    "forehead": (0.0, 0.0),
    "crown": (np.pi / 2, 0.0),
    "cap": (np.radians(70.0), 0.015),
}
"""Where the head marker is worn: the angle (radians) from the face up over the head at which
it sits on the head's sphere, facing out of it (its "up" toward the crown, or from the crown
toward the back of the head), and how far above the skin (metres): the middle of the forehead
(level with the head's centre), the top of the head, a cap's crown (1.5 cm of cap, 20 degrees
in front of the top)."""
DEFAULT_DISTANCE_M = 2.5
"""Distance of the performer's start position in front of the world origin (camera foot)."""

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "neck",
    "head",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "left_palm",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "right_palm",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_toe",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_toe",
    "chest_left",
    "chest_right",
    "belly_left",
    "belly_right",
)
_J = {name: i for i, name in enumerate(JOINT_NAMES)}

_STEP_PERIOD_S = 0.7
_STEP_MOVE_S = 0.35
_STEP_LIFT_M = 0.05
_INSTEP_SLOPE = np.radians(35.0)


def _quintic(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk blend 0..1 with zero velocity and acceleration at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass(frozen=True)
class Proportions:
    """Body lengths in metres, scaled from the standing height (anthropometric fractions)."""

    height: float

    def __post_init__(self) -> None:
        if not 0.5 <= self.height <= 2.5:
            raise InputError(f"performer height must be 0.5..2.5 m, got {self.height}")

    def __getattr__(self, name: str) -> float:
        try:
            return _FRACTIONS[name] * self.height
        except KeyError:
            raise AttributeError(name) from None


_FRACTIONS = {
    "pelvis_y": 0.53,
    "hip_x": 0.09,
    "hip_y": 0.50,
    "thigh": 0.245,
    "shin": 0.246,
    "ankle_y": 0.039,
    "toe": 0.10,
    "neck_y": 0.86,
    "head_up": 0.065,
    "head_r": 0.062,
    "shoulder_x": 0.13,
    "shoulder_y": 0.82,
    "upper_arm": 0.186,
    "forearm": 0.146,
    "palm": 0.04,
    "hand_r": 0.028,
    "torso_x": 0.06,
    "torso_r": 0.068,
    "upper_arm_r": 0.03,
    "forearm_r": 0.025,
    "thigh_r": 0.045,
    "shin_r": 0.035,
    "foot_r": 0.025,
    "neck_r": 0.03,
}


@dataclass(frozen=True)
class Capsule:
    """A body part drawn as a capsule between two joints (a sphere when ``a == b``)."""

    a: int
    b: int
    radius: float
    part: str


def body_capsules(p: Proportions) -> tuple[Capsule, ...]:
    """The body silhouette; ``part`` is ``skin``, ``shirt``, ``trousers`` or ``shoes``."""
    j = _J
    caps = [
        Capsule(j["belly_left"], j["chest_left"], p.torso_r, "shirt"),
        Capsule(j["belly_right"], j["chest_right"], p.torso_r, "shirt"),
        Capsule(j["neck"], j["head"], p.neck_r, "skin"),
        Capsule(j["head"], j["head"], p.head_r, "skin"),
    ]
    for side in ("left", "right"):
        caps += [
            Capsule(j[f"{side}_shoulder"], j[f"{side}_elbow"], p.upper_arm_r, "shirt"),
            Capsule(j[f"{side}_elbow"], j[f"{side}_wrist"], p.forearm_r, "skin"),
            Capsule(j[f"{side}_wrist"], j[f"{side}_palm"], p.hand_r, "skin"),
            Capsule(j[f"{side}_hip"], j[f"{side}_knee"], p.thigh_r, "trousers"),
            Capsule(j[f"{side}_knee"], j[f"{side}_ankle"], p.shin_r, "trousers"),
            Capsule(j[f"{side}_ankle"], j[f"{side}_toe"], p.foot_r, "shoes"),
        ]
    return tuple(caps)


_MARKER_HOST_JOINTS: tuple[tuple[tuple[str, str], ...], ...] = (
    (("head", "head"),),
    (("left_wrist", "left_palm"),),
    (("right_wrist", "right_palm"),),
    (("belly_left", "chest_left"), ("belly_right", "chest_right")),
    (("left_ankle", "left_toe"), ("left_knee", "left_ankle")),
    (("right_ankle", "right_toe"), ("right_knee", "right_ankle")),
)


def marker_hosts(capsules: tuple[Capsule, ...]) -> tuple[tuple[int, ...], ...]:
    """Per point, the capsules its marker lies on (indices into ``capsules``): a marker is
    drawn over them whatever their depth."""
    index = {(c.a, c.b): i for i, c in enumerate(capsules)}
    return tuple(tuple(index[_J[a], _J[b]] for a, b in hosts) for hosts in _MARKER_HOST_JOINTS)


@dataclass(frozen=True)
class BodyPose:
    """The performer at T times.

    Attributes:
        t: (T,) seconds.
        joints: (T, J, 3) world metres, in :data:`JOINT_NAMES` order (for drawing only).
        marker_centres: (T, 6, 3) world metres, the centre of each point's marker.
        marker_rotations: (T, 6, 4) quaternions (x, y, z, w), marker axes to world axes.
        points: (T, 6, 3) world metres, the truth points (marker centre plus offset).
    """

    t: np.ndarray
    joints: np.ndarray
    marker_centres: np.ndarray
    marker_rotations: np.ndarray
    points: np.ndarray


class _Keys:
    """Keyframed channel: (K,) times and (K, D) values, minimum-jerk blends between keys."""

    def __init__(self, keys: list[tuple[float, np.ndarray]]) -> None:
        self.times = np.array([k[0] for k in keys], dtype=float)
        self.values = np.array([np.atleast_1d(k[1]) for k in keys], dtype=float)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        i = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, len(self.times) - 2)
        t0, t1 = self.times[i], self.times[i + 1]
        s = _quintic((t - t0) / np.maximum(t1 - t0, 1e-9))[:, None]
        return self.values[i] + s * (self.values[i + 1] - self.values[i])


@dataclass(frozen=True)
class _Script:
    duration: float
    root: Callable[[np.ndarray], np.ndarray]  # (T,) -> (T, 3): x, z offsets, yaw
    hands: Callable[[np.ndarray], np.ndarray]  # (T,) -> (T, 2, 9): target, normal, fingers
    sway: float


def _hand_poses(p: Proportions) -> dict[str, np.ndarray]:
    """Named left-hand poses (body frame): palm target, palm normal, finger direction.

    The right hand uses the mirror image (x negated).
    """
    h = p.height

    def pose(target: tuple[float, float, float], normal: tuple, fingers: tuple) -> np.ndarray:
        return np.concatenate([np.array(target) * h, _unit(np.array(normal, float)), fingers])

    return {
        "rest": pose((0.17, 0.56, -0.11), (0.15, 0.1, -1.0), (0.0, 1.0, 0.1)),
        "high_five": pose((0.10, 0.95, -0.26), (0.0, 0.0, -1.0), (0.0, 1.0, 0.15)),
        "reach": pose((0.05, 0.80, -0.31), (0.0, 0.0, -1.0), (0.1, 1.0, 0.0)),
        "cross_front": pose((-0.12, 0.72, -0.20), (-0.3, 0.0, -1.0), (-0.3, 1.0, 0.0)),
        "cross_back": pose((-0.12, 0.66, -0.14), (-0.3, 0.0, -1.0), (-0.3, 1.0, 0.0)),
        "a_pose": pose((0.33, 0.58, -0.04), (0.0, 0.0, -1.0), (0.7, -0.7, 0.0)),
    }


def _mirror(pose: np.ndarray) -> np.ndarray:
    m = pose.copy()
    m[[0, 3, 6]] *= -1.0
    return m


def _hand_track(
    p: Proportions, left: list[tuple[float, str]], right: list[tuple[float, str]]
) -> Callable[[np.ndarray], np.ndarray]:
    poses = _hand_poses(p)
    lk = _Keys([(t, poses[name]) for t, name in left])
    rk = _Keys([(t, _mirror(poses[name])) for t, name in right])
    return lambda t: np.stack([lk(t), rk(t)], axis=1)


_SHOW_LEFT = [
    (0.0, "rest"), (2.0, "rest"), (2.5, "high_five"), (2.9, "high_five"), (3.4, "rest"),
    (3.8, "rest"), (4.3, "cross_back"), (4.9, "cross_back"), (5.4, "rest"), (10.0, "rest"),
]  # fmt: skip
_SHOW_RIGHT = [
    (0.0, "rest"), (0.6, "rest"), (1.1, "high_five"), (1.5, "high_five"), (2.0, "rest"),
    (3.8, "rest"), (4.3, "cross_front"), (4.9, "cross_front"), (5.4, "rest"), (10.0, "rest"),
]  # fmt: skip
_SHOW_ROOT = [
    (0.0, 0.0, 0.0), (5.4, 0.0, 0.0), (6.4, 0.0, np.pi), (6.8, 0.0, np.pi),
    (7.8, 0.0, 2 * np.pi), (8.6, -0.35, 2 * np.pi), (9.4, 0.0, 2 * np.pi),
    (10.0, 0.0, 2 * np.pi),
]  # fmt: skip
CALIBRATION_POSE_S = 2.0
"""Length of the A-pose that opens the ``session`` script (what fanfive's IK calibrates on)."""
_INTO_SHOW_S = 0.6


def _script_show(p: Proportions, hand_speed: float) -> _Script:
    del hand_speed
    return _Script(10.0, _root_keys(_SHOW_ROOT), _hand_track(p, _SHOW_LEFT, _SHOW_RIGHT), 1.0)


def _script_session(p: Proportions, hand_speed: float) -> _Script:
    """A live session: the A-pose calibration, then the show, as a performer would begin."""
    del hand_speed
    lead = CALIBRATION_POSE_S + _INTO_SHOW_S
    a_pose = [(0.0, "a_pose"), (CALIBRATION_POSE_S, "a_pose")]

    def shifted(keys: list[tuple[float, str]]) -> list[tuple[float, str]]:
        return a_pose + [(t + lead, name) for t, name in keys]

    root = [(0.0, 0.0, 0.0)] + [(t + lead, x, yaw) for t, x, yaw in _SHOW_ROOT]
    hands = _hand_track(p, shifted(_SHOW_LEFT), shifted(_SHOW_RIGHT))
    return _Script(10.0 + lead, _root_keys(root), hands, sway=1.0)


def _root_keys(rows: list[tuple[float, float, float]]) -> _Keys:
    """Root keyframes from (time s, sideways x offset m, yaw rad) rows."""
    return _Keys([(t, np.array([x, 0.0, yaw])) for t, x, yaw in rows])


def _still_root(t: np.ndarray) -> np.ndarray:
    return np.zeros((t.size, 3))


def _standing(p: Proportions, sway: float) -> _Script:
    rest = [(0.0, "rest"), (1.0, "rest")]
    return _Script(60.0, _still_root, _hand_track(p, rest, rest), sway=sway)


def _script_idle(p: Proportions, hand_speed: float) -> _Script:
    del hand_speed
    return _standing(p, sway=1.0)


def _script_static(p: Proportions, hand_speed: float) -> _Script:
    del hand_speed
    return _standing(p, sway=0.0)


def _script_turn(p: Proportions, hand_speed: float) -> _Script:
    del hand_speed
    rest = [(0.0, "rest"), (1.0, "rest")]
    root = _root_keys(
        [(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (3.5, 0.0, np.pi), (4.5, 0.0, np.pi),
         (7.5, 0.0, 2 * np.pi), (8.0, 0.0, 2 * np.pi)]
    )  # fmt: skip
    return _Script(8.0, root, _hand_track(p, rest, rest), sway=1.0)


_REACH_ACCEL_S = 0.1
_REACH_HOLD_S = 0.5


def _script_reach(p: Proportions, hand_speed: float) -> _Script:
    """Right palm from A to B and back on a straight line, constant ``hand_speed`` between
    linear velocity ramps of :data:`_REACH_ACCEL_S`, holding :data:`_REACH_HOLD_S` at each end."""
    if not 0.05 <= hand_speed <= 10.0:
        raise InputError(f"hand speed must be 0.05..10 m/s, got {hand_speed}")
    poses = _hand_poses(p)
    h = p.height
    a = np.array([-0.30, 0.80, -0.20]) * h
    b = np.array([0.05, 0.80, -0.20]) * h
    length = float(np.linalg.norm(b - a))
    move = length / hand_speed + _REACH_ACCEL_S
    period = 2 * (move + _REACH_HOLD_S)
    v, ta = hand_speed, _REACH_ACCEL_S

    def travelled(tau: np.ndarray) -> np.ndarray:
        tau = np.clip(tau, 0.0, move)
        s = np.where(tau < ta, 0.5 * v * tau**2 / ta, 0.5 * v * ta + v * (tau - ta))
        return np.where(tau > move - ta, length - 0.5 * v * (move - tau) ** 2 / ta, s)

    def hands(t: np.ndarray) -> np.ndarray:
        tc = np.mod(t, period)
        forth = travelled(tc - _REACH_HOLD_S)
        back = travelled(tc - 2 * _REACH_HOLD_S - move)
        frac = ((forth - back) / length)[:, None]
        right = np.tile(_mirror(poses["reach"]), (t.size, 1))
        right[:, :3] = a + frac * (b - a)
        left = np.tile(poses["rest"], (t.size, 1))
        return np.stack([left, right], axis=1)

    return _Script(period, _still_root, hands, sway=0.0)


SCRIPTS: dict[str, Callable[[Proportions, float], _Script]] = {
    "show": _script_show,
    "session": _script_session,
    "idle": _script_idle,
    "static": _script_static,
    "reach": _script_reach,
    "turn": _script_turn,
}


def _two_bone(
    root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Middle joint and reached end of a two-bone chain (T, 3), bending toward ``pole``."""
    d = target - root
    dist = np.linalg.norm(d, axis=-1, keepdims=True)
    dn = d / np.maximum(dist, 1e-9)
    dist = np.clip(dist, abs(l1 - l2) + 1e-6, (l1 + l2) * 0.9999)
    along = (l1 * l1 - l2 * l2 + dist * dist) / (2 * dist)
    up = np.sqrt(np.maximum(l1 * l1 - along * along, 0.0))
    side = _unit(pole - np.sum(pole * dn, axis=-1, keepdims=True) * dn)
    return root + dn * along + side * up, root + dn * dist


def _marker_rotation(normal: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(..., 3, 3) marker axes (x right, y up, z into the marker) for an outward ``normal``."""
    z = -_unit(normal)
    y = _unit(up - np.sum(up * z, axis=-1, keepdims=True) * z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


@dataclass
class _Layout:
    """What a pose is being built into: joints (T, J, 3) world; per point marker centres,
    outward normals and "up" directions (T, 6, 3), body frame until ``pose`` converts them."""

    joints: np.ndarray
    centres: np.ndarray
    normals: np.ndarray
    ups: np.ndarray


class _BodyFrame:
    """The performer's body frame at T times: ``root`` (T, 3) is floor x, z and yaw."""

    def __init__(self, root: np.ndarray) -> None:
        self.n = root.shape[0]
        self.cos, self.sin = np.cos(root[:, 2]), np.sin(root[:, 2])
        self.origin = np.stack([root[:, 0], np.zeros(self.n), root[:, 1]], axis=1)

    def _per_time(self, a: np.ndarray, v: np.ndarray) -> np.ndarray:
        return a.reshape((self.n,) + (1,) * (v.ndim - 2))

    def local(self, *xyz: float) -> np.ndarray:
        """One body-frame vector repeated for every time, (T, 3)."""
        return np.tile(np.array(xyz, dtype=float), (self.n, 1))

    def direction(self, v: np.ndarray) -> np.ndarray:
        """Body-frame directions (T, ..., 3) to world directions (yaw about +y)."""
        c, s = self._per_time(self.cos, v), self._per_time(self.sin, v)
        x, y, z = v[..., 0], v[..., 1], v[..., 2]
        return np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)

    def point(self, v: np.ndarray) -> np.ndarray:
        """Body-frame points (T, ..., 3) to world points."""
        return self.direction(v) + self.origin.reshape((self.n,) + (1,) * (v.ndim - 2) + (3,))


class Performer:
    """A scripted performer standing ``distance`` metres in front of the world origin.

    Args:
        script: a name in :data:`SCRIPTS`.
        height: standing height in metres; every body length scales with it.
        seed: seeds the idle sway (phases and frequencies), nothing else.
        distance: start position (0, 0, distance) on the floor.
        hand_speed: palm speed of the ``reach`` script, m/s.
        sidestep: if non-zero, a one-off side step of this many metres along world -x from
            t = 2 s to 3 s, held until 4.5 s and back by 5.5 s (a marker leaving the frame).
        offsets: (6, 3) truth-point offsets from each marker centre in the marker's axes,
            metres; zeros by default (the truth point is the marker centre).
        head_marker: where the head marker is worn, one of :data:`HEAD_MARKER_PLACES`.
    """

    def __init__(
        self,
        script: str = "show",
        height: float = DEFAULT_HEIGHT_M,
        seed: int = 0,
        distance: float = DEFAULT_DISTANCE_M,
        hand_speed: float = 1.0,
        sidestep: float = 0.0,
        offsets: np.ndarray | None = None,
        head_marker: str = "forehead",
    ) -> None:
        if script not in SCRIPTS:
            raise InputError(f"script '{script}' is unknown; choose one of {', '.join(SCRIPTS)}")
        if head_marker not in HEAD_MARKER_PLACES:
            names = ", ".join(HEAD_MARKER_PLACES)
            raise InputError(f"head marker '{head_marker}' is unknown; choose one of {names}")
        self.head_marker = head_marker
        self.script_name = script
        self.proportions = Proportions(float(height))
        self._script = SCRIPTS[script](self.proportions, float(hand_speed))
        self.distance = float(distance)
        self.sidestep = float(sidestep)
        self.offsets = np.zeros((N_POINTS, 3)) if offsets is None else np.asarray(offsets, float)
        if self.offsets.shape != (N_POINTS, 3):
            raise InputError(f"marker offsets must have shape (6, 3), got {self.offsets.shape}")
        rng = np.random.default_rng(seed)
        # Sway channels: root x, root z, yaw, head yaw, head pitch, then 6 hand coordinates.
        self._sway_amp = np.array([0.012, 0.008, 0.03, 0.06, 0.04] + [0.012] * 6)
        self._sway_freq = rng.uniform(0.15, 0.45, size=(self._sway_amp.size, 2))
        self._sway_phase = rng.uniform(0, 2 * np.pi, size=(self._sway_amp.size, 2))
        self.capsules = body_capsules(self.proportions)
        self.marker_hosts = marker_hosts(self.capsules)

    @property
    def duration(self) -> float:
        """Period of the script in seconds (it repeats)."""
        return self._script.duration

    def _sway(self, t: np.ndarray) -> np.ndarray:
        w = 2 * np.pi * self._sway_freq[None] * t[:, None, None] + self._sway_phase[None]
        return self._script.sway * self._sway_amp * np.sin(w).mean(axis=2)

    def _root(self, t: np.ndarray, sway: bool = True) -> np.ndarray:
        """(T, 3): world x, z of the pelvis on the floor, yaw; side step and (if ``sway``)
        sway included."""
        tc = np.mod(t, self.duration)
        r = self._script.root(tc)
        if sway:
            r = r + self._sway(t)[:, :3]
        r[:, 1] += self.distance
        if self.sidestep:
            out = _quintic(t - 2.0) - _quintic(t - 4.5)
            r[:, 0] -= self.sidestep * out
        return r

    def pose(self, t: np.ndarray | float) -> BodyPose:
        """Body joints and markers at times ``t`` (seconds, any shape, flattened to (T,))."""
        t = np.atleast_1d(np.asarray(t, dtype=float)).ravel()
        body = _BodyFrame(self._root(t))
        sway = self._sway(t)
        out = _Layout(np.zeros((t.size, len(JOINT_NAMES), 3)), *np.zeros((3, t.size, N_POINTS, 3)))
        self._trunk(body, sway, out)
        self._arms(t, body, sway, out)
        out.centres = body.point(out.centres)
        out.normals, out.ups = body.direction(out.normals), body.direction(out.ups)
        self._legs(t, body, out)
        joints, centres, normals, ups = out.joints, out.centres, out.normals, out.ups
        rot = _marker_rotation(normals, ups)
        quats = Rotation.from_matrix(rot.reshape(-1, 3, 3)).as_quat().reshape(t.size, N_POINTS, 4)
        points = centres + np.einsum("tpij,pj->tpi", rot, self.offsets)
        return BodyPose(t, joints, centres, quats, points)

    def _trunk(self, body: _BodyFrame, sway: np.ndarray, out: _Layout) -> None:
        """Pelvis, torso, neck and head joints (world); head and waist markers (body frame)."""
        p = self.proportions
        chest_y, belly_y = p.shoulder_y - 0.02 * p.height, p.pelvis_y - 0.02 * p.height
        for name, xyz in (
            ("pelvis", (0, p.pelvis_y, 0)),
            ("neck", (0, p.neck_y, 0)),
            ("chest_left", (p.torso_x, chest_y, 0)),
            ("chest_right", (-p.torso_x, chest_y, 0)),
            ("belly_left", (0.8 * p.torso_x, belly_y, 0)),
            ("belly_right", (-0.8 * p.torso_x, belly_y, 0)),
        ):
            out.joints[:, _J[name]] = body.point(body.local(*xyz))
        head_m = Rotation.from_euler("YX", sway[:, 3:5]).as_matrix()  # body frame
        head_up, head_fwd = head_m[:, :, 1], -head_m[:, :, 2]
        head_c = np.array([0.0, p.neck_y, 0.0]) + head_up * p.head_up
        out.joints[:, _J["head"]] = body.point(head_c)
        over, above = HEAD_MARKER_PLACES[self.head_marker]
        normal = np.cos(over) * head_fwd + np.sin(over) * head_up
        out.centres[:, HEAD] = head_c + normal * (p.head_r + 0.004 + above)
        out.normals[:, HEAD] = normal
        out.ups[:, HEAD] = np.cos(over) * head_up - np.sin(over) * head_fwd
        out.centres[:, WAIST] = body.local(0, p.pelvis_y + 0.02 * p.height, -(p.torso_r + 0.004))
        out.normals[:, WAIST], out.ups[:, WAIST] = body.local(0, 0, -1), body.local(0, 1, 0)

    def _arms(self, t: np.ndarray, body: _BodyFrame, sway: np.ndarray, out: _Layout) -> None:
        """Arm joints (world) reaching for the script's palm targets; hand markers on the
        palms (body frame), facing out of the palm, "up" along the fingers."""
        p = self.proportions
        hands = self._script.hands(np.mod(t, self.duration))
        hands[:, :, :3] += sway[:, 5:].reshape(t.size, 2, 3)
        for k, (side, sign, point) in enumerate(
            (("left", 1, LEFT_HAND), ("right", -1, RIGHT_HAND))
        ):
            target, normal, fingers = (
                hands[:, k, :3],
                _unit(hands[:, k, 3:6]),
                _unit(hands[:, k, 6:]),
            )
            shoulder = body.local(sign * p.shoulder_x, p.shoulder_y, 0)
            pole = body.local(sign * 0.6, -1.0, 0.5)
            wrist_target = target - fingers * p.palm
            elbow, wrist = _two_bone(shoulder, wrist_target, p.upper_arm, p.forearm, pole)
            palm = wrist + fingers * p.palm
            for name, v in (
                ("shoulder", shoulder),
                ("elbow", elbow),
                ("wrist", wrist),
                ("palm", palm),
            ):
                out.joints[:, _J[f"{side}_{name}"]] = body.point(v)
            out.centres[:, point] = palm + normal * (p.hand_r * 0.6)
            out.normals[:, point], out.ups[:, point] = normal, fingers

    def _legs(self, t: np.ndarray, body: _BodyFrame, out: _Layout) -> None:
        """Stepping legs (world) and the foot markers on the insteps (world)."""
        p = self.proportions
        up = np.array([0.0, 1.0, 0.0])
        for k, (side, sign, point) in enumerate(
            (("left", 1, LEFT_FOOT), ("right", -1, RIGHT_FOOT))
        ):
            floor, yaw, lift = self._foot(t, sign * p.hip_x, k * _STEP_PERIOD_S / 2)
            fwd = np.stack([-np.sin(yaw), np.zeros(t.size), -np.cos(yaw)], axis=1)
            hip = body.point(body.local(sign * p.hip_x, p.hip_y, 0))
            ankle_target = floor + up * (p.ankle_y + lift[:, None])
            knee, ankle = _two_bone(hip, ankle_target, p.thigh, p.shin, fwd)
            out.joints[:, _J[f"{side}_hip"]] = hip
            out.joints[:, _J[f"{side}_knee"]] = knee
            out.joints[:, _J[f"{side}_ankle"]] = ankle
            out.joints[:, _J[f"{side}_toe"]] = ankle + fwd * p.toe - up * (0.4 * p.ankle_y)
            normal = up * np.cos(_INSTEP_SLOPE) + fwd * np.sin(_INSTEP_SLOPE)
            out.centres[:, point] = ankle + fwd * (0.4 * p.toe) + normal * (p.foot_r + 0.004)
            out.normals[:, point], out.ups[:, point] = normal, up

    def _foot(self, t: np.ndarray, x: float, phase: float) -> tuple[np.ndarray, ...]:
        """Stepping foot on the floor under a hip at body x: it holds still, then moves to
        where the body will be at the next step in :data:`_STEP_MOVE_S` (minimum jerk).

        Returns floor position (T, 3), foot yaw (T,), lift (T,).
        """
        k = np.floor((t - phase) / _STEP_PERIOD_S)
        t0 = k * _STEP_PERIOD_S + phase
        t1 = t0 + _STEP_PERIOD_S
        u = np.clip((t - t0) / _STEP_MOVE_S, 0.0, 1.0)
        a, b = self._root(t0, sway=False), self._root(t1, sway=False)

        def place(r: np.ndarray) -> np.ndarray:
            return np.stack(
                [r[:, 0] + np.cos(r[:, 2]) * x, np.zeros(len(r)), r[:, 1] - np.sin(r[:, 2]) * x], 1
            )

        pa, pb = place(a), place(b)
        sblend = _quintic(u)[:, None]
        pos = pa + sblend * (pb - pa)
        yaw = a[:, 2] + sblend[:, 0] * (b[:, 2] - a[:, 2])
        travel = np.linalg.norm(pb - pa, axis=1) + 0.1 * np.abs(b[:, 2] - a[:, 2])
        lift = _STEP_LIFT_M * np.sin(np.pi * u) * np.minimum(1.0, travel / 0.05)
        return pos, yaw, lift

    def truth(self, t: np.ndarray | float) -> PointsTrack:
        """The six truth points at times ``t``: confidence 1 everywhere (truth always exists,
        seen or not)."""
        pose = self.pose(t)
        return PointsTrack(
            pose.t, pose.points, pose.marker_rotations, np.ones(pose.points.shape[:2])
        )
