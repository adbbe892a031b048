"""fanfive.control — skeleton pose and participants to one avatar copy per participant, out to
VR apps, browsers and files; the command line.

Subpackages, bottom up: ``participants/`` (who is present and where), ``controller/`` (the
per-participant maths: placement, turning, interactions, minimum jerk), ``crowd/`` (a simulated
audience), ``outputs/`` (wire formats and files), ``live/`` (the real-time show), ``commands/``
(the CLI and the offline commands).
"""
