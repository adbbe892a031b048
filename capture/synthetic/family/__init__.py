"""fanfive.capture.synthetic.family — seeded clips of printed markers as real webcams film them.

Takes: a family seed and a clip index. Gives: a :class:`~.clip.Clip` (decoded 8-bit frames,
their times, the camera, and every marker's true pose at each frame time, OpenCV camera frame).

Each clip draws its own camera and scene from the seed (:mod:`.scene`): marker size 6-12 cm,
distance 1-4 m, 30 or 60 fps, 640x480 to 1920x1080, markers at rest or moving up to hand
speeds, paper slightly curved, a fingertip over part of a marker, glare on glossy print, light
uneven across the view and changing over time (mains flicker), vignetting, defocus, motion blur
integrated over the exposure, rolling shutter, sensor noise growing with gain, a gamma curve,
and H.264 (libx264 through PyAV) or MJPEG at webcam bitrates. Two independent renderers draw
the same scene (:mod:`.warp`: per-strip perspective warps of the print, band by band and
sub-exposure by sub-exposure; :mod:`.raycast`: stratified rays through a thin lens onto the
curved paper), so what is measured on the family is not tuned to one renderer's edges.
Modules: ``scene`` (what a clip shows), ``paper`` (the print and its surface), ``warp``,
``raycast``, ``camera_response`` (light to 8-bit pixels), ``codec``, ``clip``.
"""
