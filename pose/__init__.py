"""fanfive.pose — frames to six points, filtered, to a skeleton pose.

Subpackages, in pipeline order: ``markers/`` and ``model/`` (a frame to six points), ``filter/``
(six points over time, filtered), ``body/`` (the skeleton, its calibration and IK, BVH),
``calibration/`` (the camera's intrinsics and place in the world), ``tracking/`` (a source to a
points file, the ``fanfive track`` work), ``evaluation/`` (accuracy harnesses on rendered
recordings).
"""
