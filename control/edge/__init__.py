"""fanfive.control.edge — past one machine: the performer's stream published once through
NATS, participants served by as many edge processes as the crowd needs.

Takes: each processed frame of the live show (``fanfive live --publish``). Gives: edges
(``fanfive edge``) that serve their own participants (OSC, browser, simulated) and run the
copies' controller for them. Parts: ``broker`` (``fanfive broker``: nats-server with generated
credentials), ``wire`` (the frame's binary format), ``publisher`` (the show's side), ``booths``
(booths shared by every edge through a key-value bucket), ``edge`` (one edge process),
``scale`` (``fanfive bench scale``).
"""
