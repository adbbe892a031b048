"""fanfive.control.commands — the ``fanfive`` command line and the offline commands.

``cli`` (the table of commands: parse, call one library function, print), ``demo``,
``highfive`` (the per-participant controller over a recorded performer), ``bench``.
"""
