"""Minimum-jerk hand motion for N participants at once.

Three pieces, all vectorised over N participants x 3 axes (float64 arrays (N, 3), metres in the
world frame; times in seconds):

- :func:`point_to_point`: Flash & Hogan's (1985) closed form from rest to rest,
  x = x0 + (xf - x0)(10 tau^3 - 15 tau^4 + 6 tau^5), tau = t / duration clipped to [0, 1], and
  its velocity and acceleration; :func:`point_to_point_seed` is the same curve as the seed paper
  prints it (eq. 1).
- :func:`feedback_jerk`: the feedback form of the same motion (seed eq. 2, Hoff & Arbib 1993),
  jerk = -(60/D^3)(p - pf) - (36/D^2) v - (9/D) a with D the time left to the goal.
  :func:`feedback_step` integrates it EXACTLY over a step: with the goal held, the solution is the
  minimum-jerk quintic from the current position, velocity and acceleration to the goal at rest
  in D, evaluated at dt. :func:`euler_step` is the seed's literal per-frame update, kept only for
  comparison.
- :class:`MinimumJerkTracker`: the avatar hands of N participants following their targets, with
  Yeo et al.'s (2012) re-planning on the clock, or a constant horizon.

Every update of the tracker is linear in (position, velocity, acceleration, goal) with
coefficients shared by all rows, so one frame is one small matrix (3 x 5) applied to all N x 3
values at once, whatever N.
"""

from __future__ import annotations

import functools
import math
from typing import Literal

import numpy as np
import scipy.linalg
from numba import njit, types

from fanfive.capture.errors import InputError

from .rows import POINTS, all_finite, points3

SUBMOVEMENT_PERIOD_S = 0.2  # Yeo et al. 2012: a new sub-movement starts every 200 ms
SUBMOVEMENT_DURATION_S = 0.4  # Yeo et al. 2012: each sub-movement reaches its goal in 400 ms
PEAK_SPEED_FACTOR = 1.875  # Flash & Hogan 1985: peak speed = 1.875 * distance / duration
HUMAN_PEAK_SPEED_M_S = 2.0
"""The default limit on a copy's hand speed (``max_speed``): about the peak hand speed of a
brisk human reach; faster looks like a whip in VR (issue 16 measured 3.3-4 m/s at joins)."""
_VELOCITY_GAIN = 1.0  # max over s in [0, 1] of |V'(s)|, V = s - 6 s^3 + 8 s^4 - 3 s^5 (at s = 0)
_ACCELERATION_GAIN = 0.06779  # max over s of |A'(s)|, A = s^2/2 - 1.5 s^3 + 1.5 s^4 - s^5/2
_DURATION_RATIO = 1.15  # the ladder of plan durations tried when the quick bound fails
_DURATION_STEPS = 24  # 0.4 s * 1.15^23: up to about 10 s
_SPEED_SAMPLES = np.linspace(0.0, 1.0, 41)[1:]  # s where the checked plan's speed is sampled
_SPEED_MARGIN = 0.99  # sampled peak kept this far under the limit (the peak between samples)

Mode = Literal["feedback", "superposition", "constant_horizon"]
Integrator = Literal["exact", "euler"]
MODES: tuple[str, ...] = ("feedback", "superposition", "constant_horizon")
INTEGRATORS: tuple[str, ...] = ("exact", "euler")


def profile(tau: np.ndarray | float, derivative: int = 0) -> np.ndarray:
    """The normalised minimum-jerk shape s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (0 -> 1).

    ``derivative`` 0, 1 or 2 gives s, ds/dtau or d2s/dtau2. ``tau`` is clipped to [0, 1] first;
    outside it the shape is at rest (s = 0 or 1, derivatives 0).
    """
    u = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    if derivative == 0:
        return u**3 * (10.0 + u * (-15.0 + 6.0 * u))
    if derivative == 1:
        return u**2 * (30.0 + u * (-60.0 + 30.0 * u))
    if derivative == 2:
        return u * (60.0 + u * (-180.0 + 120.0 * u))
    raise InputError(f"derivative must be 0, 1 or 2, got {derivative}")


def _check_duration(duration: float, what: str) -> float:
    d = float(duration)
    if not (d > 0.0 and math.isfinite(d)):
        raise InputError(f"{what} must be a positive number of seconds, got {duration}")
    return d


def point_to_point(
    x0: np.ndarray, xf: np.ndarray, duration: float, t: np.ndarray | float, derivative: int = 0
) -> np.ndarray:
    """Flash & Hogan's minimum-jerk motion from ``x0`` at rest to ``xf`` at rest in ``duration``.

    ``x0``, ``xf``: positions (metres, any frame, e.g. (N, 3)); ``t``: seconds since the start,
    broadcast against them (e.g. a float, or ``times[:, None, None]`` for a (M, N, 3) result).
    Returns the position (``derivative`` 0), velocity (1, m/s) or acceleration (2, m/s^2);
    before the start the motion is at ``x0``, after ``duration`` at ``xf``, at rest.
    """
    d = _check_duration(duration, "duration")
    x0 = np.asarray(x0, dtype=float)
    amplitude = np.asarray(xf, dtype=float) - x0
    shape = profile(np.asarray(t, dtype=float) / d, derivative)
    if derivative == 0:
        return x0 + amplitude * shape
    return amplitude * (shape / d**derivative)


def point_to_point_seed(
    x0: np.ndarray, xf: np.ndarray, duration: float, t: np.ndarray | float
) -> np.ndarray:
    """The same position as :func:`point_to_point`, written as the seed prints it (eq. 1):
    x = x0 + (x0 - xf)(15 tau^4 - 6 tau^5 - 10 tau^3), tau = t / duration clipped to [0, 1]."""
    d = _check_duration(duration, "duration")
    x0 = np.asarray(x0, dtype=float)
    tau = np.clip(np.asarray(t, dtype=float) / d, 0.0, 1.0)
    return x0 + (x0 - np.asarray(xf, dtype=float)) * (15 * tau**4 - 6 * tau**5 - 10 * tau**3)


def feedback_jerk(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    goal: np.ndarray | float,
    time_left: np.ndarray | float,
) -> np.ndarray:
    """Jerk (m/s^3) of the minimum-jerk feedback law (seed eq. 2, Hoff & Arbib 1993):
    -(60/D^3)(p - goal) - (36/D^2) v - (9/D) a, D = ``time_left`` (s, > 0) to reach the goal."""
    d = np.asarray(time_left, dtype=float)
    return -(60.0 / d**3) * (p - goal) - (36.0 / d**2) * v - (9.0 / d) * a


def feedback_step(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    goal: np.ndarray | float,
    time_left: np.ndarray | float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate the feedback law exactly over ``dt`` seconds with the goal held.

    The solution is the minimum-jerk quintic from position ``p`` (m), velocity ``v`` (m/s) and
    acceleration ``a`` (m/s^2) to ``goal`` at rest in ``time_left`` seconds, evaluated at ``dt``;
    so N frames of dt/N give the same motion as one of dt. When ``dt >= time_left`` (or the time
    left is not positive) the motion has arrived: (goal, 0, 0). Arrays broadcast elementwise.
    Returns the new (position, velocity, acceleration).
    """
    d = np.asarray(time_left, dtype=float)
    arrived = ~(d > dt)
    d = np.where(arrived, 1.0, d)
    s = np.where(arrived, 1.0, dt / d)
    e = np.asarray(p, dtype=float) - goal
    vd = np.asarray(v, dtype=float) * d
    ad = np.asarray(a, dtype=float) * d**2
    # Quintic in s = t / D: e + vd s + ad/2 s^2 + c3 s^3 + c4 s^4 + c5 s^5, ending at rest at 0.
    c3 = -10.0 * e - 6.0 * vd - 1.5 * ad
    c4 = 15.0 * e + 8.0 * vd + 1.5 * ad
    c5 = -6.0 * e - 3.0 * vd - 0.5 * ad
    e_new = e + s * (vd + s * (0.5 * ad + s * (c3 + s * (c4 + s * c5))))
    v_new = (vd + s * (ad + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))) / d
    a_new = (ad + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))) / d**2
    zero = np.zeros_like(e_new)
    return (
        np.where(arrived, goal + zero, goal + e_new),
        np.where(arrived, zero, v_new),
        np.where(arrived, zero, a_new),
    )


def euler_step(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    goal: np.ndarray | float,
    time_left: np.ndarray | float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seed's literal per-frame update, for comparison only (it depends on the frame rate).

    In the seed's order: first ``a -= dt (60/D^3 (p - goal) + 36/D^2 v + 9/D a)``, then
    ``v += a dt`` with the new a, then ``p += v dt`` with the new v (semi-implicit Euler).
    Returns the new (position, velocity, acceleration).
    """
    a_new = a + dt * feedback_jerk(p, v, a, goal, time_left)
    v_new = v + a_new * dt
    return p + v_new * dt, v_new, a_new


_BASIS = np.eye(3)
_HOLD = np.diag([1.0, 0.0, 0.0])  # position kept, velocity and acceleration 0
GOAL, GOAL_CHANGE = 3, 4  # rows of the tracker's state after position, velocity, acceleration
# Columns per matrix product: a product over all N x 3 values at once hands it to BLAS worker
# threads, and on a busy machine the frame then waits for a descheduled thread (measured here:
# 100,000 rows, median 0.5 ms but 95th percentile 12 ms); blocks of this size stay on the
# calling thread and in cache (0.77 ms, 95th percentile 0.9 ms).
_BLOCK_COLUMNS = 32768


def _matmul_blocks(matrix: np.ndarray, x: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = matrix @ x`` for 2-D ``x`` with many columns, block by block of columns."""
    if x.shape[1] <= _BLOCK_COLUMNS:
        np.matmul(matrix, x, out=out)
        return
    for start in range(0, x.shape[1], _BLOCK_COLUMNS):
        cols = slice(start, start + _BLOCK_COLUMNS)
        np.matmul(matrix, x[:, cols], out=out[:, cols])


def limited_durations(
    e: np.ndarray, v: np.ndarray, a: np.ndarray, duration: float, max_speed: float
) -> np.ndarray:
    """Per-row plan durations (N,) seconds, at least ``duration``, so that the minimum-jerk
    plan of each row from (``e`` = position - goal, ``v``, ``a``), (N, 3), to its goal at rest
    never moves faster than ``max_speed`` m/s.

    The check is on the whole plan, i.e. on the sum of its overlapping parts (the move and the
    decay of the motion already under way), not on each alone. A quick bound first, for every
    row: peak <= 1.875 |e| / T + |v| + 0.0678 |a| T (each part's own peak; a move of D metres
    at rest peaks at 1.875 D / T, Flash & Hogan 1985); rows it does not clear try a ladder of
    longer durations (x1.15 each), the plan's speed sampled at 40 points, and take the first
    that stays under ``0.99 * max_speed`` (or, if none does, the one with the lowest peak).
    """
    out = np.empty(len(e))
    ladder, weights = _speed_weights(float(duration))
    _limited_durations(points3(e), points3(v), points3(a), ladder, weights, float(max_speed), out)
    return out


@functools.lru_cache(maxsize=8)
def _speed_weights(duration: float) -> tuple[np.ndarray, np.ndarray]:
    """The ladder of durations (K,) from ``duration`` and, for each of its steps and each speed
    sample, the weights (K, 6, S) that make the plan's squared speed from one row's Gram
    products (e.e, v.v, a.a, e.v, e.a, v.a) (:func:`_limited_durations`).

    The plan's velocity at the fraction s of a plan of T seconds is e E'(s) / T + v V'(s) +
    a T A'(s) (the rest-to-rest move, the decay of the velocity and of the acceleration;
    these are their derivatives): one row's three 3-vectors weighted by three numbers the
    same for every row, so its squared norm is the Gram products weighted by their squares
    and doubled cross products. Read-only: the cache hands the same arrays to every caller."""
    ladder = duration * _DURATION_RATIO ** np.arange(_DURATION_STEPS)
    s = _SPEED_SAMPLES
    de = s * s * (-30.0 + s * (60.0 - 30.0 * s))
    dv = 1.0 + s * s * (-18.0 + s * (32.0 - 15.0 * s))
    da = s * (1.0 + s * (-4.5 + s * (6.0 - 2.5 * s)))
    we, wa = de / ladder[:, None], da * ladder[:, None]
    wv = np.broadcast_to(dv, we.shape)
    weights = np.stack([we * we, wv * wv, wa * wa, 2 * we * wv, 2 * we * wa, 2 * wv * wa], axis=1)
    ladder.flags.writeable = weights.flags.writeable = False
    return ladder, weights


@njit(inline="always", error_model="numpy")
def _norm(x: np.ndarray) -> float:
    return math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])


@njit(inline="always", error_model="numpy")
def _squared_speed(w: np.ndarray, k: int, j: int, g: tuple[float, ...]) -> float:
    """The squared speed at sample ``j`` of ladder step ``k`` from the Gram products ``g``."""
    return (w[k, 0, j] * g[0] + w[k, 1, j] * g[1] + w[k, 2, j] * g[2]
            + w[k, 3, j] * g[3] + w[k, 4, j] * g[4] + w[k, 5, j] * g[5])  # fmt: skip


_ROWS = types.float64[::1]
_STATE = types.float64[:, :, ::1]
_READ_ONLY_ROWS = types.Array(types.float64, 1, "C", readonly=True)
_SPEED_WEIGHTS = types.Array(types.float64, 3, "C", readonly=True)


@njit(
    types.void(POINTS, POINTS, POINTS, _READ_ONLY_ROWS, _SPEED_WEIGHTS, types.float64, _ROWS),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _limited_durations(
    e: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    ladder: np.ndarray,
    weights: np.ndarray,
    max_speed: float,
    out: np.ndarray,
) -> None:
    """:func:`limited_durations` row by row, the squared speeds from the row's Gram products
    (:func:`_speed_weights`): a ladder step clears when none of its samples is over the
    squared margin (a count over all of them, which vectorises, rather than a loop that stops
    at the first); only a row no step clears compares the steps' peaks (the first lowest)."""
    duration = ladder[0]
    margin = (_SPEED_MARGIN * max_speed) ** 2
    steps, samples = weights.shape[0], weights.shape[2]
    for i in range(e.shape[0]):
        bound = PEAK_SPEED_FACTOR * _norm(e[i]) / duration + _VELOCITY_GAIN * _norm(v[i])
        bound += _ACCELERATION_GAIN * duration * _norm(a[i])
        out[i] = duration
        if not bound > max_speed:
            continue
        ex, ey, ez = e[i, 0], e[i, 1], e[i, 2]
        vx, vy, vz = v[i, 0], v[i, 1], v[i, 2]
        ax, ay, az = a[i, 0], a[i, 1], a[i, 2]
        g = (ex * ex + ey * ey + ez * ez, vx * vx + vy * vy + vz * vz,
             ax * ax + ay * ay + az * az, ex * vx + ey * vy + ez * vz,
             ex * ax + ey * ay + ez * az, vx * ax + vy * ay + vz * az)  # fmt: skip
        pick = -1
        for k in range(steps):
            over = 0
            for j in range(samples):
                over += not _squared_speed(weights, k, j, g) <= margin  # NaN counts as over
            if over == 0:
                pick = k
                break
        if pick < 0:
            lowest = math.inf
            for k in range(steps):
                peak = -math.inf
                for j in range(samples):
                    peak = max(peak, _squared_speed(weights, k, j, g))
                if peak < lowest:
                    lowest, pick = peak, k
        out[i] = ladder[pick]


@njit(
    types.void(_STATE, _STATE, types.intp[::1], _ROWS, types.float64),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _feedback_rows(
    before: np.ndarray, after: np.ndarray, rows: np.ndarray, time_left: np.ndarray, h: float
) -> None:
    """:func:`feedback_step` of ``rows`` over ``h`` seconds, each with its own ``time_left``
    (per row): (p, v, a) from ``before`` (5, N, 3: p, v, a, goal, ...) into ``after``."""
    for j in range(rows.shape[0]):
        r = rows[j]
        d = time_left[j]
        for x in range(3):
            goal = before[GOAL, r, x]
            if not d > h:  # arrived
                after[0, r, x], after[1, r, x], after[2, r, x] = goal, 0.0, 0.0
                continue
            s = h / d
            e = before[0, r, x] - goal
            vd = before[1, r, x] * d
            ad = before[2, r, x] * (d * d)
            c3 = -10.0 * e - 6.0 * vd - 1.5 * ad
            c4 = 15.0 * e + 8.0 * vd + 1.5 * ad
            c5 = -6.0 * e - 3.0 * vd - 0.5 * ad
            after[0, r, x] = goal + (e + s * (vd + s * (0.5 * ad + s * (c3 + s * (c4 + s * c5)))))
            after[1, r, x] = (vd + s * (ad + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))) / d
            after[2, r, x] = (ad + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))) / (d * d)


@njit(
    types.void(types.float64[:, ::1], _STATE, _STATE, types.intp),
    cache=True,
    nogil=True,
    error_model="numpy",
)
def _step_rows(matrix: np.ndarray, before: np.ndarray, after: np.ndarray, n: int) -> None:
    """Rows ``:n`` of ``after[:3]`` (p, v, a) <- ``matrix`` (3 x 5, as :func:`_with_goal`
    makes it) @ those of ``before`` (p, v, a, goal, goal change; each (capacity, 3)).

    Taken on p - goal: the goal's column is (1, 0, 0) less the position's, so p' = goal +
    m[0, 0] (p - goal) + ..., which keeps a hand at rest on its goal exactly there and loses
    nothing to large coordinates. One pass over each plane, which numba vectorises: faster
    than BLAS's product of a 3 x 5 matrix by 3N columns at every N here (1 row 2 against 9 us,
    100,000 rows 2.8 against 3.4 ms), and on the calling thread."""
    p, v, a = before[0].ravel(), before[1].ravel(), before[2].ravel()
    g, dg = before[3].ravel(), before[4].ravel()
    out_p, out_v, out_a = after[0].ravel(), after[1].ravel(), after[2].ravel()
    m = matrix
    for i in range(3 * n):
        e = p[i] - g[i]
        out_p[i] = g[i] + (m[0, 0] * e + m[0, 1] * v[i] + m[0, 2] * a[i] + m[0, 4] * dg[i])
        out_v[i] = m[1, 0] * e + m[1, 1] * v[i] + m[1, 2] * a[i] + m[1, 4] * dg[i]
        out_a[i] = m[2, 0] * e + m[2, 1] * v[i] + m[2, 2] * a[i] + m[2, 4] * dg[i]


def _step_matrix(integrator: str, h: float, time_left: float) -> np.ndarray:
    """3 x 3 matrix taking (p - goal, v, a) over ``h`` seconds with ``time_left`` to the goal."""
    if integrator == "exact":
        return np.stack(feedback_step(_BASIS[0], _BASIS[1], _BASIS[2], 0.0, time_left, h))
    # The literal law divides by the time left: it is never taken shorter than the step itself.
    return np.stack(euler_step(_BASIS[0], _BASIS[1], _BASIS[2], 0.0, max(time_left, h), h))


@njit(types.float64[:, ::1](types.float64, types.float64), cache=True)
def _exact_step(h: float, d: float) -> np.ndarray:
    """``_with_goal(_step_matrix("exact", h, d))`` for a plan with ``d`` > ``h`` seconds left,
    compiled: the same operations as :func:`feedback_step` on the basis (one call instead of a
    hundred microseconds of numpy on 3-vectors)."""
    s = h / d
    out = np.zeros((3, 5))
    for j in range(3):
        e, vd, ad = (1.0, 0.0, 0.0) if j == 0 else ((0.0, d, 0.0) if j == 1 else (0.0, 0.0, d * d))
        c3 = -10.0 * e - 6.0 * vd - 1.5 * ad
        c4 = 15.0 * e + 8.0 * vd + 1.5 * ad
        c5 = -6.0 * e - 3.0 * vd - 0.5 * ad
        out[0, j] = e + s * (vd + s * (0.5 * ad + s * (c3 + s * (c4 + s * c5))))
        out[1, j] = (vd + s * (ad + s * (3.0 * c3 + s * (4.0 * c4 + s * 5.0 * c5)))) / d
        out[2, j] = (ad + s * (6.0 * c3 + s * (12.0 * c4 + s * 20.0 * c5))) / (d * d)
    out[0, GOAL] = 1.0 - out[0, 0]
    out[1, GOAL] = -out[1, 0]
    out[2, GOAL] = -out[2, 0]
    return out


def _with_goal(matrix: np.ndarray) -> np.ndarray:
    """A step matrix on (p - goal, v, a[, goal change]) as one on (p, v, a, goal, goal change),
    (3 x 5): p - goal = p - goal, so the goal's column is (1, 0, 0) minus the position's."""
    full = np.zeros((3, 5))
    full[:, :3] = matrix[:, :3]
    full[:, GOAL] = -matrix[:, 0]
    full[0, GOAL] += 1.0
    full[:, GOAL_CHANGE : GOAL_CHANGE + matrix.shape[1] - 3] = matrix[:, 3:]
    return full


_HOLD_WITH_GOAL = _with_goal(_HOLD)
_ARRIVED = _with_goal(np.zeros((3, 3)))


def horizon_system(horizon: float) -> np.ndarray:
    """Matrix A of the feedback law with a constant horizon D (s): d/dt (e, v, a) = A (e, v, a),
    e = position - goal, i.e. jerk = -(60/D^3) e - (36/D^2) v - (9/D) a."""
    d = _check_duration(horizon, "horizon")
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-60.0 / d**3, -36.0 / d**2, -9.0 / d]])


@functools.lru_cache(maxsize=256)
def horizon_transition(horizon: float, dt: float) -> np.ndarray:
    """Exact discretisation of the constant-horizon law over ``dt`` with the goal moving linearly
    over the step (first-order hold), from a matrix exponential; cached per (horizon, dt).

    Returns the 3 x 4 matrix ``[phi | gamma]``: with e = position - (goal at the step's start)
    and dg the goal's change over the step, (e, v, a) becomes ``phi @ (e, v, a) + gamma * dg``
    (e still relative to the goal at the step's start). ``phi`` = expm(A dt).
    """
    big = np.zeros((5, 5))
    big[:3, :3] = horizon_system(horizon)
    big[2, 3] = 60.0 / horizon**3  # the goal drives the jerk
    big[3, 4] = 1.0  # the goal moves at a constant rate dg / dt over the step
    full = scipy.linalg.expm(big * dt)
    matrix = np.hstack([full[:3, :3], full[:3, 4:] / dt])
    matrix.flags.writeable = False
    return matrix


class MinimumJerkTracker:
    """The avatar hands of N participants, each following its own target with minimum jerk.

    State (read-only views, valid until the next call that changes the tracker; copy to keep):
    ``position``, ``velocity``, ``acceleration`` and ``goal``, each (N, 3) float64, metres,
    m/s, m/s^2, in the frame of the targets (world frame in fanfive). Row i is participant i.

    Modes (``mode``), all driven by the clock, never by frame counts:

    - ``"feedback"`` (default): Yeo et al.'s schedule with the seed's feedback law. At every
      instant ``epoch_s + k * period_s`` (k an integer) a new plan starts toward the target at
      that instant (linearly interpolated between the two frames around it), reaching it at rest
      ``duration_s`` later; between instants the law runs with D = time left of the current plan.
      With ``integrator="exact"`` each frame is the exact quintic (frames are split at the
      instants), so the motion does not depend on the frame rate.
    - ``"superposition"``: Yeo et al.'s sub-movements. At each instant a new closed-form
      sub-movement of ``duration_s`` starts, with amplitude = target minus the end point of all
      previous sub-movements, and is added to the ongoing ones (``integrator`` is not used).
    - ``"constant_horizon"``: the feedback law with D fixed at ``horizon_s`` and the goal = the
      target of every frame (moving linearly between frames); a linear system discretised exactly
      by a matrix exponential, cached per frame length.

    ``max_speed`` (m/s, "feedback" with the exact integrator only; ``None``: no limit): each
    plan lasts ``duration_s`` or, for a row whose plan would move faster, as much longer as
    keeps the whole plan (the motion under way plus the new move) under the limit
    (:func:`limited_durations`); such a row then runs the law with its own time left. A big
    jump (a join, a participant far from the copy) is then a slower reach, never a whip.

    ``integrator="euler"`` replaces the exact step in "feedback" and "constant_horizon" by the
    seed's literal per-frame Euler update (:func:`euler_step`, with the target of the frame held),
    for comparison only; it is unstable at 10 fps with a 0.4 s horizon. Its D is never taken
    shorter than the frame (the law divides by D, which reaches 0 when a plan ends before the
    next starts, e.g. ``period_s >= duration_s``), and once a plan has ended the hand stops
    where the update left it (the exact step has arrived at the goal by then).

    All rows share the schedule's instants (each participant sees only their own avatar, so the
    shared phase is invisible), which is what lets one frame be one small matrix for all rows.

    Rows: :meth:`add` appends participants at rest at given positions (their goal is that
    position until their first plan starts, at the next instant; in "constant_horizon" at the next
    frame); :meth:`remove` deletes rows, the others keep their state and their order (indices
    above a removed row move down, as ``np.delete``). Neither disturbs the other rows.

    A target row with a non-finite value (participant's hand not seen) does not start a plan:
    that row keeps its previous goal.

    Example (two participants, then a third joins and the first leaves)::

        tracker = MinimumJerkTracker(np.array([[0.0, 1.2, 0.5], [0.4, 1.2, 0.5]]))
        hands = tracker.update(t, participant_hands)  # (2, 3), metres
        new_rows = tracker.add(np.array([[0.8, 1.2, 0.5]]))  # -> array([2])
        tracker.remove(np.array([0]))  # old rows 1, 2 are now rows 0, 1
        hands = tracker.update(t + dt, participant_hands_now)  # (2, 3)
    """

    def __init__(
        self,
        positions: np.ndarray | None = None,
        *,
        mode: str = "feedback",
        integrator: str = "exact",
        period_s: float = SUBMOVEMENT_PERIOD_S,
        duration_s: float = SUBMOVEMENT_DURATION_S,
        horizon_s: float = SUBMOVEMENT_DURATION_S,
        epoch_s: float = 0.0,
        max_speed: float | None = None,
    ) -> None:
        if mode not in MODES:
            raise InputError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if integrator not in INTEGRATORS:
            raise InputError(
                f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}"
            )
        self.mode = mode
        self.integrator = integrator
        self.period_s = _check_duration(period_s, "period_s")
        self.duration_s = _check_duration(duration_s, "duration_s")
        self.horizon_s = _check_duration(horizon_s, "horizon_s")
        if not math.isfinite(epoch_s):
            raise InputError(f"epoch_s must be a finite time in seconds, got {epoch_s}")
        self.epoch_s = float(epoch_s)
        if max_speed is not None:
            if not (max_speed > 0 and math.isfinite(max_speed)):
                raise InputError(f"max_speed must be a positive speed in m/s, got {max_speed}")
            if mode != "feedback" or integrator != "exact":
                raise InputError("max_speed needs mode 'feedback' with the exact integrator")
        self.max_speed = max_speed
        # Sub-movement k lives in slot k % slots; it has ended before slot k + slots starts.
        self._slots = max(1, math.ceil(self.duration_s / self.period_s - 1e-9))
        self._n = 0
        self._capacity = 0
        self._rows: dict[str, np.ndarray] = {}
        self._allocate(0)
        self.reset()
        if positions is not None:
            self.add(positions)

    # --- rows -------------------------------------------------------------------------------

    def _allocate(self, capacity: int) -> None:
        """Row storage of ``capacity`` rows; every array has its row axis second to last."""
        shapes = {
            # Position, velocity, acceleration, goal, and the goal's change over the frame
            # ("constant_horizon"): one matrix product (3 x 5) advances a frame. Two buffers,
            # swapped every frame; both always hold the same goal.
            "state": (5, capacity, 3),
            "scratch": (5, capacity, 3),
            "last_target": (capacity, 3),
            # "superposition": the amplitude of the sub-movement in each slot, then the base
            # (start point plus ended sub-movements): one product (3 x slots+1) gives the state.
            "submovements": (self._slots + 1, capacity, 3),
            # "feedback" with max_speed: each row's current plan duration, seconds.
            "duration": (capacity, 1),
        }
        old, n = self._rows, self._n
        self._rows = {name: np.zeros(shape) for name, shape in shapes.items()}
        for name, arr in old.items():
            self._rows[name][..., :n, :] = arr[..., :n, :]
        self._capacity = capacity

    def _view(self, name: str) -> np.ndarray:
        return self._rows[name][..., : self._n, :]

    def __len__(self) -> int:
        return self._n

    def reset(self) -> None:
        """Forget every row and the clock: as constructed with no positions."""
        self._n = 0
        self._t: float | None = None  # time of the last update
        self._k = 0  # index of the next schedule instant
        self._plan_end = -math.inf  # "feedback": when the current plan reaches its goal
        self._plan_start = -math.inf  # "feedback": when the current plan started
        self._slow = np.zeros(0, dtype=np.intp)  # rows whose plan lasts longer (max_speed)
        self._starts = np.full(self._slots, -math.inf)  # "superposition": slot start times
        self._unseen = False  # rows added since the last update have no previous target

    def add(self, positions: np.ndarray) -> np.ndarray:
        """Append participants at rest at ``positions`` (k, 3) metres; returns their row indices
        (k,). Their goal is their position until their first plan starts."""
        pos = np.asarray(positions, dtype=float)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise InputError(f"positions must have shape (k, 3), got {pos.shape}")
        if not np.isfinite(pos).all():
            raise InputError("positions of joining participants must be finite")
        n0, n1 = self._n, self._n + len(pos)
        if n1 > self._capacity:
            self._allocate(max(n1, 2 * self._capacity, 16))
        r = self._rows
        for name in ("state", "scratch", "submovements"):
            r[name][:, n0:n1] = 0.0
            r[name][-1 if name == "submovements" else GOAL, n0:n1] = pos
        r["state"][0, n0:n1] = pos
        r["last_target"][n0:n1] = np.nan
        r["duration"][n0:n1] = self.duration_s
        self._unseen = True
        self._n = n1
        return np.arange(n0, n1)

    def remove(self, rows: np.ndarray) -> None:
        """Delete rows given as integer indices or a boolean mask of length N; the remaining
        rows keep their state and order (indices above a removed row move down)."""
        sel = np.asarray(rows)
        n = self._n
        if sel.dtype == bool:
            if sel.shape != (n,):
                raise InputError(f"remove: boolean mask must have shape ({n},), got {sel.shape}")
            drop = sel
        else:
            if not np.issubdtype(sel.dtype, np.integer) and sel.size:
                raise InputError(f"remove: rows must be integer indices or a mask, got {sel.dtype}")
            idx = sel.astype(np.intp).ravel()
            if idx.size and (idx.min() < -n or idx.max() >= n):
                raise InputError(f"remove: row index out of range for {n} rows")
            drop = np.zeros(n, dtype=bool)
            drop[idx] = True
        keep = np.flatnonzero(~drop)
        for arr in self._rows.values():
            arr[..., : keep.size, :] = arr[..., keep, :]
        self._n = keep.size
        self._slow = np.flatnonzero(self._view("duration")[:, 0] > self.duration_s)

    # --- state ------------------------------------------------------------------------------

    def _read_only(self, arr: np.ndarray) -> np.ndarray:
        view = arr.view()
        view.flags.writeable = False
        return view

    def _goal(self) -> np.ndarray:
        return self._view("state")[GOAL]

    def _set_goal(self, goal: np.ndarray) -> None:
        np.copyto(self._view("state")[GOAL], goal)
        np.copyto(self._view("scratch")[GOAL], goal)

    def _state(self, k: int) -> np.ndarray:
        """Read-only view of state row ``k`` (0 position, 1 velocity, 2 acceleration)."""
        return self._read_only(self._rows["state"][k, : self._n])

    @property
    def position(self) -> np.ndarray:
        """Avatar hand positions (N, 3), metres."""
        return self._state(0)

    @property
    def velocity(self) -> np.ndarray:
        """Avatar hand velocities (N, 3), m/s."""
        return self._state(1)

    @property
    def acceleration(self) -> np.ndarray:
        """Avatar hand accelerations (N, 3), m/s^2."""
        return self._state(2)

    @property
    def goal(self) -> np.ndarray:
        """Where each row's current plan ends (N, 3), metres (the last target in
        "constant_horizon")."""
        return self._read_only(self._goal())

    def time_left(self) -> float:
        """Seconds left of the current plan ("feedback" mode) after the last update; 0 if it
        has ended or none started."""
        if self._t is None:
            return 0.0
        return max(0.0, self._plan_end - self._t)

    # --- update -----------------------------------------------------------------------------

    def update(self, t: float, target: np.ndarray) -> np.ndarray:
        """Advance every row to time ``t`` (s, on the same clock as every other call) toward
        ``target`` (N, 3) metres, the participants' hand positions sampled at ``t``.

        Returns the new positions (N, 3), a read-only view valid until the next call.
        """
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"update: t must be a finite time in seconds, got {t}")
        target = np.asarray(target, dtype=float)
        if target.shape != (self._n, 3):
            raise InputError(f"update: target must have shape ({self._n}, 3), got {target.shape}")
        if not all_finite(target):
            seen = np.isfinite(target).all(axis=1, keepdims=True)
            target = np.where(seen, target, self._goal())
        last = self._view("last_target")
        if self._unseen:
            fresh = ~np.isfinite(last[:, 0])
            last[fresh] = target[fresh]
            self._unseen = False
        t_prev = t if self._t is None else self._t
        if self._t is None:
            self._k = math.ceil((t - self.epoch_s) / self.period_s - 1e-9)
        if t < t_prev:
            raise InputError(f"update: time went backwards from {t_prev} to {t}")
        if self.mode == "constant_horizon":
            self._step_constant_horizon(t - t_prev, target)
        else:
            self._step_schedule(t_prev, t, target)
        np.copyto(last, target)
        self._t = t
        return self.position

    def _step_schedule(self, t_prev: float, t: float, target: np.ndarray) -> None:
        """Advance to ``t``, starting a plan at every schedule instant in (t_prev, t] (or at
        t_prev itself on the first update); frames are split at the instants."""
        now = t_prev
        while (instant := self.epoch_s + self._k * self.period_s) <= t:
            if self.mode == "feedback":
                self._advance_feedback(now, instant - now)
            w = (instant - t_prev) / (t - t_prev) if t > t_prev else 1.0
            last = self._view("last_target")
            aim = last + w * (target - last)
            self._start_plan(instant, aim)
            self._k += 1
            now = instant
        if self.mode == "feedback":
            self._advance_feedback(now, t - now)
        else:
            self._evaluate_superposition(t)

    def _start_plan(self, instant: float, aim: np.ndarray) -> None:
        if self.mode == "superposition":
            slot = self._k % self._slots
            sub = self._view("submovements")
            sub[-1] += sub[slot]
            sub[slot] = 0.0
            sub[slot] = aim - sub.sum(axis=0)
            self._starts[slot] = instant
        else:
            self._plan_start, self._plan_end = instant, instant + self.duration_s
            if self.max_speed is not None:
                state = self._view("state")
                durations = limited_durations(
                    state[0] - aim, state[1], state[2], self.duration_s, self.max_speed
                )
                self._view("duration")[:, 0] = durations
                self._slow = np.flatnonzero(durations > self.duration_s)
        self._set_goal(aim)

    def _apply(self, matrix: np.ndarray) -> None:
        """(p, v, a) <- ``matrix`` (3 x 5) @ (p, v, a, goal, goal change) for all rows at once."""
        state, scratch = self._rows["state"], self._rows["scratch"]
        _step_rows(matrix, state, scratch, self._n)
        self._rows["state"], self._rows["scratch"] = scratch, state

    def _advance_feedback(self, now: float, h: float) -> None:
        if h <= 0.0:
            return
        left = self._plan_end - now
        # No plan running (before the first, or after one ended): the hand stays at rest. The
        # exact step has arrived at (goal, 0, 0) already; the literal one stops where it is.
        if left <= 0.0:
            matrix = _HOLD_WITH_GOAL
        elif self.integrator == "exact":
            matrix = _exact_step(h, left) if left > h else _ARRIVED
        else:
            matrix = _with_goal(_step_matrix(self.integrator, h, left))
        self._apply(matrix)
        slow = self._slow
        if slow.size:  # rows with longer plans: the same exact step with their own time left
            time_left = self._plan_start + self._view("duration")[slow, 0] - now
            _feedback_rows(self._rows["scratch"], self._rows["state"], slow, time_left, h)

    def _evaluate_superposition(self, t: float) -> None:
        d = self.duration_s
        tau = (t - self._starts) / d
        coef = np.zeros((3, self._slots + 1))
        coef[:, :-1] = [profile(tau, 0), profile(tau, 1) / d, profile(tau, 2) / d**2]
        coef[0, -1] = 1.0
        n = self._n
        sub = self._rows["submovements"][:, :n]
        out = self._rows["state"][:3, :n]
        _matmul_blocks(coef, sub.reshape(self._slots + 1, -1), out.reshape(3, -1))

    def _step_constant_horizon(self, dt: float, target: np.ndarray) -> None:
        if dt > 0.0 and self.integrator == "exact":
            state = self._view("state")
            np.subtract(target, state[GOAL], out=state[GOAL_CHANGE])
            self._apply(_with_goal(horizon_transition(self.horizon_s, dt)))
            self._set_goal(target)
        else:
            self._set_goal(target)  # the literal update holds the frame's target
            if dt > 0.0:
                self._apply(_with_goal(_step_matrix("euler", dt, self.horizon_s)))


def step_response(
    step_m: float = 0.3,
    *,
    fps: float = 90.0,
    step_at_s: float = 0.201,
    length_s: float = 2.5,
    mode: str = "feedback",
    integrator: str = "exact",
) -> tuple[float, float]:
    """How a tracker follows a step of its target: one row at rest at 0, the target jumps to
    ``step_m`` metres along x at ``step_at_s`` seconds (by default just after a schedule instant,
    so the next plan starts almost a period later: the worst case), frames at ``fps``.

    Returns (settling time in seconds after the step until the hand stays within 1 % of the
    step for good, overshoot as a fraction of the step).
    """
    times = np.arange(0.0, length_s, 1.0 / fps)
    start, end = np.zeros((1, 3)), np.array([[step_m, 0.0, 0.0]])
    tracker = MinimumJerkTracker(start, mode=mode, integrator=integrator)
    x = np.array([tracker.update(t, end if t >= step_at_s else start)[0, 0] for t in times])
    outside = np.flatnonzero(np.abs(x - step_m) > 0.01 * abs(step_m))
    if outside.size and outside[-1] == len(times) - 1:
        return math.inf, float((x.max() - step_m) / step_m)
    settled = times[outside[-1] + 1] if outside.size else times[0]
    return float(settled - step_at_s), float((x.max() - step_m) / step_m)
