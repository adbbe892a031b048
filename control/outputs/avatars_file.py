"""``avatars.csv`` and ``events.csv``: what every avatar copy did, frame by frame.

``avatars.csv``: ``t,participant,root_x,root_y,root_z,body_yaw,right_hand_x,right_hand_y,
right_hand_z`` then ``target_x,target_y,target_z,head_yaw,head_pitch,participant_hand_x,
participant_hand_y,participant_hand_z,interaction``: one row per copy per frame; metres and
radians, world frame; ``right_hand`` is where the copy's wrist got to, ``target`` where the
interaction asked for it, ``head_yaw`` relative to the body, ``interaction`` what the copy's
right hand is doing (``high_five``, ``handshake``, ``shoulder_tap``, ``head_pat``).

``events.csv``: ``t,participant,kind,speed,end,count``: the contact or the start of the
episode (seconds), who, ``highfive``/``handshake``/``shoulder_tap``/``head_pat``, the closing
speed at (first) contact (m/s), when the episode ended (seconds; ``t`` for a high-five; a
handshake's grip lasts ``end - t``), and its count (taps, strokes; 1 for a high-five and a
handshake). Rows come in the order events are known: a high-five at once, an episode once it
has ended.

Both are flushed after every frame, so a show stopped at any moment keeps what it did.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fanfive.control.controller.contact import ContactEvents
from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.participants.table import INTERACTION_KINDS as KINDS

AVATAR_COLUMNS: tuple[str, ...] = (
    "t",
    "participant",
    "root_x",
    "root_y",
    "root_z",
    "body_yaw",
    "right_hand_x",
    "right_hand_y",
    "right_hand_z",
    "target_x",
    "target_y",
    "target_z",
    "head_yaw",
    "head_pitch",
    "participant_hand_x",
    "participant_hand_y",
    "participant_hand_z",
    "interaction",
)
EVENT_COLUMNS: tuple[str, ...] = ("t", "participant", "kind", "speed", "end", "count")


class AvatarsWriter:
    """Writes ``avatars.csv`` and ``events.csv`` into ``out_dir``."""

    def __init__(self, out_dir: str | Path) -> None:
        out = Path(out_dir)
        self.avatars_csv, self.events_csv = out / "avatars.csv", out / "events.csv"
        self._af = self.avatars_csv.open("w", newline="")
        self._ef = self.events_csv.open("w", newline="")
        self._aw, self._ew = csv.writer(self._af), csv.writer(self._ef)
        self._aw.writerow(AVATAR_COLUMNS)
        self._ew.writerow(EVENT_COLUMNS)

    def write(
        self, copies: CopyPoses, participant_hands: np.ndarray, events: ContactEvents
    ) -> None:
        """One frame: every copy (rows in ``copies.ids`` order, ``participant_hands`` (N, 3) in
        the same order) and the frame's events."""
        if len(copies):
            values = np.column_stack(
                [
                    copies.roots,
                    copies.body_yaw,
                    copies.right_hand,
                    copies.right_hand_target,
                    copies.head_yaw,
                    copies.head_pitch,
                    participant_hands,
                ]
            )
            t = repr(copies.t)
            text = [[f"{v:.6f}" for v in row] for row in values.tolist()]
            codes = copies.interaction
            kinds = [""] * len(copies) if codes is None else [KINDS[c] for c in codes.tolist()]
            self._aw.writerows(
                [t, pid, *row, kind] for pid, row, kind in zip(copies.ids, text, kinds, strict=True)
            )
        self.write_events(events)

    def write_events(self, events: ContactEvents) -> None:
        """Events alone (those a run's end closed), flushed."""
        if len(events):
            # A frame's events in the order they ended (the file is in the order events became
            # known: an episode once its gap has passed after its end).
            order = np.argsort(events.end, kind="stable").tolist()
            self._ew.writerows(
                [repr(float(events.t[k])), events.participant[k], events.kind[k],
                 f"{float(events.speed[k]):.6g}", repr(float(events.end[k])),
                 int(events.count[k])]
                for k in order
            )  # fmt: skip
        self._af.flush()
        self._ef.flush()

    def close(self) -> None:
        self._af.close()
        self._ef.close()

    def __enter__(self) -> AvatarsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
