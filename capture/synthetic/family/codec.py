"""A clip's frames through the codec a webcam stream uses, and back.

``h264``: libx264 through PyAV (``tune=zerolatency``, no B-frames, as a webcam's encoder or a
video call sends it) at the clip's bitrate, decoded by FFmpeg's h264 decoder. ``mjpeg``: each
frame a JPEG at the clip's quality with 4:2:2 chroma, as UVC webcams send MJPEG. ``raw``: as
rendered (an uncompressed YUYV webcam mode; the grey image loses nothing to 4:2:2 chroma).
"""

from __future__ import annotations

from fractions import Fraction

import av
import cv2
import numpy as np

from .scene import ClipSpec


def h264_round_trip(frames: list[np.ndarray], fps: float, bitrate: float) -> list[np.ndarray]:
    """BGR frames (H, W, 3) uint8 encoded by libx264 at ``bitrate`` bit/s and decoded."""
    h, w = frames[0].shape[:2]
    enc = av.CodecContext.create("libx264", "w")
    enc.width, enc.height, enc.pix_fmt = w, h, "yuv420p"
    enc.time_base = Fraction(1, round(fps))
    enc.framerate = Fraction(round(fps), 1)
    enc.bit_rate = int(bitrate)
    enc.options = {"preset": "veryfast", "tune": "zerolatency", "bf": "0"}
    packets = []
    for i, img in enumerate(frames):
        frame = av.VideoFrame.from_ndarray(img, format="bgr24")
        frame.pts = i
        packets += enc.encode(frame)
    packets += enc.encode(None)
    dec = av.CodecContext.create("h264", "r")
    out = []
    for p in packets:
        out += [f.to_ndarray(format="bgr24") for f in dec.decode(p)]
    out += [f.to_ndarray(format="bgr24") for f in dec.decode(None)]
    if len(out) != len(frames):
        raise RuntimeError(f"h264 round trip gave {len(out)} of {len(frames)} frames")
    return out


def mjpeg_round_trip(frames: list[np.ndarray], quality: int) -> list[np.ndarray]:
    """BGR frames each encoded as a 4:2:2 JPEG at ``quality`` and decoded."""
    params = [
        cv2.IMWRITE_JPEG_QUALITY,
        int(quality),
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR,
        cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422,
    ]
    out = []
    for img in frames:
        ok, data = cv2.imencode(".jpg", img, params)
        if not ok:
            raise RuntimeError("JPEG encoding failed")
        decoded = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if decoded is None:
            raise RuntimeError("JPEG decoding failed")
        out.append(decoded)
    return out


def round_trip(spec: ClipSpec, frames: list[np.ndarray]) -> list[np.ndarray]:
    """``frames`` as the clip's codec delivers them."""
    if spec.codec == "h264":
        return h264_round_trip(frames, spec.fps, spec.bitrate)
    if spec.codec == "mjpeg":
        return mjpeg_round_trip(frames, spec.quality)
    return frames
