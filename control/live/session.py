"""Settings of a live show: from a session file (``--config session.toml``) and the command line.

A session file holds every option of ``fanfive live`` so a performer starts the same show with
one short command; options given on the command line override the file. Keys (all optional
except ``source``)::

    source = "webcam:0"            # or a video path, "oak", "synthetic:seconds=30"
    camera = "camera.yaml"
    markers = "markers.toml"       # marker set (marker method)
    encoding_gamma = 2.1           # the camera's encoding curve (marker method); 0 or absent:
                                   # 2.1, close to a webcam's sRGB (1 for "synthetic")
    method = "markers"             # or "model"
    filter = "markers"             # filter preset
    seconds = 0                    # stop after this long; 0 runs until stopped
    record = "sessions/today"      # record the session into this directory
    height = 0                     # performer height, metres; 0 measures the calibration pose
    calibration = "me.json"        # reuse a saved calibration (fanfive solve --save-calibration,
                                   # or a recording's calibration.json): no calibration pose
    head_marker = "forehead"       # where the head marker is worn: forehead, crown, cap, X,Y,Z
    placement = "booths"           # or "in_front"
    spacing = 2.0                  # metres between booths
    distance = 0.8                 # metres in front of each participant ("in_front")
    crowd = 0                      # a simulated crowd of this many participants (try-out)
    vmc = "127.0.0.1:39539"        # outputs; "" or absent = off
    vrchat = "127.0.0.1:9000"
    vmt = "127.0.0.1:39570"
    avatars = "127.0.0.1:39541"    # per-participant avatar copies
    listen = "127.0.0.1:39600"     # participants in over OSC
    web = "127.0.0.1:8080"         # participants in from browsers (the page served here)
    join_key = ""                  # browsers join only with this key ("": anyone who opens it)
    max_participants = 64          # browser tabs at once
    avatar = "me.vrm"              # with web: the copies drawn as this VRM/glTF avatar
    publish = "nats://127.0.0.1:4222"  # each frame's performer state to the edges (NATS)
    publish_credentials = "capture.toml"  # the broker's capture credentials (default: those of
                                   # fanfive broker's default deployment)

Relative paths in a session file are relative to the file.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from fanfive.capture.errors import InputError
from fanfive.capture.toml_file import read_toml

DEFAULT_ENDPOINTS: dict[str, str] = {
    "vmc": "127.0.0.1:39539",
    "vrchat": "127.0.0.1:9000",
    "vmt": "127.0.0.1:39570",
    "avatars": "127.0.0.1:39541",
    "listen": "127.0.0.1:39600",
    "web": "127.0.0.1:8080",
}
"""Where each stream goes (or, for ``listen``, is received) when its option is given without a
value: the receivers' own default ports (VMC Marionette, VRChat's OSC input, VMT, fanfive's
avatar copies and participant listener; the same numbers as each sender's ``default_port``).
Every stream is off unless asked for."""


@dataclass(frozen=True)
class Endpoint:
    """A UDP host and port."""

    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_endpoint(text: str, option: str, default_host: str = "127.0.0.1") -> Endpoint:
    """``HOST:PORT``, ``:PORT`` or ``PORT`` to an :class:`Endpoint`; errors name ``option``."""
    host, sep, port = text.strip().rpartition(":")
    if not sep:
        host, port = "", text.strip()
    try:
        number = int(port)
    except ValueError:
        raise InputError(f"{option}: '{text}' is not HOST:PORT") from None
    if not 0 < number < 65536:
        raise InputError(f"{option}: port {number} is not in 1-65535")
    return Endpoint(host.strip("[]") or default_host, number)


@dataclass(frozen=True)
class SessionSettings:
    """Everything ``fanfive live`` needs; see the module docstring for each key."""

    source: str = ""
    camera: str = ""
    markers: str = ""
    encoding_gamma: float = 0.0
    method: str = "markers"
    filter: str = ""
    seconds: float = 0.0
    record: str = ""
    height: float = 0.0
    calibration: str = ""
    head_marker: str = "forehead"
    placement: str = "booths"
    spacing: float = 2.0
    distance: float = 0.8
    crowd: int = 0
    vmc: str = ""
    vrchat: str = ""
    vmt: str = ""
    avatars: str = ""
    listen: str = ""
    web: str = ""
    join_key: str = ""
    max_participants: int = 64
    avatar: str = ""
    publish: str = ""
    publish_credentials: str = ""

    def __post_init__(self) -> None:
        if self.method not in ("markers", "model"):
            raise InputError(f"method: '{self.method}' is not 'markers' or 'model'")
        if self.placement not in ("booths", "in_front"):
            raise InputError(f"placement: '{self.placement}' is not 'booths' or 'in_front'")
        if self.encoding_gamma and not 0.2 <= self.encoding_gamma <= 5.0:
            raise InputError(
                f"encoding_gamma: must be 0.2..5 (or 0: the default), got {self.encoding_gamma}"
            )
        if self.max_participants < 1:
            raise InputError(f"max_participants: must be >= 1, got {self.max_participants}")
        for name in ("seconds", "height", "crowd"):
            if getattr(self, name) < 0:
                raise InputError(f"{name}: must be >= 0, got {getattr(self, name)}")
        for name in ("spacing", "distance"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name}: must be > 0, got {getattr(self, name)}")
        if self.crowd and (self.listen or self.web):
            other = "listen" if self.listen else "web"
            raise InputError(f"crowd and {other}: a simulated crowd takes no other participants")
        if self.avatar and not self.web:
            raise InputError("avatar: only with web (the browsers' copies are drawn as it)")
        for name in ("vmc", "vrchat", "vmt", "avatars", "listen", "web"):
            value = getattr(self, name)
            if value:
                parse_endpoint(value, name)
        if self.publish:
            if not self.publish.startswith("nats://"):
                raise InputError(f"publish: '{self.publish}' is not nats://HOST:PORT")
            parse_endpoint(self.publish.removeprefix("nats://"), "publish")

    def endpoint(self, name: str) -> Endpoint | None:
        value = getattr(self, name)
        return parse_endpoint(value, f"--{name}") if value else None

    def to_toml(self) -> str:
        """The settings as a session file, less the join key (a recording keeps no secret)."""
        lines = []
        for key, value in asdict(self).items():
            if key == "join_key":
                continue
            if isinstance(value, str):
                lines.append(f"{key} = {_toml_string(value)}")
            else:
                lines.append(f"{key} = {value!r}")
        return "\n".join(lines) + "\n"


def _toml_string(value: str) -> str:
    return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'


_PATH_KEYS = ("camera", "markers", "record", "calibration", "publish_credentials", "avatar")


def load_settings(path: str | Path) -> SessionSettings:
    """Read a session file; an unknown key or a wrong type is named in a one-line error."""
    path = Path(path)
    data = read_toml(path, "session file")
    types = {f.name: f.type for f in fields(SessionSettings)}
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key not in types:
            raise InputError(f"{path}: unknown key '{key}' (known: {', '.join(types)})")
        want = {"float": float, "int": int}.get(str(types[key]), str)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, want) or isinstance(value, bool):
            kind = {"float": "number", "int": "whole number"}.get(want.__name__, "string")
            raise InputError(f"{path}: key '{key}' must be a {kind}, got {value!r}")
        if key in _PATH_KEYS and isinstance(value, str) and value and not Path(value).is_absolute():
            value = str(path.parent / value)
        values[key] = value
    try:
        return SessionSettings(**values)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def merge(base: SessionSettings, overrides: Mapping[str, Any]) -> SessionSettings:
    """``base`` with every setting ``overrides`` gives that is not None (command-line options
    win); keys that are not settings are ignored."""
    names = {f.name for f in fields(SessionSettings)}
    return replace(base, **{k: v for k, v in overrides.items() if k in names and v is not None})
