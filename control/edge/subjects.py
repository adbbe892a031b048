"""The NATS names every part of a deployment agrees on: subjects, key-value buckets, users.

- :data:`PERFORMER_FRAMES`: one :mod:`~.wire` frame per processed performer frame, published
  by the capture process only (core NATS: no history, every edge subscribed gets each frame).
- :data:`STAGE_BUCKET`: the performer's calibrated skeleton (key :data:`CALIBRATION_KEY`, the
  calibration file's JSON), written by the capture process, read by the edges, so an edge that
  starts late has it.
- :data:`BOOTHS_BUCKET`: which participant holds which booth (:mod:`~.booths`), written by the
  edges.
- ``fanfive.edge.<user>.>``: each edge's own subjects (its status once a second,
  :func:`edge_status_subject`).

Users of a deployment (:mod:`~.broker` writes their credentials): ``admin`` (the broker
command itself: creates the buckets), ``capture`` and ``edge-1`` ... ``edge-N``. Each user's
replies come on its own inbox prefix (:func:`inbox_prefix`), so no user can read another's.
"""

from __future__ import annotations

PERFORMER_SUBJECTS = "fanfive.performer.>"
PERFORMER_FRAMES = "fanfive.performer.frame"
STAGE_BUCKET = "fanfive_stage"
CALIBRATION_KEY = "calibration"
BOOTHS_BUCKET = "fanfive_booths"
ADMIN_USER = "admin"
CAPTURE_USER = "capture"
EDGE_USER_PREFIX = "edge-"


def edge_user(k: int) -> str:
    """The user name of edge ``k`` (1-based)."""
    return f"{EDGE_USER_PREFIX}{k}"


def edge_subjects(user: str) -> str:
    """The subjects edge ``user`` alone may publish on."""
    return f"fanfive.edge.{user}.>"


def edge_status_subject(user: str) -> str:
    return f"fanfive.edge.{user}.status"


def inbox_prefix(user: str) -> str:
    """Where ``user``'s request replies arrive (its own, so no other user can subscribe)."""
    return f"_INBOX.{user}"
