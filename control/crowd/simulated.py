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

from fanfive.capture.errors import InputError
from fanfive.control.controller.interaction import rotate_yaw
from fanfive.control.controller.minimum_jerk import point_to_point
from fanfive.control.controller.placement import grid_slots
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


class SimulatedCrowd:
    """``n`` simulated participants (ids ``p000000``, ``p000001``, ...).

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
        self.yaw = np.arctan2(stage[0] - x, stage[1] - z)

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
        self.ids = tuple(f"p{i:06d}" for i in range(self.n))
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
        """Heads and right hands of the participants present at ``t`` (seconds)."""
        present = (self.join_t <= t) & (t < self.leave_t)
        k = np.flatnonzero(present)
        h = self.height[k]
        since = t - self.phase[k]
        cycle = np.floor(since / self.period[k])
        u = since - cycle * self.period[k]

        def r(salt: int) -> np.ndarray:
            return _hash_uniform(self.seed, k, cycle, salt)

        # Body frame: x right, y up, z forward.
        rest = np.stack([0.2 * np.ones_like(h), 0.48 * h, 0.06 * np.ones_like(h)], axis=1)
        aim = np.stack(
            [
                0.02 + 0.16 * r(20),
                0.78 * h + 0.1 + 0.15 * r(21),
                REACH_FORWARD_M - 0.05 + 0.1 * r(22),
            ],
            axis=1,
        )
        kinds = None if self.interaction is None else self.interaction[k]
        if kinds is not None:
            shake = kinds == INTERACTION_KINDS.index("handshake")
            aim[shake, 1] = (0.55 + 0.1 * r(21)[shake]) * h[shake]
            aim[shake, 2] = HANDSHAKE_FORWARD_M
            still = ~shake & (kinds != INTERACTION_KINDS.index("high_five"))
            aim[still] = rest[still]
        reach, hold, back = self.reach_s[k], self.hold_s[k], self.return_s[k]
        out = point_to_point(rest, aim, 1.0, (u / reach)[:, None])
        ret = point_to_point(aim, rest, 1.0, ((u - reach - hold) / back)[:, None])
        hand = np.where((u < reach + hold)[:, None], out, ret)
        lean = np.clip(np.minimum(u / reach, (reach + hold + back - u) / back), 0.0, 1.0)
        w = self.sway[k] * t + self.phase[k, None]
        head = np.stack(
            [0.03 * np.sin(w[:, 0]), h - 0.1 + 0.015 * np.sin(w[:, 1]), 0.02 * np.sin(w[:, 2])],
            axis=1,
        )
        head[:, 2] += 0.06 * lean
        if kinds is not None:
            step = STEP_IN_M * lean * still
            head[:, 2] += step
            hand[:, 2] += step
        c, s = np.cos(self.yaw[k]), np.sin(self.yaw[k])
        base = self.stand[k]
        return ParticipantsSample(
            t,
            self._ids_of(present),
            base + rotate_yaw(head, c, s),
            base + rotate_yaw(hand, c, s),
            interaction=kinds,
        )
