"""A simulated crowd (``--crowd N``): N participants standing on a grid facing a stage point,
each reaching their right hand out for a high-five now and then, with human-like motion.

Each participant repeats a cycle of their own period (3-5 s) and phase: a pause with the hand
low at the side, a minimum-jerk reach (Flash & Hogan 1985; 0.6-0.9 s) to a point about 0.45 m in
front of the right shoulder (a new point each cycle), a short hold, a minimum-jerk return.
The head sways a few centimetres and leans in while reaching. Heights are 1.55-1.85 m. With
``churn`` participants join in the first seconds and leave after a random stay.

With a ``mix`` (``--mix high_five=0.5,handshake=0.3,...``, :func:`parse_mix`) each member chooses
one interaction for the whole show, drawn with those weights, and sends it with every sample:
high-fivers reach high as above, handshakers offer their hand at waist-to-chest height (0.55-
0.65 of their height, 0.35 m out), members waiting for a shoulder tap or a head pat keep their
hand low at their side and step :data:`STEP_IN_M` toward the stage instead of reaching (a copy
0.8 m away is out of arm's reach of a shoulder or a head; one 0.45 m away is not).

Everything is a pure function of (seed, t): the same seed gives the same crowd at any frame
rate, and sampling times may come in any order. Positions are metres, world frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fanfive.capture.errors import InputError
from fanfive.control.controller.angles import sin_cos
from fanfive.control.controller.placement import DEFAULT_IN_FRONT_DISTANCE_M, grid_slots
from fanfive.control.participants.table import (
    INTERACTION_KINDS,
    ParticipantsSample,
    interaction_code,
)

CROWD_SPACING_M = 2.0
"""Grid spacing between standing participants."""
CROWD_FRONT_M = 3.0
"""Distance from the stage point to the crowd's first row."""
REACH_FORWARD_M = 0.45
"""How far in front of the body a reaching hand goes (about an arm's length, elbow bent)."""

STEP_IN_M = 0.35
"""How far a member waiting for a shoulder tap or a head pat steps toward the stage."""
HANDSHAKE_FORWARD_M = 0.35
"""How far in front of the body a handshaker offers their hand."""

_M64 = np.uint64(0xFFFFFFFFFFFFFFFF)


def _hash_uniform(seed: int, member: np.ndarray, cycle: np.ndarray, salt: int) -> np.ndarray:
    """Uniform [0, 1) numbers from (seed, member, cycle, salt): splitmix64, vectorised."""
    with np.errstate(over="ignore"):
        z = (
            np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
            + member.astype(np.uint64) * np.uint64(0xBF58476D1CE4E5B9)
            + cycle.astype(np.int64).astype(np.uint64) * np.uint64(0x94D049BB133111EB)
            + np.uint64(salt) * np.uint64(0xD6E8FEB86659FD93)
        ) & _M64
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(float) / float(1 << 53)


def parse_mix(text: str) -> dict[str, float]:
    """``"high_five=0.5,handshake=0.3"`` -> {kind: weight}; weights >= 0, not all 0 (they are
    normalised). An :class:`InputError` naming ``--mix`` otherwise."""
    mix: dict[str, float] = {}
    for part in text.split(","):
        name, eq, weight = part.partition("=")
        name = name.strip()
        if not eq:
            raise InputError(f"--mix {text!r}: expected KIND=WEIGHT[,KIND=WEIGHT...]")
        interaction_code(name, "--mix: interaction")
        try:
            w = float(weight)
        except ValueError:
            raise InputError(f"--mix: weight of {name} is not a number: {weight!r}") from None
        if not (w >= 0 and math.isfinite(w)):
            raise InputError(f"--mix: weight of {name} must be >= 0, got {weight!r}")
        if name in mix:
            raise InputError(f"--mix: {name} given twice")
        mix[name] = w
    if not sum(mix.values()) > 0:
        raise InputError(f"--mix {text!r}: the weights add up to 0")
    return mix


def crowd_ids(n: int) -> tuple[str, ...]:
    """The ids of a crowd of ``n``: ``p000000``, ``p000001``, ..."""
    return tuple(f"p{i:06d}" for i in range(n))


def _behind(booths: np.ndarray, stage: tuple[float, float], distance: float, n: int) -> np.ndarray:
    """(n, 3) floor points ``distance`` metres behind each booth, seen from ``stage`` (x, z); a
    booth on the stage point itself has its member on its +z side."""
    if booths.shape != (n, 3):
        raise InputError(f"crowd booths: expected shape ({n}, 3), got {booths.shape}")
    if not distance > 0:
        raise InputError(f"crowd distance from its booths must be > 0, got {distance}")
    away = booths[:, [0, 2]] - np.asarray(stage, dtype=float)
    norm = np.hypot(away[:, 0], away[:, 1])
    away = np.where((norm > 1e-9)[:, None], away / np.maximum(norm, 1e-9)[:, None], [0.0, 1.0])
    return np.column_stack(
        [booths[:, 0] + distance * away[:, 0], np.zeros(n), booths[:, 2] + distance * away[:, 1]]
    )


class SimulatedCrowd:
    """``n`` simulated participants (ids ``p000000``, ``p000001``, ...), on a grid before the
    ``stage`` point (x, z), or, given ``booths`` (n, 3), each standing ``distance`` metres
    behind their own booth (away from the stage point, facing it and the booth), as
    participants in social VR stand before the copy they were given (``fanfive edge``: the
    booths the stage gave them).

    Attributes (all (n, ...) arrays): ``stand`` floor points (n, 3), ``yaw`` facing (n,),
    ``height`` (n,), ``join_t`` and ``leave_t`` (n,) seconds, ``interaction`` (n,) int8 indices
    into :data:`~fanfive.control.participants.table.INTERACTION_KINDS` (``None`` without a mix).
    """

    def __init__(
        self,
        n: int,
        seed: int = 0,
        *,
        stage: tuple[float, float] = (0.0, 0.0),
        spacing: float = CROWD_SPACING_M,
        churn: bool = False,
        mix: dict[str, float] | None = None,
        booths: np.ndarray | None = None,
        distance: float = DEFAULT_IN_FRONT_DISTANCE_M,
    ) -> None:
        if n < 1:
            raise InputError(f"--crowd {n}: need at least one participant")
        if not spacing > 0:
            raise InputError(f"crowd spacing must be > 0, got {spacing}")
        self.n, self.seed = int(n), int(seed)
        k = np.arange(self.n)
        zero = np.zeros(self.n, dtype=np.int64)
        cols = math.ceil(math.sqrt(self.n))
        x = stage[0] + (k % cols - (cols - 1) / 2) * spacing
        z = stage[1] + CROWD_FRONT_M + (k // cols) * spacing
        self.stand = np.stack([x, np.zeros(self.n), z], axis=1)
        if booths is not None:
            self.stand = _behind(np.asarray(booths, dtype=float), stage, distance, self.n)
        self.yaw = np.arctan2(stage[0] - self.stand[:, 0], stage[1] - self.stand[:, 2])

        def u(salt: int) -> np.ndarray:
            return _hash_uniform(self.seed, k, zero, salt)

        self.height = 1.55 + 0.30 * u(1)
        self.period = 3.0 + 2.0 * u(2)
        self.phase = self.period * u(3)
        self.reach_s = 0.6 + 0.3 * u(4)
        self.hold_s = 0.15 + 0.3 * u(5)
        self.return_s = 0.6 + 0.3 * u(6)
        self.sway = 2 * math.pi * np.stack([0.15 + 0.2 * u(7), 0.1 + 0.2 * u(8), u(9)], axis=1)
        if churn:
            self.join_t = 2.0 * u(10)
            self.leave_t = self.join_t + 3.0 + 6.0 * u(11)
        else:
            self.join_t = np.zeros(self.n)
            self.leave_t = np.full(self.n, np.inf)
        self.interaction: np.ndarray | None = None
        if mix:
            codes = np.array([interaction_code(k, "--mix: interaction") for k in mix])
            weights = np.array(list(mix.values()), dtype=float)
            edges = np.cumsum(weights / weights.sum())
            pick = np.minimum(np.searchsorted(edges, u(12), side="right"), len(codes) - 1)
            self.interaction = codes[pick].astype(np.int8)
        self.ids = crowd_ids(self.n)
        kinds = np.full(self.n, _NO_KIND, dtype=float)
        if self.interaction is not None:
            kinds[:] = self.interaction
        # One row a field, one column a member (the kernel reads each field contiguously), in
        # the order :func:`_sample_rows` documents for its ``members``.
        fields = [self.height, self.period, self.phase, self.reach_s, self.hold_s,
                  self.return_s, self.sway.T, self.stand.T, np.cos(self.yaw), np.sin(self.yaw),
                  kinds]  # fmt: skip
        self._columns = np.ascontiguousarray(np.vstack(fields))
        # The largest sway angle at t is below this plus the fastest rate times |t|.
        self._sway_from = float(self.phase.max())
        self._sway_rate = float(self.sway.max())
        none = np.zeros((0, 3))  # the kernel loaded (or compiled) now, not in a show's frame
        _sample_rows(0.0, self.seed, _EVERY_MEMBER, self._columns, False, none, none)
        self._present: np.ndarray | None = None
        self._present_ids: tuple[str, ...] = ()

    def booth_slots(self, spacing: float, distance: float) -> np.ndarray:
        """(n, 3) booth floor points, one ``distance`` metres in front of each member's grid
        spot (toward the stage), ``spacing`` metres apart; metres, world frame."""
        cols = math.ceil(math.sqrt(self.n))
        return grid_slots(self.n, spacing, (0.0, CROWD_FRONT_M - distance), columns=cols)

    def _ids_of(self, present: np.ndarray) -> tuple[str, ...]:
        if self._present is None or not np.array_equal(present, self._present):
            self._present = present
            self._present_ids = tuple(self.ids[i] for i in np.flatnonzero(present))
        return self._present_ids

    def sample(self, t: float) -> ParticipantsSample:
        """Heads and right hands of the participants present at ``t`` (seconds): one compiled
        pass over them (:func:`_sample_rows`; 25,000: 0.43 ms, against 0.9 ms with a branch
        per member, 16 ms as numpy array passes)."""
        present = (self.join_t <= t) & (t < self.leave_t)
        k = np.flatnonzero(present)
        head, hand = np.empty((len(k), 3)), np.empty((len(k), 3))
        libm = self._sway_from + self._sway_rate * abs(t) >= LIBM_SINE_FROM_RAD
        rows = _EVERY_MEMBER if len(k) == self.n else k
        _sample_rows(float(t), self.seed, rows, self._columns, libm, head, hand)
        return ParticipantsSample(
            t,
            self._ids_of(present),
            head,
            hand,
            interaction=None if self.interaction is None else self.interaction[k],
        )


_SHAKE, _HIGH_FIVE = INTERACTION_KINDS.index("handshake"), INTERACTION_KINDS.index("high_five")
_NO_KIND = -1
"""A member's kind in the kernel when the crowd has no mix: every one reaches high."""
LIBM_SINE_FROM_RAD = 1e5
"""Sway angles from here on take libm's sine: the controller's vectorised
:func:`~fanfive.control.controller.angles.sin_cos` is accurate to about 1e5 rad (a show's first
4.4 hours for the fastest sway, 1 turn a second)."""


@njit(inline="always")
def _unit_hash(seed: int, member: int, cycle: int, salt: int) -> float:
    """:func:`_hash_uniform` of one (member, cycle, salt): the same splitmix64 bits."""
    z = (
        np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
        + np.uint64(member) * np.uint64(0xBF58476D1CE4E5B9)
        + np.uint64(cycle) * np.uint64(0x94D049BB133111EB)
        + np.uint64(salt) * np.uint64(0xD6E8FEB86659FD93)
    )
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) / 9007199254740992.0  # 2**53


@njit(inline="always")
def _min_jerk(x0: float, xf: float, tau: float) -> float:
    """:func:`~fanfive.control.controller.minimum_jerk.point_to_point` of one coordinate at
    ``tau`` (fraction of the move, clipped to [0, 1])."""
    u = min(max(tau, 0.0), 1.0)
    return x0 + (xf - x0) * (u**3 * (10.0 + u * (-15.0 + 6.0 * u)))


_EVERY_MEMBER = np.zeros(0, dtype=np.intp)
"""The members a pass serves when every member is present (:func:`_sample_rows`)."""


@njit(inline="always", error_model="numpy")
def _sway_sine(angle: float, libm: bool) -> float:
    """sin(``angle``): the controller's branch-free
    :func:`~fanfive.control.controller.angles.sin_cos` (a pass of them vectorises), libm's
    from :data:`LIBM_SINE_FROM_RAD` on when ``libm``."""
    if libm and abs(angle) >= LIBM_SINE_FROM_RAD:
        return math.sin(angle)
    return sin_cos(angle)[0]


@njit(inline="always", error_model="numpy")
def _member(
    t: float, seed: int, i: int, m: np.ndarray, libm: bool
) -> tuple[float, float, float, float, float, float]:
    """Member ``i``'s head and hand (x, y, z each) at ``t``, from its column of ``m``
    (:func:`_sample_rows`): every field loaded first, then the motion (:func:`_motion`)."""
    phase = m[2, i]
    return _motion(
        t, seed, i, m[0, i], m[1, i], phase, m[3, i], m[4, i], m[5, i], m[14, i],
        _sway_sine(m[6, i] * t + phase, libm), _sway_sine(m[7, i] * t + phase, libm),
        _sway_sine(m[8, i] * t + phase, libm), m[9, i], m[10, i], m[11, i], m[12, i], m[13, i],
    )  # fmt: skip


@njit(inline="always", error_model="numpy")
def _motion(
    t: float, seed: int, i: int, h: float, period: float, phase: float, reach: float,
    hold: float, back: float, kind: float, sway_x: float, sway_y: float, sway_z: float,
    sx: float, sy: float, sz: float, cos: float, sin: float,
) -> tuple[float, float, float, float, float, float]:  # fmt: skip
    """Member ``i``'s head and hand (x, y, z each), world frame, at ``t``: height ``h``, cycle
    ``period`` and ``phase``, ``reach``, ``hold`` and ``back`` (s), interaction ``kind``, the
    sines of its head's sway, floor point ``sx, sy, sz``, yaw's ``cos`` and ``sin``.
    Selects, not branches: a pass over every member vectorises."""
    since = t - phase
    c = math.floor(since / period)
    u = since - c * period
    # Body frame: x right, y up, z forward.
    rx, ry, rz = 0.2, 0.48 * h, 0.06
    high = _unit_hash(seed, i, c, 21)
    aim_x = 0.02 + 0.16 * _unit_hash(seed, i, c, 20)
    aim_y = 0.78 * h + 0.1 + 0.15 * high
    aim_z = REACH_FORWARD_M - 0.05 + 0.1 * _unit_hash(seed, i, c, 22)
    shake = kind == _SHAKE
    still = (kind != _NO_KIND) & (kind != _SHAKE) & (kind != _HIGH_FIVE)
    aim_y = (0.55 + 0.1 * high) * h if shake else aim_y
    aim_z = HANDSHAKE_FORWARD_M if shake else aim_z
    aim_x = rx if still else aim_x
    aim_y = ry if still else aim_y
    aim_z = rz if still else aim_z
    out = u < reach + hold  # reaching out (and holding), else coming back
    tau = u / reach if out else (u - reach - hold) / back
    x = _min_jerk(rx if out else aim_x, aim_x if out else rx, tau)
    y = _min_jerk(ry if out else aim_y, aim_y if out else ry, tau)
    z = _min_jerk(rz if out else aim_z, aim_z if out else rz, tau)
    lean = min(max(min(u / reach, (reach + hold + back - u) / back), 0.0), 1.0)
    hx = 0.03 * sway_x
    hy = h - 0.1 + 0.015 * sway_y
    hz = 0.02 * sway_z + 0.06 * lean
    step = STEP_IN_M * lean if still else 0.0
    hz = hz + step if still else hz
    z = z + step if still else z
    return (
        sx + (cos * hx + sin * hz),
        sy + hy,
        sz + (cos * hz - sin * hx),
        sx + (cos * x + sin * z),
        sy + y,
        sz + (cos * z - sin * x),
    )


@njit(cache=True, error_model="numpy", nogil=True)
def _sample_rows(t, seed, rows, members, libm, head, hand):
    """Each present member's head and hand at ``t`` (see :class:`SimulatedCrowd`), world frame,
    into ``head`` and ``hand`` (R, 3) for the members ``rows`` (R,), or every member
    (``rows`` :data:`_EVERY_MEMBER`). Without the GIL: an edge's NATS thread stamps a
    performer frame's arrival while its crowd is sampled.

    ``members`` (15, n), a column a member: height (m), period, phase, reach, hold and return
    (s), three sway rates (rad/s), floor point (3, m), cosine and sine of the yaw, interaction
    code (or :data:`_NO_KIND`). ``libm``: some sway angle may be past
    :data:`LIBM_SINE_FROM_RAD` (a scalar pass, libm's sine there)."""
    h, r = head.reshape(-1), hand.reshape(-1)
    every = rows.shape[0] == 0
    if every and not libm:  # the usual case: a pass that vectorises
        for i in range(head.shape[0]):
            h[3 * i], h[3 * i + 1], h[3 * i + 2], r[3 * i], r[3 * i + 1], r[3 * i + 2] = _member(
                t, seed, i, members, False
            )
        return
    for j in range(head.shape[0]):
        i = j if every else rows[j]
        h[3 * j], h[3 * j + 1], h[3 * j + 2], r[3 * j], r[3 * j + 1], r[3 * j + 2] = _member(
            t, seed, i, members, libm
        )
