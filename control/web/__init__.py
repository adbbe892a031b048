"""fanfive.control.web: browser participants (``fanfive live ... --web``).

Takes the show's avatar copies (:class:`~fanfive.control.controller.copy_poses.CopyPoses`) and
gives participants in: every browser tab that joins is a participant whose head is its camera
and whose right hand is a handle it drags, fed into the same participant table as OSC
participants. The page is served by viser in a process of its own, so serving browsers never
competes with tracking for the show's interpreter.
"""
