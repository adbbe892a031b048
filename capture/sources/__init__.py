"""fanfive.capture.sources — frame sources: a base class, one module per backend, one registry.

Takes: a source spec string. Gives: a :class:`~fanfive.capture.sources.base.FrameSource`, an
iterator of :class:`~fanfive.capture.frame.Frame` with ``close()``, from
:func:`~fanfive.capture.sources.base.open_source` (``webcam`` -- live camera, ``video`` -- a
recorded file with its timestamps, ``oak`` -- a Luxonis OAK, extra ``oak``; the synthetic
renderer lives in :mod:`fanfive.capture.synthetic`). The registry imports each optional backend
only when its spec is opened. ``probe`` reports what a source delivers.
"""
