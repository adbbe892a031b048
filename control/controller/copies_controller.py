"""The controller that runs every copy of the avatar, one per participant, per frame.

:class:`CopiesController` per frame: who is present (joins and leaves), where each copy stands
(:mod:`.placement`), which way it faces (:mod:`.orientation`), every interaction's limb targets
(:mod:`.interaction`; default :class:`~.chosen.ChosenInteractions`: the right hand does what
each participant chose, high-five by default), the limbs re-solved with
two-bone IK for all copies at once (:mod:`.limbs`), contact events. The rest of each copy's body
is the performer's pose re-rooted at the copy's spot and turned to its yaw. No Python loop per
participant anywhere in :meth:`CopiesController.update`. The compiled passes whose cost grows
with the crowd (the tracker's step, turning, the arm's reach, the speed guard, contacts, the
participants' hands into the copies' frames) release the GIL, so another thread of the process
(an edge's NATS receiver stamping a frame's arrival, the browser sender) runs while they do.
"""

from __future__ import annotations

from collections.abc import Sequence

from fanfive.capture.errors import InputError
from fanfive.capture.points import SixPoints
from fanfive.control.participants.table import (
    DEFAULT_CAPACITY,
    ParticipantsSample,
    ParticipantTable,
)
from fanfive.pose.body.skeleton import BONE, Skeleton, SkeletonPose

from .chosen import ChosenInteractions
from .contact import ContactEvents
from .copy_poses import CopyPoses, FrameOutput
from .interaction import (
    LIMBS,
    FrameContext,
    Interaction,
    ParticipantRows,
    PerformerFrame,
    rest_from_hips,
)
from .limbs import ARM_BONES, ArmRig, LimbPose, within_reach
from .orientation import OrientationController
from .placement import Placement


class PerformerUnseen(InputError):
    """No performer sample yet with the waist (or head) and the right hand seen."""


class CopiesController:
    """Runs every copy of the avatar, one per participant, per frame.

    Args:
        placement: where copies stand (:class:`~fanfive.control.controller.placement.BoothPlacement`
        or
            :class:`~fanfive.control.controller.placement.InFrontPlacement`).
        skeleton: the performer's skeleton (bone lengths for the re-solved limbs, and the body
            when no solved pose is given).
        interactions: the interactions, each driving its own limb (default: one
            :class:`~fanfive.control.controller.chosen.ChosenInteractions`).
        orientation: body and head turning (default limits).
        capacity: most participants present at once.
    """

    def __init__(
        self,
        placement: Placement,
        skeleton: Skeleton,
        interactions: Sequence[Interaction] | None = None,
        orientation: OrientationController | None = None,
        capacity: int = DEFAULT_CAPACITY,
    ) -> None:
        self.placement = placement
        self.skeleton = skeleton
        self.interactions = (
            tuple(interactions) if interactions is not None else (ChosenInteractions(),)
        )
        limbs = [i.limb for i in self.interactions]
        for limb in limbs:
            if limb not in LIMBS:
                raise InputError(f"interaction limb {limb!r}: expected one of {', '.join(LIMBS)}")
        if len(set(limbs)) != len(limbs):
            raise InputError(f"two interactions drive the same limb: {', '.join(limbs)}")
        self.orientation = orientation or OrientationController()
        self.table = ParticipantTable(capacity)
        self._rigs = {limb: ArmRig.of(skeleton, limb) for limb in limbs}
        self._rest_from_hips = rest_from_hips(skeleton)
        self.reset()

    def reset(self) -> None:
        """Forget every participant, the performer and the clock."""
        self.table.reset()
        self.placement.reset()
        self.orientation.reset()
        for interaction in self.interactions:
            interaction.reset()
        self._t: float | None = None
        self._performer: PerformerFrame | None = None

    def _performer_frame(
        self, sample: SixPoints, pose: SkeletonPose | None
    ) -> tuple[PerformerFrame, bool]:
        frame = PerformerFrame.from_six_points(sample, self.skeleton, pose, self._rest_from_hips)
        if frame.complete:
            self._performer = frame
            return frame, False
        if self._performer is None:
            raise PerformerUnseen(
                f"performer at t={sample.t}: waist (or head) and right hand not seen yet"
            )
        return self._performer, True

    def update(
        self,
        t: float,
        performer: SixPoints,
        participants: ParticipantsSample,
        pose: SkeletonPose | None = None,
    ) -> FrameOutput:
        """Advance every copy to time ``t`` (seconds).

        ``performer``: the six points now (world frame); ``pose``: the performer's solved
        skeleton pose now, if the pipeline has one (otherwise the skeleton's rest pose stands
        at the waist for the body); ``participants``: who is present and where, now.
        Raises :class:`PerformerUnseen` until a performer sample shows the waist (or head) and
        the right hand; later gaps reuse the last complete sample (``performer_stale``).
        """
        t = float(t)
        if self._t is not None and t < self._t:
            raise InputError(f"controller: time went backwards from {self._t} to {t}")
        spots = self.placement.capacity
        if spots is not None and len(participants.ids) > spots:
            # Refused before anything changes: the frame fails, the next one is served.
            raise InputError(
                f"booths: {len(participants.ids)} participants present but only {spots} booths"
            )
        perf, stale = self._performer_frame(performer, pose)
        dt = 0.0 if self._t is None else t - self._t
        self._t = t
        change = self.table.sync(participants.ids)
        table = self.table
        head = table.in_row_order(participants.head)
        hand = table.in_row_order(participants.right_hand)
        head_offset = perf.joints[BONE["Head"]]
        if change is not None:
            k = change.n_joined
            new_heads = head[len(head) - k :]
            self.placement.apply(change, new_heads)
            self.orientation.apply(
                change, self.placement.roots[len(head) - k :], new_heads, head_offset
            )
        rows = ParticipantRows(
            head,
            hand,
            self.placement.roots,
            table.optional_in_row_order(participants.head_rotation),
            table.optional_in_row_order(participants.left_shoulder),
            table.optional_in_row_order(participants.right_shoulder),
            table.optional_in_row_order(participants.interaction),
        )
        gaze = None
        for interaction in self.interactions:
            if (gaze := interaction.look_at(rows)) is not None:
                break
        copies = self.orientation.update(dt, self.placement.roots, head, head_offset, gaze)
        ctx = FrameContext(t, dt, table.ids, perf, copies, head, hand, rows)
        limbs: dict[str, LimbPose] = {}
        events = []
        for interaction in self.interactions:
            if change is not None:
                interaction.apply(change, ctx)
            rig = self._rigs[interaction.limb]
            shoulder = perf.joints[BONE[ARM_BONES[rig.limb][0]]]
            target = interaction.targets(ctx)
            reached = within_reach(shoulder, target, rig.upper + rig.lower)
            limbs[interaction.limb] = LimbPose(rig, copies, shoulder, target, reached)
            events.append(interaction.events(ctx, reached))
        o = self.orientation
        chosen = None
        for interaction in self.interactions:
            if (chosen := interaction.row_interactions()) is not None:
                break
        out = CopyPoses(
            t,
            self.table.ids,
            copies.roots,
            copies.yaw,
            o.head_yaw,
            o.head_pitch,
            limbs,
            perf,
            stale,
            chosen,
        )
        return FrameOutput(out, ContactEvents.concat(events))

    def finish(self) -> ContactEvents:
        """Close every episode still open (a grip, a series of taps) at the last update's time:
        the end of a run. The controller can go on afterwards; those episodes are gone."""
        if self._t is None:
            return ContactEvents.none()
        return ContactEvents.concat([i.finish(self._t, self.table.ids) for i in self.interactions])
