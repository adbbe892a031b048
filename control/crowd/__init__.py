"""fanfive.control.crowd — a simulated audience for trying a show without anyone connected.

Gives: :class:`~fanfive.control.crowd.simulated.SimulatedCrowd` (``--crowd N``: a pure function
of seed and time to a :class:`~fanfive.control.participants.table.ParticipantsSample`) and the
booths in front of its members.
"""
