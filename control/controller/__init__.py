"""fanfive.control.controller — the per-participant maths: one avatar copy per participant.

Takes: the performer's six points and solved pose, a
:class:`~fanfive.control.participants.table.ParticipantsSample`. Gives:
:class:`~fanfive.control.controller.copy_poses.CopyPoses` (every copy's root, yaw, head, limbs;
world frame) and :class:`~fanfive.control.controller.contact.ContactEvents`, from
:class:`~fanfive.control.controller.copies_controller.CopiesController`. Parts: ``placement``,
``orientation``, ``interaction`` (the plug-in interfaces), ``chosen`` (each participant's
choice), the interactions ``high_five``, ``handshake``, ``shoulder_tap``, ``head_pat`` (the last
three share ``reaching``), ``performer_motion`` (the triggers), ``participant_body`` (shoulders,
head top), ``minimum_jerk`` (speed-limited), ``limbs`` (two-bone re-solving), ``contact`` and
``episodes`` (events). No wire format, camera or model library here.
"""
