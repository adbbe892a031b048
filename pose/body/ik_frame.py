"""The six-point IK of :func:`fanfive.pose.body.ik.solve_batch` for ONE sample, numba-compiled.

A live frame for one performer is a batch of one, where numpy's fixed cost per call (a few
microseconds, hundreds of calls) and then the interpreter's own are nearly all of the time. This
is the same solve, step for step, as one :func:`numba.njit` kernel on float tuples
(3-vectors ``(x, y, z)`` metres, world frame; quaternions ``(x, y, z, w)``), with the same
results within rounding (tests/test_ik.py checks it against ``solve_batch`` on random and real
frames, with points missing and rotations unknown). Read ``solve_batch`` for the why of each
step; this module only says where it must differ in form.

The kernel is compiled for one signature (read-only float64 inputs of any layout) when this
module is first imported — through :func:`fanfive.pose.body.ik.load_frame_kernel`, at a
:class:`~fanfive.pose.body.ik.PoseSolver`'s first single-frame solve or when a live pipeline is
built — and numba's ``cache=True`` keeps the machine code in ``__pycache__``, so
later processes load it instead of compiling. A compiled kernel sees module globals as the
constants they were at compile time, and that cache notices changes to this file only: so
every rest-pose quantity and bone index of the skeleton comes in through the tables
:class:`FrameSolver` builds, and the kernel's only outside constants are the six point indices
of :mod:`fanfive.capture.points` (a fixed convention).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit, types
from numpy.typing import ArrayLike

from fanfive.capture.points import HEAD, LEFT_FOOT, LEFT_HAND, RIGHT_FOOT, RIGHT_HAND, WAIST

from .joint_hints import HIP_HINTS, MID_HINTS, MIN_CONFIDENCE, N_HINTS, SHOULDER_HINTS
from .limb_swivel import SOFT_UNIT
from .rig import CLAVICLE_HINT_SHARE, HIP_HINTS_WEIGHT, Rig
from .skeleton import BONE, N_BONES, PARENTS, POINT_BONES, SkeletonPose

if TYPE_CHECKING:
    from fanfive.capture.points import SixPoints


_EPS = 1e-9
_jit = njit(error_model="numpy")
"""The kernels' compilation: floats divide as IEEE (and numpy) do, to inf or NaN, never raising
ZeroDivisionError (numba's default, Python's)."""

# Rows of FrameSolver.vectors (3-vectors, metres or unit directions), in the order it stacks them.
_REST_HIPS = 0
_HIPS_TO_HEAD = 1
_HIPS_TO_MID_FEET = 2
_HIPS_TO_FEET = 3  # left, right
_SPINE_TO_NECK = 5
_POSTURE = 6  # per limb (left arm, right arm, left leg, right leg): the posture model's offset
_LIMB_DIRS = 10  # unit rest directions: four upper bones, then four lower
_LIMB_SIDES = 18  # rest swivels, same order
_END_AXIS = 26  # per limb
_REST_REACH = 30  # per arm
_RELAXED_HAND = 32  # per arm
_HIP_TO_FOOT = 34  # per leg
_SWIVEL = 36  # per limb: the swivel model's offset, then its limb_swivel.N_FEATURES weight rows
_SWIVEL_ROWS = 13
_POSITION = 88  # per limb: the posture model's three weight rows (over the reach)
_SHOULDER_LINE = 100  # the left shoulder joint from the right, rest pose
# Entries of FrameSolver.scalars.
_SPINE_LENGTH = 0
_NECK_LENGTH = 1
_SHARES = 2  # three cumulative spine bend shares
_CLAVICLE_SHARE = 5
_L1 = 6  # per limb
_L2 = 10  # per limb
_CLAVICLE_LENGTH = 14  # per arm
_CLAVICLE_BEND = 16  # per arm
_SOFT_UNIT = 18
_ARM_ROTATIONS = 19  # 1.0 when the hands' rotations say where the elbows point
# Entries of FrameSolver.bones (bone indices), then every bone's parent from _PARENTS on.
_SPINE = 0
_CHEST = 1
_UPPER_CHEST = 2
_NECK = 3
_HEAD = 4
_ARM = 5  # per arm: Shoulder, UpperArm, LowerArm, Hand
_LEG = 13  # per leg: UpperLeg, LowerLeg, Foot, Toes
_LIMB_UPPER = 21  # per limb
_LIMB_LOWER = 25
_LIMB_END = 29
_PARENTS = 33


@_jit
def _v(a, i):
    return (a[i, 0], a[i, 1], a[i, 2])


@_jit
def _q(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3])


@_jit
def _put(a, i, v):
    for k in range(len(v)):
        a[i, k] = v[k]


@_jit
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@_jit
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@_jit
def _scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


@_jit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@_jit
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@_jit
def _unit(v):
    return _scale(v, 1.0 / max(math.sqrt(_dot(v, v)), _EPS))


@_jit
def _direction(v):
    return _scale(v, 1.0 / math.sqrt(_dot(v, v)))


@_jit
def _helper_axis(v):
    """The world axis of ``v``'s smallest component (the first of equals), as numpy's argmin."""
    ax, ay, az = abs(v[0]), abs(v[1]), abs(v[2])
    if ax <= ay and ax <= az:
        return (1.0, 0.0, 0.0)
    if ay <= az:
        return (0.0, 1.0, 0.0)
    return (0.0, 0.0, 1.0)


@_jit
def _mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


@_jit
def _conj(q):
    return (-q[0], -q[1], -q[2], q[3])


@_jit
def _rot(q, v):
    qx, qy, qz, qw = q
    vx, vy, vz = v
    tx = 2.0 * (qy * vz - qz * vy)
    ty = 2.0 * (qz * vx - qx * vz)
    tz = 2.0 * (qx * vy - qy * vx)
    return (
        vx + qw * tx + qy * tz - qz * ty,
        vy + qw * ty + qz * tx - qx * tz,
        vz + qw * tz + qx * ty - qy * tx,
    )


@_jit
def _between(u, v):
    u = _direction(u)
    v = _direction(v)
    w = 1.0 + _dot(u, v)
    if w < 1e-9:
        c = _cross(u, _helper_axis(u))
        w = 0.0
    else:
        c = _cross(u, v)
    s = 1.0 / math.sqrt(_dot(c, c) + w * w)
    return (c[0] * s, c[1] * s, c[2] * s, w * s)


@_jit
def _to_rotvec(q):
    s = 1.0 / math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[3] < 0.0:
        s = -s
    x, y, z, w = q[0] * s, q[1] * s, q[2] * s, q[3] * s
    n = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 if n < 1e-9 else 2.0 * math.atan2(n, w) / n
    return (x * scale, y * scale, z * scale)


@_jit
def _from_rotvec(v, s):
    """The rotation of rotation vector ``s * v``."""
    x, y, z = v[0] * s, v[1] * s, v[2] * s
    angle = math.sqrt(x * x + y * y + z * z)
    half = 0.5 * angle
    scale = 0.5 - angle * angle / 48.0 if angle < 1e-6 else math.sin(half) / angle
    return (x * scale, y * scale, z * scale, math.cos(half))


@_jit
def _finite(v):
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@_jit
def _shoulders_turned(upper_chest, to_neck, line, hinted):
    """``fanfive.pose.body.ik._shoulders_turned`` for one sample; ``hinted`` the left shoulder's
    hint from the right's (NaN where either is not seen)."""
    if not _finite(hinted):
        return upper_chest
    axis = _unit(_rot(upper_chest, to_neck))
    have = _rot(upper_chest, line)
    have = _sub(have, _scale(axis, _dot(have, axis)))
    want = _sub(hinted, _scale(axis, _dot(hinted, axis)))
    if _dot(have, want) <= _EPS:
        return upper_chest
    return _mul(_between(have, want), upper_chest)


@_jit
def _yaw(forward):
    f = (forward[0], 0.0, forward[2])
    return _between((0.0, 0.0, 1.0), f if _dot(f, f) > 1e-12 else (0.0, 0.0, -1.0))


@_jit
def _two_bone(root, target, pole, l1, l2):
    """Mid joint, end joint and the unit swivel direction, as ``fanfive.pose.body.ik._two_bone``."""
    reach = _sub(target, root)
    d = math.sqrt(_dot(reach, reach))
    axis = _scale(reach, 1.0 / d) if d > _EPS else _unit(pole)
    side = _sub(pole, _scale(axis, _dot(pole, axis)))
    if _dot(side, side) <= 1e-12:
        side = _cross(axis, _helper_axis(axis))
    side = _unit(side)
    dc = min(max(d, abs(l1 - l2) + 1e-9), l1 + l2)
    cos_a = min(max((l1 * l1 + dc * dc - l2 * l2) / (2.0 * l1 * dc), -1.0), 1.0)
    product = (l1 + l2 - dc) * (dc + l1 - l2) * (dc - l1 + l2) * (l1 + l2 + dc)
    sin_a = min(math.sqrt(max(product, 0.0)) / (2.0 * l1 * dc), 1.0)
    c, s = l1 * cos_a, l1 * sin_a
    mid = (
        root[0] + c * axis[0] + s * side[0],
        root[1] + c * axis[1] + s * side[1],
        root[2] + c * axis[2] + s * side[2],
    )
    return mid, _add(root, _scale(axis, dc)), side


@_jit
def _aligning(rest_primary, rest_secondary, start, end, secondary):
    """``quaternion.aligning`` for a unit ``rest_primary`` and ``primary`` = ``end - start``.
    ``secondary``'s part along ``primary`` is not removed: it drops out of the turn's sine and
    cosine, as the turned ``rest_secondary`` is made perpendicular to ``primary``."""
    x = _direction(_sub(end, start))
    q = _between(rest_primary, x)
    h = _rot(q, rest_secondary)
    h = _sub(h, _scale(x, _dot(h, x)))
    half = 0.5 * math.atan2(_dot(_cross(h, secondary), x), _dot(h, secondary))
    s = math.sin(half)
    return _mul((s * x[0], s * x[1], s * x[2], math.cos(half)), q)


@_jit
def _heading(seen, known, pz, qn):
    """The facing evidence of ``fanfive.pose.body.ik._heading`` for one sample."""
    forward = (0.0, 0.0, 1.0)
    up = (0.0, 1.0, 0.0)
    h = (0.0, 0.0, 0.0)
    if known[HEAD]:
        h = _add(h, _rot(qn[HEAD], forward))
    if known[LEFT_FOOT]:
        h = _add(h, _scale(_rot(qn[LEFT_FOOT], forward), 0.5))
    if known[RIGHT_FOOT]:
        h = _add(h, _scale(_rot(qn[RIGHT_FOOT], forward), 0.5))
    if seen[LEFT_FOOT] and seen[RIGHT_FOOT]:
        h = _add(h, _scale(_cross(up, _sub(pz[LEFT_FOOT], pz[RIGHT_FOOT])), 0.5))
    hands = seen[LEFT_HAND] and seen[RIGHT_HAND]
    if hands:
        h = _add(h, _scale(_cross(up, _sub(pz[LEFT_HAND], pz[RIGHT_HAND])), 0.5))
    if hands and seen[WAIST]:
        mid_hands = _scale(_add(pz[LEFT_HAND], pz[RIGHT_HAND]), 0.5)
        h = _add(h, _sub(mid_hands, pz[WAIST]))
    if seen[HEAD] and seen[WAIST]:
        h = _add(h, _sub(pz[HEAD], pz[WAIST]))
    return h


@_jit
def _swivel(vectors, soft_unit, k, to_target, end_q, frame):
    """:mod:`fanfive.pose.body.limb_swivel`'s direction for limb ``k`` in its frame: the model as
    one affine map, offset + features @ weights (see FrameSolver)."""
    mirror = -1.0 if k % 2 == 0 else 1.0
    frame_inv = _conj(frame)
    end_local = _mul(frame_inv, end_q)
    t = _rot(frame_inv, to_target)
    f = _rot(end_local, _v(vectors, _END_AXIS + k))
    g = _rot(end_local, (0.0, 0.0, 1.0))
    t = (t[0] * mirror, t[1], t[2])
    f = (f[0] * mirror, f[1], f[2])
    g = (g[0] * mirror, g[1], g[2])
    a = _unit(t)
    p = _sub(f, _scale(a, _dot(f, a)))
    p = _scale(p, 1.0 / math.sqrt(_dot(p, p) + soft_unit * soft_unit))
    row = _SWIVEL + k * _SWIVEL_ROWS
    v = _v(vectors, row)
    row += 1
    for feature in (t, f, p, g):
        for i in range(3):
            v = _add(v, _scale(_v(vectors, row), feature[i]))
            row += 1
    return (v[0] * mirror, v[1], v[2])


@_jit
def _posture(vectors, k, to_target, frame):
    """Where limb ``k``'s middle joint points without its end's rotation, in its frame: the
    posture model as one affine map of the end's place (see FrameSolver)."""
    mirror = -1.0 if k % 2 == 0 else 1.0
    t = _rot(_conj(frame), to_target)
    v = _v(vectors, _POSTURE + k)
    v = _add(v, _scale(_v(vectors, _POSITION + 3 * k), t[0] * mirror))
    v = _add(v, _scale(_v(vectors, _POSITION + 3 * k + 1), t[1]))
    v = _add(v, _scale(_v(vectors, _POSITION + 3 * k + 2), t[2]))
    return (v[0] * mirror, v[1], v[2])


@_jit
def _point(positions, rotations, mounting, i):
    """Point ``i``: whether it is seen, its position (zero if not), whether its bone's rotation
    ``rotation * mounting`` is known (finite and not zero) and that rotation made unit (the
    identity if not)."""
    p = _v(positions, i)
    seen = math.isfinite(p[0]) and math.isfinite(p[1]) and math.isfinite(p[2])
    x, y, z, w = _mul(_q(rotations, i), _q(mounting, i))
    length = math.sqrt(x * x + y * y + z * z + w * w)
    known = math.isfinite(length) and length > 1e-6
    q = (x / length, y / length, z / length, w / length) if known else (0.0, 0.0, 0.0, 1.0)
    return seen, p if seen else (0.0, 0.0, 0.0), known, q


_IN = types.Array(types.float64, 2, "A", readonly=True)
_TABLE = types.Array(types.float64, 2, "C", readonly=True)


@_jit
def _solve_world(seen, pz, known, qn, hints, o, vectors, scalars, bones, world, joints_out):
    """Steps 1-3 for points that are their joints: every bone's WORLD rotation into ``world``
    (J, 4) and every joint into ``joints_out`` (J, 3); returns the hips."""
    n_bones = o.shape[0]
    zero = (0.0, 0.0, 0.0)
    forward = (0.0, 0.0, 1.0)
    back = (0.0, 0.0, -1.0)
    # A joint is NaN until placed (the solve places some, forward kinematics the others).
    joints_out[:] = math.nan

    # 1. Hips.
    if known[WAIST]:
        hips_q = qn[WAIST]
    else:
        facing = _heading(seen, known, pz, qn)
        line = _cross((0.0, 1.0, 0.0), _sub(_v(hints, HIP_HINTS[0]), _v(hints, HIP_HINTS[1])))
        if _finite(line):
            ahead = _unit((facing[0], 0.0, facing[2]))
            facing = _add(ahead, _scale(_unit((line[0], 0.0, line[2])), HIP_HINTS_WEIGHT))
        hips_q = _yaw(facing)
    if seen[WAIST]:
        hips = pz[WAIST]
    elif seen[HEAD]:
        hips = _sub(pz[HEAD], _rot(hips_q, _v(vectors, _HIPS_TO_HEAD)))
    elif seen[LEFT_FOOT] and seen[RIGHT_FOOT]:
        mid_feet = _scale(_add(pz[LEFT_FOOT], pz[RIGHT_FOOT]), 0.5)
        turn = _yaw(_rot(hips_q, forward))
        hips = _sub(mid_feet, _rot(turn, _v(vectors, _HIPS_TO_MID_FEET)))
    elif seen[LEFT_FOOT] or seen[RIGHT_FOOT]:
        foot = 0 if seen[LEFT_FOOT] else 1
        turn = _yaw(_rot(hips_q, forward))
        point = LEFT_FOOT if foot == 0 else RIGHT_FOOT
        hips = _sub(pz[point], _rot(turn, _v(vectors, _HIPS_TO_FEET + foot)))
    else:
        hips = _v(vectors, _REST_HIPS)
    _put(world, 0, hips_q)

    # 2. Spine.
    spine_bone, chest_bone = bones[_SPINE], bones[_CHEST]
    upper_chest_bone, neck_bone, head_bone = bones[_UPPER_CHEST], bones[_NECK], bones[_HEAD]
    spine_length, neck_length = scalars[_SPINE_LENGTH], scalars[_NECK_LENGTH]
    spine = _add(hips, _rot(hips_q, _v(o, spine_bone)))
    head = pz[HEAD] if seen[HEAD] else _add(hips, _rot(hips_q, _v(vectors, _HIPS_TO_HEAD)))
    target_local = _rot(_conj(hips_q), _sub(head, spine))
    neck_want = _two_bone(zero, target_local, back, spine_length, neck_length)[0]
    bend = _to_rotvec(_between(_v(vectors, _SPINE_TO_NECK), neck_want))
    c0 = _from_rotvec(bend, scalars[_SHARES])
    c1 = _from_rotvec(bend, scalars[_SHARES + 1])
    c2 = _from_rotvec(bend, scalars[_SHARES + 2])
    neck_have = _add(
        _add(_rot(c0, _v(o, chest_bone)), _rot(c1, _v(o, upper_chest_bone))),
        _rot(c2, _v(o, neck_bone)),
    )
    curled = math.sqrt(_dot(neck_have, neck_have))
    neck_want = _two_bone(zero, target_local, back, curled, neck_length)[0]
    turned = _mul(hips_q, _between(neck_have, neck_want))
    _put(world, spine_bone, _mul(turned, c0))
    _put(world, chest_bone, _mul(turned, c1))
    upper_chest = _shoulders_turned(
        _mul(turned, c2),
        _v(o, neck_bone),
        _v(vectors, _SHOULDER_LINE),
        _sub(_v(hints, SHOULDER_HINTS[0]), _v(hints, SHOULDER_HINTS[1])),
    )
    _put(world, upper_chest_bone, upper_chest)
    neck = _add(spine, _rot(hips_q, neck_want))  # the fix turns neck_have onto neck_want
    neck_q = _mul(_between(_rot(upper_chest, _v(o, head_bone)), _sub(head, neck)), upper_chest)
    _put(world, neck_bone, neck_q)
    _put(world, head_bone, qn[HEAD] if known[HEAD] else neck_q)
    chest_pos = _sub(neck, _rot(upper_chest, _v(o, neck_bone)))
    _put(joints_out, 0, hips)
    _put(joints_out, spine_bone, spine)
    _put(joints_out, upper_chest_bone, chest_pos)
    _put(joints_out, neck_bone, neck)

    # 3. Limbs: left arm, right arm, left leg, right leg; each limb's root and target first.
    uc_inv = _conj(upper_chest)
    leg_heading = _yaw(_rot(hips_q, forward))
    for k in range(4):
        l1, l2 = scalars[_L1 + k], scalars[_L2 + k]
        if k < 2:
            point = LEFT_HAND if k == 0 else RIGHT_HAND
            clavicle_bone = bones[_ARM + 4 * k]
            base = _add(chest_pos, _rot(upper_chest, _v(o, clavicle_bone)))
            rest_arm = _v(o, bones[_ARM + 4 * k + 1])
            if seen[point]:
                target = pz[point]
            else:
                relaxed = _add(rest_arm, _v(vectors, _RELAXED_HAND + k))
                target = _add(base, _rot(upper_chest, relaxed))
            to_hand = _rot(uc_inv, _sub(target, base))
            full = _to_rotvec(_between(_v(vectors, _REST_REACH + k), to_hand))
            theta = math.sqrt(_dot(full, full))
            dist = math.sqrt(_dot(to_hand, to_hand))
            clav = scalars[_CLAVICLE_LENGTH + k]
            need_cos = (dist * dist + clav * clav - (l1 + l2) * (l1 + l2)) / max(
                2.0 * clav * dist, _EPS
            )
            needed = theta + scalars[_CLAVICLE_BEND + k] - math.acos(min(max(need_cos, -1.0), 1.0))
            angle = min(max(scalars[_CLAVICLE_SHARE] * theta, needed), theta)
            clavicle_q = _mul(upper_chest, _from_rotvec(full, angle / max(theta, _EPS)))
            hint = _v(hints, SHOULDER_HINTS[k])
            if _finite(hint):
                turn = _between(_rot(clavicle_q, rest_arm), _sub(hint, base))
                clavicle_q = _mul(_from_rotvec(_to_rotvec(turn), CLAVICLE_HINT_SHARE), clavicle_q)
            _put(world, clavicle_bone, clavicle_q)
            _put(joints_out, clavicle_bone, base)
            root = _add(base, _rot(clavicle_q, rest_arm))
            frame = upper_chest
        else:
            point = LEFT_FOOT if k == 2 else RIGHT_FOOT
            root = _add(hips, _rot(hips_q, _v(o, bones[_LEG + 4 * (k - 2)])))
            if seen[point]:
                target = pz[point]
            else:
                target = _add(root, _rot(leg_heading, _v(vectors, _HIP_TO_FOOT + k - 2)))
            frame = hips_q
        end_known = known[point] and seen[point] and (k >= 2 or scalars[_ARM_ROTATIONS] > 0.0)
        if end_known:
            to_target = _sub(target, root)
            pole = _rot(
                frame, _swivel(vectors, scalars[_SOFT_UNIT], k, to_target, qn[point], frame)
            )
        else:
            # solve_batch's pole is this made unit and perpendicular to the reach, which
            # _two_bone does to any pole.
            pole = _rot(frame, _posture(vectors, k, _sub(target, root), frame))
        hint = _v(hints, MID_HINTS[k])
        if _finite(hint):
            pole = _sub(hint, root)
        mid, end, side = _two_bone(root, target, pole, l1, l2)
        lower_dir, lower_side = _v(vectors, _LIMB_DIRS + 4 + k), _v(vectors, _LIMB_SIDES + 4 + k)
        upper_q = _aligning(
            _v(vectors, _LIMB_DIRS + k), _v(vectors, _LIMB_SIDES + k), root, mid, side
        )
        lower_q = _aligning(lower_dir, lower_side, mid, end, side)
        upper, lower, end_bone = (
            bones[_LIMB_UPPER + k],
            bones[_LIMB_LOWER + k],
            bones[_LIMB_END + k],
        )
        _put(world, upper, upper_q)
        _put(world, lower, lower_q)
        _put(joints_out, upper, root)
        _put(joints_out, lower, mid)
        _put(joints_out, end_bone, end)
        if end_known:
            end_q = qn[point]
        elif k < 2:
            end_q = lower_q
        else:
            end_q = leg_heading
        _put(world, end_bone, end_q)
        if k >= 2:
            _put(world, bones[_LEG + 4 * (k - 2) + 3], end_q)

    # The joints not yet placed, by forward kinematics (a parent comes before its child).
    for j in range(1, n_bones):
        if math.isnan(joints_out[j, 0]):
            p = bones[_PARENTS + j]
            a = _q(world, p)
            _put(joints_out, j, _add(_v(joints_out, p), _rot(a, _v(o, j))))
    return hips


@_jit
def _moved(p, q, offsets, i):
    """Point ``i`` at ``p`` moved to its joint: by its marker offset turned with ``q``."""
    return _add(p, _rot(q, _v(offsets, i)))


@njit(
    types.boolean(
        _IN,
        _IN,
        _IN,
        _TABLE,
        _IN,
        _TABLE,
        _TABLE,
        types.Array(types.float64, 1, "C", readonly=True),
        types.Array(types.int64, 1, "C", readonly=True),
        types.Array(types.float64, 1, "C"),
        types.Array(types.float64, 2, "C"),
        types.Array(types.float64, 2, "C"),
    ),
    cache=True,
    error_model="numpy",
)
def _solve(
    positions,
    rotations,
    mounting,
    marker_offsets,
    hints,
    o,
    vectors,
    scalars,
    bones,
    root_out,
    local_out,
    joints_out,
):
    """One sample's pose into ``root_out`` (3), ``local_out`` (J, 4) and ``joints_out`` (J, 3);
    True when all of it is finite. ``positions`` (6, 3) metres, world frame, NaN where not
    seen; ``rotations`` (6, 4) and ``mounting`` (6, 4) quaternions (x, y, z, w), each point's
    bone rotation being ``rotation * mounting`` (unknown where not finite or zero);
    ``marker_offsets`` (6, 3) each joint from its marker in its bone's rest frame; ``hints``
    (8, 3) the joint hints where seen (NaN where not); ``o`` the skeleton's offsets (J, 3)
    and the other tables as :class:`FrameSolver` builds them. As ``solve_batch``, a point with
    an unknown rotation and an offset moves with its bone as a first solve places it, and the
    pose is solved again."""
    s0, s1, s2, s3, s4, s5 = (
        _point(positions, rotations, mounting, 0),
        _point(positions, rotations, mounting, 1),
        _point(positions, rotations, mounting, 2),
        _point(positions, rotations, mounting, 3),
        _point(positions, rotations, mounting, 4),
        _point(positions, rotations, mounting, 5),
    )
    seen = (s0[0], s1[0], s2[0], s3[0], s4[0], s5[0])
    known = (s0[2], s1[2], s2[2], s3[2], s4[2], s5[2])
    qn = (s0[3], s1[3], s2[3], s3[3], s4[3], s5[3])
    p = [s0[1], s1[1], s2[1], s3[1], s4[1], s5[1]]
    again = False
    for i in range(6):
        if seen[i]:
            if known[i]:
                p[i] = _moved(p[i], qn[i], marker_offsets, i)
            elif _dot(_v(marker_offsets, i), _v(marker_offsets, i)) > 0.0:
                again = True
    pz = (p[0], p[1], p[2], p[3], p[4], p[5])
    hips = _solve_world(
        seen, pz, known, qn, hints, o, vectors, scalars, bones, local_out, joints_out
    )
    if again:
        # The bone of each point, as solved: Head, Hands, Hips, Feet.
        point_bones = (
            bones[_HEAD],
            bones[_LIMB_END],
            bones[_LIMB_END + 1],
            0,
            bones[_LIMB_END + 2],
            bones[_LIMB_END + 3],
        )
        for i in range(6):
            if seen[i] and not known[i]:
                p[i] = _moved(p[i], _q(local_out, point_bones[i]), marker_offsets, i)
        pz = (p[0], p[1], p[2], p[3], p[4], p[5])
        hips = _solve_world(
            seen, pz, known, qn, hints, o, vectors, scalars, bones, local_out, joints_out
        )
    # 4. Out: each bone's local rotation (w >= 0; the root's is its world) as
    # skeleton.local_rotations gives them, without its normalising (products of unit
    # quaternions are unit within rounding), children first so that their parents' world
    # rotations are still there to read.
    n_bones = o.shape[0]
    for j in range(n_bones - 1, -1, -1):
        b = _q(local_out, j)
        if j > 0:
            b = _mul(_conj(_q(local_out, bones[_PARENTS + j])), b)
        if b[3] < 0.0:
            b = (-b[0], -b[1], -b[2], -b[3])
        _put(local_out, j, b)
    for i in range(3):
        root_out[i] = hips[i]
    finite = True
    for x in root_out:
        finite = finite and math.isfinite(x)
    for j in range(n_bones):
        for i in range(4):
            finite = finite and math.isfinite(local_out[j, i])
        for i in range(3):
            finite = finite and math.isfinite(joints_out[j, i])
    return finite


_NO_HINTS = np.full((N_HINTS, 3), np.nan)
_NO_HINTS.flags.writeable = False


def _table(blocks: list[ArrayLike], dtype: type = float) -> np.ndarray:
    """The blocks (scalars, rows or tables) stacked along their first axis into one read-only
    C-contiguous array of ``dtype``, as the kernel's signature takes it."""
    t = np.ascontiguousarray(np.concatenate([np.atleast_1d(np.asarray(b, dtype)) for b in blocks]))
    t.flags.writeable = False
    return t


class FrameSolver:
    """One :class:`fanfive.pose.body.rig.Rig`'s rest-pose quantities as the kernel's tables, and the
    single-sample solve. ``mounting`` (6, 4) as :class:`fanfive.pose.body.ik.PoseSolver` takes it;
    without it the identity (a product with it is exact)."""

    def __init__(
        self, rig: Rig, mounting: np.ndarray | None = None, marker_offsets: np.ndarray | None = None
    ) -> None:
        rest = rig.rest
        unit_dirs = rig.rest_limb_dirs / np.linalg.norm(rig.rest_limb_dirs, axis=-1, keepdims=True)
        # The swivel model as one affine map per limb, rest_swivel + (f - rest_f) @ W =
        # (rest_swivel - rest_f @ W) + f @ W: the offset, then W's rows (the first three over
        # the reach, which scales those features).
        weights = np.array(rig.swivel_weights, dtype=float)
        weights[:, :3] /= (rig.l1 + rig.l2)[:, None, None]
        offset = rig.rest_swivel - np.einsum(
            "lf,lfd->ld", rig.rest_swivel_features, rig.swivel_weights
        )
        swivel = np.concatenate((offset[:, None], weights), axis=1).reshape(-1, 3)
        position = (rig.position_weights / rig.reach[:, None, None]).reshape(-1, 3)
        self.offsets = _table([rig.offsets])
        self.vectors = _table(
            [
                rest[:1],
                rig.hips_to_head[None],
                rig.hips_to_mid_feet[None],
                rig.hips_to_feet,
                rig.spine_to_neck[None],
                rig.position_offset,
                unit_dirs,
                rig.rest_limb_sides,
                rig.end_axis,
                rig.rest_reach,
                rig.relaxed_hand,
                rest[rig.leg[:, 2]] - rest[rig.leg[:, 0]],
                swivel,
                position,
                rig.shoulder_line[None],
            ]
        )
        self.scalars = _table(
            [
                rig.spine_length,
                rig.neck_length,
                rig.spine_shares,
                rig.clavicle_share,
                rig.l1,
                rig.l2,
                rig.clavicle_length,
                rig.clavicle_bend,
                SOFT_UNIT,
                float(rig.arm_rotations),
            ]
        )
        spine_chain = [BONE[b] for b in ("Spine", "Chest", "UpperChest", "Neck", "Head")]
        self.bones = _table(
            [
                spine_chain,
                rig.arm.ravel(),
                rig.leg.ravel(),
                rig.limb_upper,
                rig.limb_lower,
                rig.limb_end,
                np.maximum(PARENTS, 0),
            ],
            np.int64,
        )
        identity = np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(POINT_BONES), 4))  # one per point
        self.mounting = _table([identity if mounting is None else mounting])
        self.marker_offsets = _table(
            [np.zeros((len(POINT_BONES), 3)) if marker_offsets is None else marker_offsets]
        )

    def solve(self, points: SixPoints, hints: np.ndarray | None = None) -> SkeletonPose:
        """The pose of one sample: what ``solve_batch`` gives for a batch of one, with its world
        rotations made local (:func:`fanfive.pose.body.skeleton.local_rotations`). ``hints``
        (8, 4): joint hints, x, y, z, confidence (:mod:`fanfive.pose.body.joint_hints`)."""
        root = np.empty(3)
        local = np.empty((N_BONES, 4))
        joints = np.empty((N_BONES, 3))
        if hints is None:
            usable = _NO_HINTS
        else:
            usable = np.where(hints[:, 3:] >= MIN_CONFIDENCE, hints[:, :3], np.nan)
        finite = _solve(
            points.positions,
            points.rotations,
            self.mounting,
            self.marker_offsets,
            usable,
            self.offsets,
            self.vectors,
            self.scalars,
            self.bones,
            root,
            local,
            joints,
        )
        if finite:
            return SkeletonPose._solved(points.t, root, local, joints)
        return SkeletonPose(points.t, root, local, joints)  # raises its InputError
