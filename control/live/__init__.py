"""fanfive.control.live — the real-time show: capture, track, IK, controller, outputs.

Takes: :class:`~fanfive.control.live.session.SessionSettings` (``session.toml`` and the command
line). Gives: a running show (:func:`~fanfive.control.live.show.run_show`) and its recording,
replayable (:func:`~fanfive.control.live.show.replay_recording`). Parts: ``loop`` (capture and
processing threads, latest-frame hand-over), ``pipeline`` (one frame's work), ``outputs`` (the
show's outputs from settings), ``recording``, ``latency``.
"""
