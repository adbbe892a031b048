"""fanfive.pose.markers — printed ArUco/AprilTag markers to the six points, one frame at a time.

Takes: a :class:`~fanfive.capture.frame.Frame` and a
:class:`~fanfive.pose.markers.marker_set.MarkerSet` (which marker ids belong to which point,
their sizes and offsets; ``markers.toml``). Gives: :class:`~fanfive.capture.points.SixPoints`
(world frame, metres; NaN with confidence 0 where unseen). Public face:
:class:`~fanfive.pose.markers.detection.MarkerDetector` (stateless per frame),
:class:`~fanfive.pose.markers.detection.MarkerTracker` (keeps only the pose-ambiguity choice,
resettable), ``corner_refinement`` (fanfive's sub-pixel corner step). Also: the printable sheet
of a marker set and its ``markers.toml`` (:mod:`.sheet`, ``fanfive markers``).
"""
