"""fanfive.capture — where frames come from, and the small checked values every stage shares.

Takes: a source spec (``webcam:N``, a video path, ``oak``, ``synthetic[:key=value,...]``).
Gives: :class:`~fanfive.capture.frame.Frame` (image, time in seconds, camera) one at a time.

At this top level, the shared types (importing any of them loads no camera library unless
named): ``errors`` (:class:`InputError`, :class:`SourceUnavailable`, :class:`StreamError`),
``points`` (:class:`SixPoints`, :class:`PointsTrack`, points files), ``frame``,
``camera_model`` (:class:`CameraModel`, the one place OpenCV's camera frame meets the world
frame; loads OpenCV), ``csv_columns`` and ``toml_file`` (reading the small files).
Subpackages: ``sources/`` (the frame sources and their registry), ``synthetic/`` (a rendered
performer with exact ground truth).
"""
