"""Batched quaternion arithmetic in numpy for the per-frame hot paths (IK, forward kinematics).

Quaternions are (x, y, z, w) along the last axis, the same numbers as
``scipy.spatial.transform.Rotation.as_quat()`` and Unity's ``Quaternion``; every function
broadcasts over leading axes. scipy's ``Rotation`` is the reference for everything else: these
exist only because building a ``Rotation`` per call costs tens of microseconds, which matters
when one frame's whole IK has a budget of about a tenth of a millisecond.
"""

from __future__ import annotations

import numpy as np

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product along the last axis, by rotating the components (a few times cheaper per
    call than ``np.cross`` or fancy indexing on small arrays)."""
    a1 = np.concatenate((a[..., 1:], a[..., :1]), axis=-1)
    b1 = np.concatenate((b[..., 1:], b[..., :1]), axis=-1)
    c = a * b1 - a1 * b  # (z, x, y) components
    return np.concatenate((c[..., 1:], c[..., :1]), axis=-1)


def norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length along the last axis, kept as a trailing axis of size 1."""
    return np.sqrt((v * v).sum(axis=-1, keepdims=True))


def unit(v: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """``v`` scaled to unit length along the last axis (a length below ``eps`` counts as
    ``eps``)."""
    return v / np.maximum(norm(v), eps)


def perpendicular(v: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``v``'s part across the unit ``axis`` (along the last axis)."""
    return v - (v * axis).sum(axis=-1, keepdims=True) * axis


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    ax, ay, az, aw = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bx, by, bz, bw = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """Inverse of a unit quaternion."""
    return q * np.array([-1.0, -1.0, -1.0, 1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (..., 3) rotated by unit quaternions ``q`` (..., 4)."""
    u = q[..., :3]
    t = 2.0 * cross(u, v)
    return v + q[..., 3:4] * t + cross(u, t)


def normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with a non-negative w (one sign for each rotation)."""
    q = q / norm(q)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def from_rotvec(v: np.ndarray) -> np.ndarray:
    """Quaternions of rotation vectors (axis times angle, radians)."""
    angle = norm(v)
    half = 0.5 * angle
    # sin(x/2)/x tends to 1/2 at 0; the series keeps it accurate for tiny angles.
    small = angle < 1e-6
    scale = np.where(small, 0.5 - angle**2 / 48.0, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate((v * scale, np.cos(half)), axis=-1)


def to_rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (radians, angle in [0, pi]) of quaternions."""
    q = normalize(q)
    s = norm(q[..., :3])
    angle = 2.0 * np.arctan2(s, q[..., 3:4])
    small = s < 1e-9
    scale = np.where(small, 2.0, angle / np.where(small, 1.0, s))
    return q[..., :3] * scale


def power(q: np.ndarray, fraction: np.ndarray | float) -> np.ndarray:
    """The rotation ``q`` scaled to ``fraction`` of its angle about the same axis."""
    return from_rotvec(to_rotvec(q) * np.asarray(fraction)[..., None])


def between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotation taking direction ``u`` to direction ``v`` (neither need be unit).

    Opposite directions turn by pi about an axis perpendicular to ``u``.
    """
    u, v = np.broadcast_arrays(u / norm(u), v / norm(v))
    w = 1.0 + (u * v).sum(axis=-1, keepdims=True)
    q = np.concatenate((cross(u, v), w), axis=-1)
    opposite = w[..., 0] < 1e-9
    if opposite.any():
        # For u ~ -v any axis perpendicular to u will do: the one from u's smallest component.
        helper = np.eye(3)[np.argmin(np.abs(u), axis=-1)]
        half_turn = np.concatenate((cross(u, helper), np.zeros_like(w)), axis=-1)
        q = np.where(opposite[..., None], half_turn, q)
    return q / norm(q)


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Quaternions of rotation matrices (..., 3, 3), columns the rotated axes."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # Four candidate formulas (Shepperd 1978); each row uses the largest of w, x, y, z.
    candidates = np.stack(
        (
            np.stack(
                (
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 2, 1] - m[..., 1, 2],
                ),
                -1,
            ),
            np.stack(
                (
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                    m[..., 0, 2] - m[..., 2, 0],
                ),
                -1,
            ),
            np.stack(
                (
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                    m[..., 1, 0] - m[..., 0, 1],
                ),
                -1,
            ),
            np.stack(
                (
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                    1 + m00 + m11 + m22,
                ),
                -1,
            ),
        ),
        axis=-2,
    )
    best = np.argmax(np.stack((m00, m11, m22, m00 + m11 + m22), -1), axis=-1)
    q = np.take_along_axis(candidates, best[..., None, None], axis=-2)[..., 0, :]
    return normalize(q)


def from_frame(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """Rotation of the frame whose x axis is ``primary`` and whose xy plane holds ``secondary``.

    Returns the quaternion whose matrix has columns (x, y, z) of that right-handed-by-algebra
    frame; only the algebra is used, so it serves the left-handed world equally.
    """
    x = primary / norm(primary)
    z = cross(x, secondary)
    z = z / norm(z)
    y = cross(z, x)
    return from_matrix(np.stack((x, y, z), axis=-1))


def aligning(
    rest_primary: np.ndarray, rest_secondary: np.ndarray, primary: np.ndarray, secondary: np.ndarray
) -> np.ndarray:
    """Rotation taking direction ``rest_primary`` to ``primary`` and turning about it so that
    ``rest_secondary`` lands in the half-plane of ``secondary`` (both secondaries need only
    not be parallel to their primaries). The same as
    ``multiply(from_frame(primary, secondary), conjugate(from_frame(rest_primary,
    rest_secondary)))``, in fewer operations."""
    swing = between(rest_primary, primary)
    x = primary / norm(primary)
    have = rotate(swing, rest_secondary)
    have = have - (have * x).sum(axis=-1, keepdims=True) * x
    want = secondary - (secondary * x).sum(axis=-1, keepdims=True) * x
    half = 0.5 * np.arctan2(
        (cross(have, want) * x).sum(axis=-1, keepdims=True),
        (have * want).sum(axis=-1, keepdims=True),
    )
    return multiply(np.concatenate((np.sin(half) * x, np.cos(half)), axis=-1), swing)


def slerp(a: np.ndarray, b: np.ndarray, fraction: np.ndarray | float) -> np.ndarray:
    """Spherical interpolation from ``a`` (fraction 0) to ``b`` (fraction 1), shortest way."""
    return multiply(a, power(multiply(conjugate(a), b), fraction))
