"""fanfive.pose.body — the humanoid skeleton: its calibration, IK from six points, BVH.

Takes: six points (:class:`~fanfive.capture.points.SixPoints` or a
:class:`~fanfive.capture.points.PointsTrack`). Gives: a
:class:`~fanfive.pose.body.skeleton.SkeletonPose` (Unity ``HumanBodyBones``, world frame) per
sample. Public face: :class:`~fanfive.pose.body.skeleton.Skeleton`, ``calibration`` (skeleton
and marker mounting from the calibration pose), :class:`~fanfive.pose.body.ik.PoseSolver`
(batch and per-frame), :class:`~fanfive.pose.body.rig.Rig` (a skeleton's rest quantities the
solvers share), ``bvh`` and ``solve`` (a points file to BVH). ``quaternion`` is the vectorised
(x, y, z, w) maths the pose and control packages share.
"""
