"""fanfive.pose.filter — six points over time: One Euro smoothing, gates and dropout bridging.

Takes: one :class:`~fanfive.capture.points.SixPoints` sample at a time. Gives: the filtered
sample (same type; a point bridged over a dropout has a lowered confidence, a point lost for
too long is NaN with confidence 0). Public face:
:class:`~fanfive.pose.filter.point_filter.PointFilter` (explicit, resettable state) and its
:class:`~fanfive.pose.filter.settings.FilterSettings` presets; ``one_euro`` and ``dropout`` are
the numpy reference steps, ``point_filter_frame`` the numba kernel of one performer's frame.
"""
