"""fanfive.control.edge — past one machine: the performer's stream published once through
NATS, participants served by as many edge processes as the crowd needs.

Takes: each processed frame of the live show (``fanfive live --publish``). Gives: edges
(``fanfive edge``) that serve their own participants (:mod:`fanfive.control.serving`: OSC,
browser, simulated) and run the copies' controller for them. Parts: ``broker`` and
``credentials`` (``fanfive broker``: nats-server with a generated configuration and
per-deployment credentials), ``subjects`` (the names everyone agrees on), ``wire`` (the
performer frame's binary format), ``nats_thread`` (nats-py for synchronous code),
``publisher`` (the show's side), ``performer_feed`` (the edge's side of the stream), ``booths``
(booths shared by every edge through a key-value bucket), ``edge`` (one edge process),
``replay`` (a points file as the capture process) and ``scale`` (``fanfive bench scale``).
"""
