"""The six-point filter of :class:`fanfive.pose.filter.point_filter.PointFilter` for ONE performer's
sample, as numba-compiled code.

A live frame is six points, where numpy's fixed cost per call (a microsecond or more, about a
hundred calls per frame) and then the interpreter's cost per step were nearly all of the time.
This is the same filter, step for step, as one numba kernel per frame over scalar floats
(3-vectors and quaternions ``(x, y, z, w)`` as tuples), with the same results within rounding
(tests/test_filters.py checks it against the numpy composition of
:class:`~fanfive.pose.filter.one_euro.OneEuroFilter`,
:class:`~fanfive.pose.filter.one_euro.RotationOneEuroFilter` and
:class:`~fanfive.pose.filter.dropout.DropoutBridge` on tracks with dropouts, swaps and flips). Read
those for the why of each step; this module only says where it must differ in form.

Form: all temporal state of the ``n`` points is ONE float64 array (n, ``_STATE_SIZE``) owned by
:class:`FrameFilter`, its columns named by the ``_VALUE`` ... ``_BLEND_TIME`` offsets below (a
3-vector takes three columns, a quaternion four); NaN where the numpy filters hold NaN or
``None`` (not yet known), flags as 0.0 / 1.0. The settings are one record of named fields
(:data:`KERNEL_SETTINGS`) built once, read by the kernel as floats at those fields' offsets. Few
array arguments keep numba's cost per call low.

Compilation: importing this module compiles the kernels (about 2 s, once after installing)
unless numba's on-disk cache (``cache=True``, files in this package's ``__pycache__``) already
holds them; then it loads them (about 0.2 s). The kernel has one explicit signature (float64
C-contiguous arrays), so that happens at import, never on a live frame.

Units: metres, seconds, radians; positions in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
from numba import njit, types

from .settings import FilterSettings

_RATE_HZ = 60.0
"""The One Euro filters' nominal rate (their default), for a timestamp not after the last."""

KERNEL_SETTINGS = np.dtype(
    [(f.name, np.float64) for f in fields(FilterSettings) if f.name != "camera_position"]
    + [
        ("reference_distance_m", np.float64),
        ("tuning_noise_m", np.float64),
        ("camera_position", np.float64, (3,)),
    ]
)
"""The kernel's settings, by name: every :class:`FilterSettings` number, the noise model's
reference distance and tuning noise, the camera position (world frame). :class:`FrameFilter`
fills a record of this type by name; the kernel reads its float64 view at the offsets below."""


_FIELDS = dict(KERNEL_SETTINGS.fields or {})


def _slot(name: str) -> int:
    """Where ``name`` of :data:`KERNEL_SETTINGS` sits in the record's float64 view."""
    return int(_FIELDS[name][1]) // 8


_MIN_CUTOFF = _slot("min_cutoff")
_BETA = _slot("beta")
_D_CUTOFF = _slot("d_cutoff")
_RAY_WEIGHT = _slot("ray_weight")
_NOISE_M = _slot("noise_m")
_NOISE_EXPONENT = _slot("noise_exponent")
_LATERAL_FRACTION = _slot("lateral_fraction")
_SPEED_DEADBAND = _slot("speed_deadband")
_ROTATION_MIN_CUTOFF = _slot("rotation_min_cutoff")
_ROTATION_BETA = _slot("rotation_beta")
_ROTATION_D_CUTOFF = _slot("rotation_d_cutoff")
_MAX_SPEED = _slot("max_speed")
_GATE_SIGMAS = _slot("gate_sigmas")
_MAX_TURN_RATE = _slot("max_turn_rate")
_TURN_SLACK = _slot("turn_slack")
_PREDICT_S = _slot("predict_s")
_PREDICT_MAX_M = _slot("predict_max_m")
_HOLD_S = _slot("hold_s")
_BLEND_SPEED = _slot("blend_speed")
_VELOCITY_CUTOFF = _slot("velocity_cutoff")
_REFERENCE_DISTANCE_M = _slot("reference_distance_m")
_TUNING_NOISE_M = _slot("tuning_noise_m")
_CAMERA = _slot("camera_position")  # three: x, y, z

# state columns of one point
_VALUE = 0  # One Euro on positions: filtered value (3), its speed (3), time of the last sample
_SPEED = 3
_T_VALUE = 6
_ROTATION_VALUE = 7  # One Euro on rotations: filtered value (4), angular speed (3), time
_OMEGA = 11
_T_ROTATION = 14
_ROTATION_SEEN = 15  # gates: the last accepted measured rotation (4), samples since a start
_SINCE_START = 19
_POSITION = 20  # dropout bridge: last reported position (3) and rotation (4), velocity (3),
_ROTATION = 23  # last accepted reported position (3), its time and confidence, whether the
_VELOCITY = 27  # last report was a prediction, the return's position (3) and rotation vector
_ANCHOR = 30  # (3) offsets, when they start to fade and over how long
_T_SEEN = 33
_CONFIDENCE_SEEN = 34
_MISSING = 35
_OFFSET = 36
_ROTATION_OFFSET = 39
_T_RETURN = 42
_BLEND_TIME = 43
_STATE_SIZE = 44


@njit(cache=True)
def _alpha(dt: float, cutoff: float) -> float:
    r = 2.0 * math.pi * cutoff * dt
    return r / (r + 1.0)


@njit(cache=True)
def _fade(u: float) -> float:
    u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
    return 1.0 - u * u * (3.0 - 2.0 * u)


@njit(cache=True)
def _multiply(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


@njit(cache=True)
def _turn(
    a: tuple[float, float, float, float], b: tuple[float, float, float, float]
) -> tuple[float, float, float]:
    """Rotation vector of ``a * conjugate(b)`` (the short way)."""
    x, y, z, w = _multiply(a, (-b[0], -b[1], -b[2], b[3]))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if w < 0.0:
        n = -n
    x, y, z, w = x / n, y / n, z / n, w / n
    s = math.sqrt(x * x + y * y + z * z)
    scale = 2.0 if s < 1e-9 else 2.0 * math.atan2(s, w) / s
    return (x * scale, y * scale, z * scale)


@njit(cache=True)
def _from_rotvec(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    angle = math.sqrt(x * x + y * y + z * z)
    half = 0.5 * angle
    scale = 0.5 - angle * angle / 48.0 if angle < 1e-6 else math.sin(half) / angle
    return (x * scale, y * scale, z * scale, math.cos(half))


@njit(cache=True)
def _same_side(
    q: tuple[float, float, float, float], ref: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """``q`` or ``-q``, whichever is on ``ref``'s side (q·ref >= 0)."""
    if q[0] * ref[0] + q[1] * ref[1] + q[2] * ref[2] + q[3] * ref[3] < 0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


@njit(cache=True)
def _noise(s: np.ndarray, x: float, y: float, z: float) -> float:
    """Along-ray noise sigma (metres) at the world point (x, y, z)."""
    dx, dy, dz = x - s[_CAMERA], y - s[_CAMERA + 1], z - s[_CAMERA + 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    return s[_NOISE_M] * (d / s[_REFERENCE_DISTANCE_M]) ** s[_NOISE_EXPONENT]


@njit(cache=True)
def _position(
    p: np.ndarray, s: np.ndarray, x: float, y: float, z: float, t: float
) -> tuple[float, float, float]:
    """One Euro step of the point of state row ``p`` toward (x, y, z) at ``t``; the value."""
    if math.isnan(p[_VALUE]):
        p[_VALUE], p[_VALUE + 1], p[_VALUE + 2] = x, y, z
        p[_SPEED], p[_SPEED + 1], p[_SPEED + 2] = 0.0, 0.0, 0.0
        p[_T_VALUE] = t
        return (x, y, z)
    elapsed = t - p[_T_VALUE]
    dt = elapsed if elapsed > 0 else 1.0 / _RATE_HZ
    a_d = _alpha(dt, s[_D_CUTOFF])
    vx, vy, vz = p[_VALUE], p[_VALUE + 1], p[_VALUE + 2]
    sx = p[_SPEED] + a_d * ((x - vx) / dt - p[_SPEED])
    sy = p[_SPEED + 1] + a_d * ((y - vy) / dt - p[_SPEED + 1])
    sz = p[_SPEED + 2] + a_d * ((z - vz) / dt - p[_SPEED + 2])
    rx, ry, rz = vx - s[_CAMERA], vy - s[_CAMERA + 1], vz - s[_CAMERA + 2]
    length = math.sqrt(rx * rx + ry * ry + rz * rz)
    # the ray's unit direction, and the noise at its length (as _noise at the value)
    rx, ry, rz = rx / length, ry / length, rz / length
    noise = s[_NOISE_M] * (length / s[_REFERENCE_DISTANCE_M]) ** s[_NOISE_EXPONENT]
    along = sx * rx + sy * ry + sz * rz
    weight = s[_RAY_WEIGHT]
    squared = (sx * sx + sy * sy + sz * sz) - (1.0 - weight * weight) * along * along
    gain = s[_TUNING_NOISE_M] / noise
    norm = math.sqrt(max(squared, 0.0)) * gain - s[_SPEED_DEADBAND]
    a = _alpha(dt, s[_MIN_CUTOFF] + s[_BETA] * (norm if norm > 0 else 0.0))
    # warm-up: the running mean of the samples since the start while it weighs more
    a = max(a, 1.0 / p[_SINCE_START])
    # across the ray: the same One Euro on the speed across, against the noise across
    cx, cy, cz = sx - along * rx, sy - along * ry, sz - along * rz
    norm = math.sqrt(cx * cx + cy * cy + cz * cz) * gain / s[_LATERAL_FRACTION]
    norm -= s[_SPEED_DEADBAND]
    a_across = max(_alpha(dt, s[_MIN_CUTOFF] + s[_BETA] * (norm if norm > 0 else 0.0)), a)
    dx, dy, dz = x - vx, y - vy, z - vz
    step = dx * rx + dy * ry + dz * rz
    ox = vx + a * step * rx + a_across * (dx - step * rx)
    oy = vy + a * step * ry + a_across * (dy - step * ry)
    oz = vz + a * step * rz + a_across * (dz - step * rz)
    p[_VALUE], p[_VALUE + 1], p[_VALUE + 2] = ox, oy, oz
    p[_SPEED], p[_SPEED + 1], p[_SPEED + 2] = sx, sy, sz
    p[_T_VALUE] = t
    return (ox, oy, oz)


@njit(cache=True)
def _rotation(
    p: np.ndarray, s: np.ndarray, q: tuple[float, float, float, float], t: float
) -> tuple[float, float, float, float]:
    """One Euro step of the point of state row ``p`` toward rotation ``q`` at ``t``; the value."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    q = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
    r = _ROTATION_VALUE
    if math.isnan(p[r]):
        p[r], p[r + 1], p[r + 2], p[r + 3] = q
        p[_OMEGA], p[_OMEGA + 1], p[_OMEGA + 2] = 0.0, 0.0, 0.0
        p[_T_ROTATION] = t
        return q
    prev = (p[r], p[r + 1], p[r + 2], p[r + 3])
    elapsed = t - p[_T_ROTATION]
    dt = elapsed if elapsed > 0 else 1.0 / _RATE_HZ
    dx, dy, dz = _turn(q, prev)
    a_d = _alpha(dt, s[_ROTATION_D_CUTOFF])
    wx = p[_OMEGA] + a_d * (dx / dt - p[_OMEGA])
    wy = p[_OMEGA + 1] + a_d * (dy / dt - p[_OMEGA + 1])
    wz = p[_OMEGA + 2] + a_d * (dz / dt - p[_OMEGA + 2])
    speed = math.sqrt(wx * wx + wy * wy + wz * wz)
    a = _alpha(dt, s[_ROTATION_MIN_CUTOFF] + s[_ROTATION_BETA] * speed)
    out = _same_side(_multiply(_from_rotvec(a * dx, a * dy, a * dz), prev), prev)
    p[r], p[r + 1], p[r + 2], p[r + 3] = out
    p[_OMEGA], p[_OMEGA + 1], p[_OMEGA + 2] = wx, wy, wz
    p[_T_ROTATION] = t
    return out


_STATE = types.Array(types.float64, 2, "C")
_ROW = types.Array(types.float64, 1, "C")


# The signature makes numba compile (or load from its cache) when this module is imported, not
# on the first live frame.
@njit(
    types.void(
        _STATE, _ROW, types.float64, types.float64, _STATE, _STATE, _ROW, _STATE, _STATE, _ROW
    ),
    cache=True,
)
def _update(
    state: np.ndarray,
    s: np.ndarray,
    t_prev: float,
    t: float,
    z: np.ndarray,
    q: np.ndarray,
    confidence: np.ndarray,
    positions_out: np.ndarray,
    rotations_out: np.ndarray,
    confidence_out: np.ndarray,
) -> None:
    """Filter one sample (``z`` (N, 3), ``q`` (N, 4), ``confidence`` (N,), NaN where unknown)
    at ``t`` seconds (``t_prev``: the last sample's, NaN for none) into the three outputs."""
    nan = math.nan
    lost_after_s = s[_PREDICT_S] + s[_HOLD_S]
    for i in range(z.shape[0]):
        p = state[i]
        zx, zy, zz = z[i, 0], z[i, 1], z[i, 2]
        qi = (q[i, 0], q[i, 1], q[i, 2], q[i, 3])
        ci = confidence[i]
        seen = ci > 0 and math.isfinite(zx + zy + zz)
        known = not math.isnan(p[_T_SEEN])
        elapsed = max(t - p[_T_SEEN], 0.0) if known else 0.0
        tracked = not math.isnan(p[_POSITION])
        # where the point is expected: constant velocity for at most predict_s / predict_max_m
        has_expected = not math.isnan(p[_ANCHOR])
        ex, ey, ez = nan, nan, nan
        if has_expected:
            run = min(elapsed, s[_PREDICT_S])
            sx, sy, sz = p[_VELOCITY] * run, p[_VELOCITY + 1] * run, p[_VELOCITY + 2] * run
            limit = min(1.0, s[_PREDICT_MAX_M] / max(math.sqrt(sx * sx + sy * sy + sz * sz), 1e-12))
            ex = p[_ANCHOR] + sx * limit
            ey = p[_ANCHOR + 1] + sy * limit
            ez = p[_ANCHOR + 2] + sz * limit
        fade = _fade((t - p[_T_RETURN]) / p[_BLEND_TIME])
        qi_ok = math.isfinite(qi[0] + qi[1] + qi[2] + qi[3])
        accepted = seen
        if seen and has_expected:
            mx = zx - (ex - p[_OFFSET] * fade)
            my = zy - (ey - p[_OFFSET + 1] * fade)
            mz = zz - (ez - p[_OFFSET + 2] * fade)
            if tracked:
                slack = _noise(s, p[_POSITION], p[_POSITION + 1], p[_POSITION + 2])
            else:
                slack = _noise(s, zx, zy, zz)
            allowed = s[_MAX_SPEED] * elapsed + s[_GATE_SIGMAS] * slack
            jump = math.sqrt(mx * mx + my * my + mz * mz)
            if not math.isnan(p[_VALUE]):
                hx, hy, hz = zx - p[_VALUE], zy - p[_VALUE + 1], zz - p[_VALUE + 2]
                jump = min(jump, math.sqrt(hx * hx + hy * hy + hz * hz))
            accepted = not jump > allowed
        g = _ROTATION_SEEN
        if accepted and qi_ok and not math.isnan(p[g]):
            r = (p[g], p[g + 1], p[g + 2], p[g + 3])
            dot = abs(qi[0] * r[0] + qi[1] * r[1] + qi[2] * r[2] + qi[3] * r[3])
            size = math.sqrt(qi[0] * qi[0] + qi[1] * qi[1] + qi[2] * qi[2] + qi[3] * qi[3])
            size *= math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
            angle = 2.0 * math.acos(min(max(dot / size, 0.0), 1.0))
            allowed = s[_MAX_TURN_RATE] * elapsed + s[_TURN_SLACK]
            accepted = not angle > allowed
        overruled = seen and not accepted and tracked and p[_SINCE_START] < 2
        accepted = accepted or overruled
        if accepted and qi_ok:
            p[g], p[g + 1], p[g + 2], p[g + 3] = qi
        fresh = (accepted and not tracked) or overruled
        if accepted and p[_MISSING] > 0 and not math.isnan(p[_VALUE]):
            dx, dy, dz = zx - p[_VALUE], zy - p[_VALUE + 1], zz - p[_VALUE + 2]
            far = math.sqrt(dx * dx + dy * dy + dz * dz)
            fresh = fresh or far > s[_GATE_SIGMAS] * _noise(s, zx, zy, zz)
        if fresh:
            p[_VALUE : _VALUE + 3] = nan
            p[_T_VALUE] = nan
            p[_ROTATION_VALUE : _ROTATION_VALUE + 4] = nan
            p[_T_ROTATION] = nan
        p[_SINCE_START] = 1.0 if fresh else p[_SINCE_START] + (1.0 if accepted else 0.0)

        fx, fy, fz = nan, nan, nan
        fr = (nan, nan, nan, nan)
        if accepted:
            fx, fy, fz = _position(p, s, zx, zy, zz, t)
            if qi_ok:
                fr = _rotation(p, s, qi, t)
        rotated = accepted and qi_ok

        # dropout bridge
        o, w = _OFFSET, _ROTATION_OFFSET
        if accepted and p[_MISSING] > 0:
            p[o], p[o + 1], p[o + 2] = ex - fx, ey - fy, ez - fz
            if rotated and not math.isnan(p[_ROTATION]):
                u = _ROTATION
                last = (p[u], p[u + 1], p[u + 2], p[u + 3])
                p[w], p[w + 1], p[w + 2] = _turn(last, fr)
            else:
                p[w], p[w + 1], p[w + 2] = 0.0, 0.0, 0.0
            p[_T_RETURN] = p[_T_SEEN]
            miss = math.sqrt(p[o] * p[o] + p[o + 1] * p[o + 1] + p[o + 2] * p[o + 2])
            p[_BLEND_TIME] = max(miss / s[_BLEND_SPEED], 1e-9)
        if accepted and not tracked:
            p[_T_RETURN] = -math.inf
        reported = True
        if accepted:
            fade = _fade((t - p[_T_RETURN]) / p[_BLEND_TIME])
            px, py, pz = fx + p[o] * fade, fy + p[o + 1] * fade, fz + p[o + 2] * fade
            rot = fr
            if fade > 0 and rotated:
                turn = _from_rotvec(p[w] * fade, p[w + 1] * fade, p[w + 2] * fade)
                rot = _same_side(_multiply(turn, fr), fr)
            conf = ci
        elif tracked and known and elapsed < lost_after_s:
            px, py, pz = ex, ey, ez
            u = _ROTATION
            rot = (p[u], p[u + 1], p[u + 2], p[u + 3])
            conf = p[_CONFIDENCE_SEEN] * (1.0 - min(elapsed / lost_after_s, 1.0))
        else:
            px, py, pz = nan, nan, nan
            rot = (nan, nan, nan, nan)
            conf = 0.0
            reported = False
        v = _VELOCITY
        if t - t_prev > 0 and accepted and tracked:
            dt = t - t_prev
            a = _alpha(dt, s[_VELOCITY_CUTOFF])
            p[v] += a * ((px - p[_POSITION]) / dt - p[v])
            p[v + 1] += a * ((py - p[_POSITION + 1]) / dt - p[v + 1])
            p[v + 2] += a * ((pz - p[_POSITION + 2]) / dt - p[v + 2])
        if not reported:
            p[v], p[v + 1], p[v + 2] = 0.0, 0.0, 0.0
        if accepted:
            p[_ANCHOR], p[_ANCHOR + 1], p[_ANCHOR + 2] = px, py, pz
            p[_T_SEEN] = t
            p[_CONFIDENCE_SEEN] = conf
        p[_MISSING] = 1.0 if reported and not accepted else 0.0
        p[_POSITION], p[_POSITION + 1], p[_POSITION + 2] = px, py, pz
        u = _ROTATION
        p[u], p[u + 1], p[u + 2], p[u + 3] = rot
        positions_out[i, 0], positions_out[i, 1], positions_out[i, 2] = px, py, pz
        rotations_out[i, 0], rotations_out[i, 1] = rot[0], rot[1]
        rotations_out[i, 2], rotations_out[i, 3] = rot[2], rot[3]
        confidence_out[i] = conf


class FrameFilter:
    """Filter state of ``n`` points in one float64 array; :meth:`update` takes one sample."""

    def __init__(
        self,
        settings: FilterSettings,
        n_points: int,
        reference_distance_m: float,
        tuning_noise_m: float,
    ) -> None:
        self.n = n_points
        values = {f.name: getattr(settings, f.name) for f in fields(settings)}
        values.update(reference_distance_m=reference_distance_m, tuning_noise_m=tuning_noise_m)
        record = np.zeros((), KERNEL_SETTINGS)
        for name in _FIELDS:
            record[name] = values[name]
        self.settings = record.reshape(1).view(np.float64)
        """The settings as the kernel reads them (a :data:`KERNEL_SETTINGS` record's float64
        view)."""
        self.reset()

    def reset(self) -> None:
        """Forget all temporal state."""
        state = np.full((self.n, _STATE_SIZE), np.nan)
        for column, size in ((_SPEED, 3), (_OMEGA, 3), (_VELOCITY, 3), (_OFFSET, 3)):
            state[:, column : column + size] = 0.0
        state[:, _ROTATION_OFFSET : _ROTATION_OFFSET + 3] = 0.0
        state[:, [_SINCE_START, _CONFIDENCE_SEEN, _MISSING]] = 0.0
        state[:, _T_RETURN] = -np.inf
        state[:, _BLEND_TIME] = 1.0
        self.state = state
        """(n, ``_STATE_SIZE``) every point's filter state (columns: the ``_VALUE`` ...
        offsets)."""
        self.t_prev = math.nan
        """Seconds of the last sample; NaN before the first."""

    def update(
        self, t: float, z: np.ndarray, q: np.ndarray, confidence: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Filter one sample (float64 arrays: (N, 3) positions, (N, 4) quaternions, (N,)
        confidences, NaN where unknown) at ``t`` seconds; returns new arrays of the same three,
        filtered."""
        n = self.n
        positions, rotations, conf = np.empty((n, 3)), np.empty((n, 4)), np.empty(n)
        _update(
            self.state,
            self.settings,
            self.t_prev,
            t,
            np.ascontiguousarray(z, dtype=np.float64),
            np.ascontiguousarray(q, dtype=np.float64),
            np.ascontiguousarray(confidence, dtype=np.float64),
            positions,
            rotations,
            conf,
        )
        self.t_prev = t
        return positions, rotations, conf
