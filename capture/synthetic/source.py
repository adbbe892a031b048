"""``synthetic`` frame source: the scripted performer rendered on the fly, with exact truth.

Options (``synthetic:key=value,...``; every one optional, units in brackets):

==============  ===============================================================================
``seconds``     length [s], default 10
``fps``         nominal frame rate [1/s], default 30
``size``        ``WxH`` pixels, default 1280x720
``fov``         horizontal field of view [degrees], default 70
``pitch``       camera tilt down [degrees]; default: aimed at the middle of the performer's
                height at their distance, so the whole body is in view (8.5 for the defaults;
                camera at (0, 1.2, 0) looking +z)
``k1`` ...      lens distortion ``k1, k2, p1, p2, k3`` (OpenCV's model), default 0
``seed``        seeds sway, noise, drops, lighting, occluder; default 0
``script``      performer script (``SCRIPTS``): show, session, idle, static, reach, turn;
                default show
``height``      performer height [m], default 1.65
``distance``    performer distance in front of the camera [m], default 2.5
``speed``       palm speed of the ``reach`` script [m/s], default 1
``marker``      black-square side of every marker [m], default 0.10
``dictionary`` ArUco dictionary, default DICT_4X4_50 (ids 0-5 in six-point order)
``noise``       sensor noise [grey levels, std], default 0
``blur``        defocus [pixels, Gaussian sigma], default 0
``exposure``    motion blur exposure [s], default 0
``light``       lighting change amplitude [fraction], default 0
``occlude``     1: a disc passes in front now and then, default 0
``leave``       1: the performer side-steps so the right-hand marker leaves the image
                (2 s to 5.5 s), default 0
``drop``        probability that a frame is dropped (a gap in the timestamps), default 0
``jitter``      timestamp jitter [s, std], default 0
``mjpeg``       JPEG quality 1-100: each frame as an MJPEG webcam sends it (the JPEG kept in
                ``Frame.encoded``, the image its decoding); default 0, off
==============  ===============================================================================

Frame ``t`` is the script clock (the exposure middle); ``truth_at(t)`` gives the six true
points for any time and ``last`` the :class:`Rendering` of the newest frame (its visibility).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, fields
from typing import Any

import cv2
import numpy as np

from fanfive.capture.camera_model import DEFAULT_CAMERA_HEIGHT_M, CameraModel, camera_pose
from fanfive.capture.errors import InputError
from fanfive.capture.frame import Frame
from fanfive.capture.jpeg import decode_jpeg
from fanfive.capture.points import N_POINTS, PointsTrack, SixPoints
from fanfive.capture.sources.base import FrameSource, WallClockPacing

from .performer import SCRIPTS, Performer
from .renderer import Degradations, MarkerSet, Renderer, Rendering

_LEAVE_MARGIN_M = 0.20
"""With ``leave``: how far inside the image edge the body centre stays while the right hand
(about 0.3 m further out) leaves it."""


MIN_FPS = 0.1
"""The slowest frame rate rendered (a video writer needs a time base it can state)."""


@dataclass(frozen=True)
class SynthOptions:
    """Every setting of a synthetic recording (see the module docstring for units)."""

    seconds: float = 10.0
    fps: float = 30.0
    size: str = "1280x720"
    fov: float = 70.0
    pitch: float = math.nan
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    seed: int = 0
    script: str = "show"
    height: float = 1.65
    distance: float = 2.5
    speed: float = 1.0
    marker: float = 0.10
    dictionary: str = "DICT_4X4_50"
    noise: float = 0.0
    blur: float = 0.0
    exposure: float = 0.0
    light: float = 0.0
    occlude: bool = False
    leave: bool = False
    drop: float = 0.0
    jitter: float = 0.0
    mjpeg: int = 0

    def __post_init__(self) -> None:
        if math.isnan(self.pitch):
            object.__setattr__(self, "pitch", self.framing_pitch())
        if not (self.seconds > 0 and math.isfinite(self.seconds)):
            raise InputError(f"synthetic option 'seconds' must be > 0, got {self.seconds}")
        if not MIN_FPS <= self.fps <= 1000:
            raise InputError(f"synthetic option 'fps' must be {MIN_FPS} to 1000, got {self.fps}")
        self.image_size()
        if not 1 <= self.fov <= 170:
            raise InputError(f"synthetic option 'fov' must be 1..170 degrees, got {self.fov}")
        if self.script not in SCRIPTS:
            raise InputError(
                f"synthetic option 'script': '{self.script}' is unknown; "
                f"choose one of {', '.join(SCRIPTS)}"
            )
        if not 0 <= self.drop < 1:
            raise InputError(f"synthetic option 'drop' must be in [0, 1), got {self.drop}")
        if not 0 <= self.mjpeg <= 100:
            raise InputError(f"synthetic option 'mjpeg' must be 0 (off) to 100, got {self.mjpeg}")
        if not 0 <= self.jitter < 0.45 / self.fps:
            raise InputError(
                f"synthetic option 'jitter' must be in [0, {0.45 / self.fps:.4g}) s, "
                f"got {self.jitter}"
            )

    def framing_pitch(self) -> float:
        """The camera tilt (degrees down) that aims the optical axis at the middle of the
        performer's height at their distance: the default, which keeps the whole body in view
        (the feet drop out of a level 70-degree 16:9 camera at 2.5 m)."""
        return math.degrees(math.atan2(DEFAULT_CAMERA_HEIGHT_M - self.height / 2, self.distance))

    @classmethod
    def from_strings(cls, options: dict[str, str]) -> SynthOptions:
        """Parse ``{"fps": "30", ...}``; an unknown key or bad value names the option."""
        types = {f.name: f.type for f in fields(cls)}
        values: dict[str, Any] = {}
        for key, text in options.items():
            kind = types.get(key)
            if kind is None:
                raise InputError(f"synthetic option '{key}' is unknown; known: {', '.join(types)}")
            try:
                if kind == "bool":
                    if text not in ("0", "1", "true", "false", "yes", "no", ""):
                        raise ValueError(text)
                    values[key] = text in ("1", "true", "yes", "")
                elif kind == "int":
                    values[key] = int(text)
                elif kind == "float":
                    values[key] = float(text)
                else:
                    values[key] = text
            except ValueError:
                raise InputError(f"synthetic option '{key}': bad value '{text}'") from None
        return cls(**values)

    def image_size(self) -> tuple[int, int]:
        w, sep, h = self.size.lower().partition("x")
        try:
            width, height = int(w), int(h)
        except ValueError:
            width = height = 0
        if not sep or not (16 <= width <= 8192 and 16 <= height <= 8192):
            raise InputError(f"synthetic option 'size' must be WxH pixels, got '{self.size}'")
        return width, height

    def camera(self) -> CameraModel:
        """The camera these options describe."""
        w, h = self.image_size()
        return CameraModel.from_fov(
            w,
            h,
            math.radians(self.fov),
            world_from_camera=camera_pose(pitch=math.radians(self.pitch)),
            distortion=np.array([self.k1, self.k2, self.p1, self.p2, self.k3]),
        )

    def performer(self, camera: CameraModel) -> Performer:
        sidestep = 0.0
        if self.leave:
            half_width = self.distance * (camera.image_size[0] / 2) / camera.fx
            sidestep = half_width - _LEAVE_MARGIN_M
        return Performer(
            self.script,
            height=self.height,
            seed=self.seed,
            distance=self.distance,
            hand_speed=self.speed,
            sidestep=sidestep,
        )

    def renderer(self, camera: CameraModel | None = None) -> Renderer:
        cam = camera or self.camera()
        return Renderer(
            cam,
            self.performer(cam),
            MarkerSet(self.dictionary, sizes=(self.marker,) * N_POINTS),
            Degradations(
                self.noise, self.blur, self.exposure, self.light, self.occlude, seed=self.seed
            ),
        )

    def frame_times(self) -> tuple[np.ndarray, int]:
        """Times of the delivered frames (s) and how many nominal frames were dropped."""
        n = max(1, round(self.seconds * self.fps))
        rng = np.random.default_rng([self.seed, 7])
        t = np.arange(n) / self.fps
        if self.jitter:
            t = t + np.clip(rng.normal(0, self.jitter, n), -0.45 / self.fps, 0.45 / self.fps)
            t[0] = max(t[0], 0.0)
        keep = rng.random(n) >= self.drop
        return t[keep], int(n - keep.sum())


_CAMERA_OPTIONS = ("size", "fov", "pitch", "k1", "k2", "p1", "p2", "k3")


class SyntheticSource(FrameSource):
    """Frames of the scripted performer, rendered when asked for.

    Attributes:
        options: the settings.
        renderer: the renderer (``renderer.performer`` is the performer).
        times: (N,) seconds of the frames this source delivers, in order.
        last: the :class:`Rendering` of the newest frame delivered (None before the first).
    """

    def __init__(
        self,
        options: SynthOptions | None = None,
        camera: CameraModel | None = None,
        realtime: bool = False,
        name: str = "synthetic",
    ) -> None:
        self.options = options or SynthOptions()
        self.name = name
        self.renderer = self.options.renderer(camera)
        self.camera = self.renderer.camera
        self.times, self.dropped = self.options.frame_times()
        self.realtime = realtime
        self.last: Rendering | None = None
        self._closed = False

    @classmethod
    def from_options(
        cls, options: dict[str, str], camera: CameraModel | None = None, **kw: Any
    ) -> SyntheticSource:
        """The source for ``synthetic:key=value,...`` options (strings; see module docstring).

        ``camera`` replaces the camera the options describe; then no camera option may be given.
        """
        if camera is not None:
            clash = [k for k in _CAMERA_OPTIONS if k in options]
            if clash:
                raise InputError(
                    f"synthetic option '{clash[0]}' cannot be combined with a camera file"
                )
        name = "synthetic" + (
            ":" + ",".join(f"{k}={v}" for k, v in options.items()) if options else ""
        )
        return cls(SynthOptions.from_strings(options), camera=camera, name=name, **kw)

    @property
    def sends_jpeg(self) -> bool:
        return self.options.mjpeg > 0

    @property
    def frame_count(self) -> int:
        """Frames one pass delivers: one per rendered time."""
        return len(self.times)

    def truth_at(self, t: float) -> SixPoints:
        """The six true points at ``t`` seconds (confidence 1: truth exists, seen or not)."""
        return self.renderer.performer.truth(np.array([t]))[0]

    def truth(self) -> PointsTrack:
        """The six true points at every frame time of this source."""
        return self.renderer.performer.truth(self.times)

    def __iter__(self) -> Iterator[Frame]:
        pacing = WallClockPacing()
        for index, t in enumerate(self.times):
            if self._closed:
                return
            rendering = self.renderer.render(float(t))
            frame = self._frame(rendering.image, float(t), index)
            if self.realtime:
                pacing.wait_until_due(float(t))
            self.last = rendering
            yield frame

    def _frame(self, image: np.ndarray, t: float, index: int) -> Frame:
        if not self.options.mjpeg:
            return Frame(image, t, index, self.camera)
        quality = [cv2.IMWRITE_JPEG_QUALITY, self.options.mjpeg]
        encoded = cv2.imencode(".jpg", image, quality)[1].tobytes()
        decoded = decode_jpeg(encoded)
        assert decoded is not None  # OpenCV's own JPEG
        return Frame(decoded, t, index, self.camera, None, encoded)

    def close(self) -> None:
        self._closed = True
