"""fanfive.pose.model — the BlazePose model on onnxruntime: a frame to the six points, no markers.

Takes: a :class:`~fanfive.capture.frame.Frame`. Gives: landmarks
(:class:`~fanfive.pose.model.blazepose.PoseLandmarks`, pixels), the six points
(:class:`~fanfive.pose.model.six_points.ModelPointsTracker`, world frame, metres) and the joint
hints beside them (shoulders, elbows, hips, knees:
:class:`~fanfive.pose.model.joint_hints.JointHints`), each point on its own image ray. The ONNX
weights (MediaPipe's, converted) are package data in ``weights/``.
"""
