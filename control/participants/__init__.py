"""fanfive.control.participants — who is present and where, one sample at a time.

Gives: :class:`~fanfive.control.participants.table.ParticipantsSample` (ids, head and right
hand, world frame, metres) and :class:`~fanfive.control.participants.table.ParticipantTable`
(ids to dense rows; :class:`~fanfive.control.participants.table.Membership` tells every
per-participant array what to keep and append). Sources: ``file`` (``participants.csv``),
``osc`` (the OSC listener, ``/fanfive/participant/...``, decoding in a process of its own),
both live transports (OSC, the browser page) handing ``inputs.InputBatch`` es to the
``live_table.LiveParticipants`` table the live loop reads.
"""
