"""The controller's passes that grow with the crowd run without the GIL: another thread of the
process (an edge's NATS receiver, the browser sender) runs while they do.

A helper thread counts, yielding the GIL after every step; with the interpreter's switch
interval set to a minute, the only way it can count while the main thread is inside a call is
that the call released the GIL (a compiled pass holding it would leave the count unchanged).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from fanfive.control.controller.contact import ContactDetector
from fanfive.control.controller.orientation import OrientationController
from fanfive.control.participants.table import Membership

N = 200_000


@pytest.fixture
def counter() -> Iterator[list[int]]:
    count = [0]
    running = threading.Event()
    running.set()

    def count_up() -> None:
        while running.is_set():
            count[0] += 1
            time.sleep(0)  # gives the GIL back at once

    old = sys.getswitchinterval()
    sys.setswitchinterval(60.0)
    thread = threading.Thread(target=count_up, daemon=True)
    thread.start()
    try:
        yield count
    finally:
        running.clear()
        thread.join()
        sys.setswitchinterval(old)


def _counted_during(count: list[int], call: Callable[[], object], calls: int = 300) -> int:
    """How far the helper counted inside ``call()``, called until it has counted or ``calls``
    times: on a loaded machine its thread may get no core during a few calls (in CI beside other
    work it counted 0 in 10), while a pass holding the GIL keeps it at 0 however often."""
    call()  # a first frame may differ (a detector's first one only records positions)
    during = 0
    for _ in range(calls):
        before = count[0]
        call()
        during += count[0] - before
        if during:
            break
    return during


def test_contacts_release_the_gil(counter: list[int]) -> None:
    rng = np.random.default_rng(0)
    detector = ContactDetector("highfive")
    ids = tuple(map(str, range(N)))
    detector.apply(Membership(np.zeros(0, dtype=bool), ids, np.arange(N)))
    hands = rng.normal(size=(N, 3))
    theirs = hands + np.array([5.0, 0.0, 0.0])  # no contact: the frame is the compiled pass alone
    frame = iter(range(1, 10**6))
    assert (
        _counted_during(counter, lambda: detector.update(next(frame) / 60, hands, theirs, ids)) > 0
    )


def test_turning_releases_the_gil(counter: list[int]) -> None:
    rng = np.random.default_rng(1)
    roots = np.c_[rng.uniform(-5, 5, N), np.zeros(N), rng.uniform(-5, 5, N)]
    heads = roots + np.c_[rng.normal(size=N), np.full(N, 1.6), 1.0 + rng.random(N)]
    orientation = OrientationController()
    joined = Membership(np.zeros(0, dtype=bool), tuple(map(str, range(N))), np.arange(N))
    orientation.apply(joined, roots, heads, np.array([0.0, 1.5, 0.0]))
    offset = np.array([0.0, 1.5, 0.05])
    assert _counted_during(counter, lambda: orientation.update(1 / 60, roots, heads, offset)) > 0


def test_every_pass_over_the_crowd_is_compiled_without_the_gil() -> None:
    """The per-frame passes whose cost grows with the crowd, as compiled: each with ``nogil``
    (the two tests above show what that flag does for two of them)."""
    from fanfive.control.controller import (
        contact,
        episodes,
        high_five,
        interaction,
        limbs,
        minimum_jerk,
        orientation,
        participant_body,
        reaching,
        rows,
        speed_limit,
    )

    passes = {
        "turning": orientation._turn,
        "contacts": contact._contacts,
        "touch episodes": episodes._advance,
        "the arm's reach": limbs._within_reach,
        "the tracker's step": minimum_jerk._step_rows,
        "the tracker's longer plans": minimum_jerk._feedback_rows,
        "the plans' durations": minimum_jerk._limited_durations,
        "into the copies' frames": interaction._to_local,
        "the plug-ins' aims": participant_body._aim_rows,
        "the reaches' goals": reaching._reach_goals,
        "the reaches' targets": reaching._reach_targets,
        "the speed guard": speed_limit._limit_rows,
        "the high-five's reach in depth": high_five._with_z,
        "back into the world": interaction._to_world,
        "finite checks": rows.all_finite,
        "rows taken": rows._take_rows,
        "rows copied": rows._copy_rows,
    }
    holding = [name for name, kernel in passes.items() if not kernel.targetoptions.get("nogil")]
    assert not holding, f"compiled holding the GIL: {holding}"
