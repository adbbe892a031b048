"""fanfive.pose.calibration — the camera: intrinsics from board views, its place in the world.

Takes: views of a ChArUco board or chessboard (``board``), a video, images or a webcam. Gives:
``camera.yaml`` (:class:`~fanfive.capture.camera_model.CameraModel`): ``camera`` computes the
intrinsics, ``world`` the ``world_from_camera`` pose (a board on the floor, or height and
pitch).
"""
