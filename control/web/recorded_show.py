"""A finished show read back for ``fanfive view``: what every copy did at every frame, as the
stage draws it.

Takes a ``live --record`` directory, a ``fanfive highfive --out`` directory or a ``fanfive
demo`` output directory (its ``highfive/``), and gives :class:`StageFrame` s at any time:

1. ``avatars.csv`` (beside it ``events.csv``) holds each copy's spot, facing and right hand at
   every frame the controller ran;
2. the body: the performer's pose solved from ``points.csv`` (the recording's, or the demo's
   one level up) as ``fanfive highfive`` solves it, each copy that pose re-rooted at its spot,
   turned to its facing, with its right arm re-solved to the recorded hand
   (:class:`~fanfive.control.controller.limbs.LimbPose`, as the live copies); without a points
   file, the rest pose of a 1.7 m skeleton;
3. participants' heads from ``participants.csv`` when the directory has one (a live
   recording), else a viewer 1.2 m in front of the copy at eye height.

Everything is read once; a frame is computed when asked (no state between calls).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.csv_columns import rows_by_column
from fanfive.capture.errors import InputError
from fanfive.capture.points import read_points_csv
from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.controller.interaction import CopyFrames, PerformerFrame
from fanfive.control.controller.limbs import ARM_BONES, ArmRig, LimbPose
from fanfive.control.outputs.avatars_file import AVATAR_COLUMNS, EVENT_COLUMNS
from fanfive.control.participants.file import read_participants_csv
from fanfive.pose.body.skeleton import BONE, Skeleton
from fanfive.pose.body.solve import solve_points

from .body import copy_joints, performer_joints
from .stage import StageFrame

DEFAULT_HEIGHT_M = 1.7
"""The performer's height when no points file tells it."""
FLASH_S = 0.3
"""How long a copy shows a contact event (seconds)."""
EYE_HEIGHT_M = 1.6
VIEWING_DISTANCE_M = 1.2
"""Where a participant without a recorded head watches from, in front of their copy."""
_NUMBERS = [c for c in AVATAR_COLUMNS if c not in ("t", "participant", "interaction")]
_SHOULDER = BONE[ARM_BONES["right_arm"][0]]


@dataclass(frozen=True)
class _Performer:
    """The performer at each points sample: times (T,) and frames."""

    t: np.ndarray
    frames: list[PerformerFrame]

    def at(self, t: float) -> PerformerFrame:
        k = int(np.clip(np.searchsorted(self.t, t + 1e-9) - 1, 0, len(self.t) - 1))
        return self.frames[k]


def find_avatars(directory: Path) -> Path:
    """The ``avatars.csv`` of a show directory (its own, or a demo's ``highfive/``)."""
    if not directory.is_dir():
        raise InputError(f"{directory}: not a directory")
    for candidate in (directory / "avatars.csv", directory / "highfive" / "avatars.csv"):
        if candidate.is_file():
            return candidate
    raise InputError(
        f"{directory}: no avatars.csv (give a live --record, highfive --out or demo directory)"
    )


class RecordedShow:
    """The copies of a finished show (see the module docstring).

    Attributes:
        directory: what was given.
        times: (T,) the frames' times, seconds, increasing.
        ids: every participant seen, in order of first appearance.
        event_t, event_ids: every contact event's time and participant.
    """

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        avatars = find_avatars(self.directory)
        self._read_avatars(avatars)
        self._read_events(avatars.parent / "events.csv")
        self._performer, skeleton = self._solve(avatars)
        self._rig = ArmRig.of(skeleton, "right_arm")
        heads = self.directory / "participants.csv"
        self._participants = read_participants_csv(heads) if heads.is_file() else None

    def _read_avatars(self, path: Path) -> None:
        t, ids, values = [], [], []
        for line, fields in rows_by_column(path, AVATAR_COLUMNS[:-1], "avatars file"):
            try:
                t.append(float(fields[0]))
                values.append([float(v) for v in fields[2:]])
            except ValueError:
                raise InputError(f"{path}:{line}: not a number") from None
            ids.append(fields[1])
        if not t:
            raise InputError(f"{path}: no rows")
        self._t = np.array(t)
        if np.any(np.diff(self._t) < 0):
            raise InputError(f"{path}: times go backwards")
        self._rows = np.array(values)
        self._row_ids = np.array(ids, dtype=object)
        self.times, self._start = np.unique(self._t, return_index=True)
        self._end = np.append(self._start[1:], len(self._t))
        self.ids = tuple(dict.fromkeys(ids))

    def _read_events(self, path: Path) -> None:
        t, ids = [], []
        if path.is_file():
            for line, fields in rows_by_column(path, EVENT_COLUMNS[:2], "events file"):
                try:
                    t.append(float(fields[0]))
                except ValueError:
                    raise InputError(f"{path}:{line}: not a number") from None
                ids.append(fields[1])
        self.event_t = np.array(t, dtype=float)
        self.event_ids = np.array(ids, dtype=object)

    def _solve(self, avatars: Path) -> tuple[_Performer, Skeleton]:
        for points in (avatars.parent / "points.csv", avatars.parent.parent / "points.csv"):
            if points.is_file():
                break
        else:
            skeleton = Skeleton.from_height(DEFAULT_HEIGHT_M)
            rest = skeleton.rest_positions()
            rest = rest - np.array([rest[0, 0], 0.0, rest[0, 2]])
            still = PerformerFrame(0.0, np.zeros(3), 0.0, np.full((6, 3), np.nan), rest)
            return _Performer(np.zeros(1), [still]), skeleton
        track = read_points_csv(points)
        if len(track) == 0:
            raise InputError(f"{points}: no performer samples")
        try:
            solved = solve_points(track)
        except InputError:  # nothing to calibrate from: the average adult
            solved = solve_points(track, DEFAULT_HEIGHT_M)
        skeleton, poses = solved.calibration.skeleton, solved.poses
        frames = [
            PerformerFrame.from_six_points(track[i], skeleton, poses[i]) for i in range(len(track))
        ]
        return _Performer(track.t, frames), skeleton

    def index(self, t: float) -> int:
        """The last frame at or before ``t`` (the first before the show's start)."""
        return int(np.clip(np.searchsorted(self.times, t + 1e-9) - 1, 0, len(self.times) - 1))

    def copies(self, k: int) -> CopyPoses:
        """Every copy at frame ``k``, as the live controller gave them."""
        rows = self._rows[self._start[k] : self._end[k]]
        col = {name: i for i, name in enumerate(_NUMBERS)}

        def take(*names: str) -> np.ndarray:
            return rows[:, [col[n] for n in names]]

        roots, yaw = take("root_x", "root_y", "root_z"), rows[:, col["body_yaw"]]
        frames = CopyFrames(roots, yaw)
        performer = self._performer.at(float(self.times[k]))
        target = frames.to_local(take("target_x", "target_y", "target_z"))
        hand = frames.to_local(take("right_hand_x", "right_hand_y", "right_hand_z"))
        arm = LimbPose(self._rig, frames, performer.joints[_SHOULDER], target, hand)
        ids = tuple(self._row_ids[self._start[k] : self._end[k]])
        head = rows[:, col["head_yaw"]], rows[:, col["head_pitch"]]
        limbs = {"right_arm": arm}
        return CopyPoses(float(self.times[k]), ids, roots, yaw, *head, limbs, performer)

    def frame(self, t: float) -> StageFrame:
        """What the stage shows at ``t`` (seconds): the frame at or before it."""
        k = self.index(t)
        copies = self.copies(k)
        rows = self._rows[self._start[k] : self._end[k]]
        col = _NUMBERS.index("participant_hand_x")
        now = float(self.times[k])
        recent = (self.event_t <= now) & (self.event_t > now - FLASH_S)
        flashing = np.isin(np.array(copies.ids, dtype=object), self.event_ids[recent])
        done = self.contacts(now)
        return StageFrame(
            now,
            copies.ids,
            copy_joints(copies),
            rows[:, col : col + 3],
            f"High-fives so far: {done}.",
            flashing,
            performer_joints(copies.performer),
        )

    def contacts(self, t: float, pid: str | None = None) -> int:
        """Contact events up to ``t`` (seconds) of ``pid``, or of everyone."""
        mine = self.event_t <= t
        if pid is not None:
            mine &= self.event_ids == pid
        return int(np.count_nonzero(mine))

    def heads(self, t: float, ids: tuple[str, ...]) -> np.ndarray:
        """(N, 3) the heads of ``ids`` (present at ``t``) at ``t``, world frame: recorded, else
        in front of each one's copy at eye height."""
        out = np.full((len(ids), 3), np.nan)
        if self._participants is not None:
            sample = self._participants.sample(t)
            where = {pid: i for i, pid in enumerate(sample.ids)}
            for k, pid in enumerate(ids):
                if pid in where:
                    out[k] = sample.head[where[pid]]
        missing = ~np.all(np.isfinite(out), axis=1)
        if missing.any():
            k = self.index(t)
            copies = self.copies(k)
            rows = [copies.ids.index(pid) for pid in np.array(ids, dtype=object)[missing]]
            yaw = copies.body_yaw[rows]
            forward = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=1)
            root = copies.roots[rows] * np.array([1.0, 0.0, 1.0])
            out[missing] = root + VIEWING_DISTANCE_M * forward + [0.0, EYE_HEIGHT_M, 0.0]
        return out
