"""fanfive.control.serving — participant serving: how participants reach a process and how
their copies go back, behind one interface (OSC, browser, simulated crowd).

Takes: the participant sources (``participants.osc``, ``web``, ``crowd``). Gives:
:class:`~fanfive.control.serving.transport.ParticipantServing`, one feed and one output, the
same in the live show (``fanfive live``) and in an edge (``fanfive edge``).
"""
