"""fanfive.control.controller — the per-participant maths: one avatar copy per participant.

Takes: the performer's six points and solved pose, a
:class:`~fanfive.control.participants.table.ParticipantsSample`. Gives:
:class:`~fanfive.control.controller.copy_poses.CopyPoses` (every copy's root, yaw, head, limbs;
world frame) and :class:`~fanfive.control.controller.contact.ContactEvents`, from
:class:`~fanfive.control.controller.copies_controller.CopiesController`. Parts: ``placement``,
``orientation``, ``interaction`` (the plug-in interface), ``high_five``, ``minimum_jerk``,
``limbs`` (two-bone re-solving), ``contact``. No wire format, camera or model library here.
"""
