"""fanfive.pose.tracking — ``fanfive track``: a frame source to a points file.

Takes: a source spec, a camera, the method (``markers`` or ``model``). Gives: ``points.csv``
(filtered unless raw), an optional annotated video, and a
:class:`~fanfive.pose.tracking.markers.TrackSummary`.
"""
