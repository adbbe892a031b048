"""fanfive.capture.synthetic — a rendered performer wearing the six markers, with exact ground
truth.

Takes: :class:`~fanfive.capture.synthetic.source.SynthOptions` (script, camera, degradations).
Gives: a frame source (``synthetic[:key=value,...]``) whose frames carry the true six points,
and recordings on disk (``video.mp4``, ``truth.csv``, ``visibility.csv``, ``camera.yaml``).
Modules: ``performer`` (the scripted body), ``renderer`` (markers in the image), ``source``,
``recording``.
"""
