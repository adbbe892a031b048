"""fanfive.pose.body — the humanoid skeleton: its calibration, IK from six points, BVH.

Takes: six points (:class:`~fanfive.capture.points.SixPoints` or a
:class:`~fanfive.capture.points.PointsTrack`). Gives: a
:class:`~fanfive.pose.body.skeleton.SkeletonPose` (Unity ``HumanBodyBones``, world frame) per
sample. Public face: :class:`~fanfive.pose.body.skeleton.Skeleton`, ``body_calibration`` (the
performer's skeleton and marker mounting from what they do at the start: a pose held, or
ordinary motion), ``calibration`` (its pieces: mounting from a pose, skeleton from a T-pose),
``calibration_file`` (saved and reused), ``marker_placement`` (where each marker is worn on
the skin), ``joint_hints`` (shoulders, elbows, hips, knees seen by a pose model),
:class:`~fanfive.pose.body.ik.PoseSolver` (batch and per-frame),
:class:`~fanfive.pose.body.rig.Rig` (a skeleton's rest quantities the solvers share), ``bvh``
and ``solve`` (a points file to BVH). ``quaternion`` is the vectorised (x, y, z, w) maths the
pose and control packages share.
"""
