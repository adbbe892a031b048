"""The calibration file: a performer's skeleton and marker mounting, saved once, reused.

``fanfive solve --save-calibration FILE`` and a live recording (``calibration.json`` in its
folder) write it; ``--calibration FILE`` reads it back, so a restarted show or a replay needs
no new calibration pose and solves with exactly the same skeleton. JSON, SI units, fanfive's
world frame and names::

    {"format": "fanfive-calibration", "version": 1,
     "kind": "A-pose", "seconds": 3.0, "scatter_m": [0.002, 0.004, 0.003], "hinted": false,
     "shoulder_fit_m": 0.012 or null,                 # the shoulders' fit (null: template)
     "wrists_free": false,                            # elbows from the wrists' places alone
     "bones": {"Hips": [0.0, 0.95, 0.0], ...},        # rest offsets, metres (Skeleton.offsets)
     "mounting": {"head": [x, y, z, w] or null, ...}, # bone = marker * mounting
     "marker_offsets_m": {"head": [x, y, z], ...}}   # joint from marker, bone rest frame

Floats are written with 17 significant digits, so reading back gives the very same numbers.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.output_file import written_whole
from fanfive.capture.points import POINT_NAMES

from .body_calibration import BodyCalibration
from .skeleton import BONE_NAMES, Skeleton

FORMAT = "fanfive-calibration"
VERSION = 1


def _numbers(values: np.ndarray) -> list[float] | None:
    if not np.all(np.isfinite(values)):
        return None
    return [float(v) for v in values]


def calibration_json(c: BodyCalibration) -> str:
    """The calibration as the file's JSON text."""
    doc = {
        "format": FORMAT,
        "version": VERSION,
        "kind": c.kind,
        "seconds": c.seconds,
        "scatter_m": [None if not math.isfinite(v) else float(v) for v in c.scatter],
        "hinted": c.hinted,
        "shoulder_fit_m": float(c.shoulder_fit) if math.isfinite(c.shoulder_fit) else None,
        "wrists_free": c.wrists_free,
        "bones": {n: _numbers(o) for n, o in zip(BONE_NAMES, c.skeleton.offsets, strict=True)},
        "mounting": {n: _numbers(m) for n, m in zip(POINT_NAMES, c.mounting, strict=True)},
        "marker_offsets_m": {
            n: _numbers(o) for n, o in zip(POINT_NAMES, c.marker_offsets, strict=True)
        },
    }
    return json.dumps(doc, indent=1) + "\n"


def write_calibration(path: str | Path, c: BodyCalibration, option: str) -> None:
    """Write ``c`` to ``path`` whole (never a half-written file); ``option`` names it in errors."""
    with written_whole(path, option) as partial:
        Path(partial).write_text(calibration_json(c), encoding="utf-8")


def _rows(
    doc: dict[str, Any], key: str, names: tuple[str, ...], width: int, where: str
) -> np.ndarray:
    table = doc.get(key)
    if not isinstance(table, dict) or set(table) != set(names):
        raise InputError(f"{where}: '{key}' must name exactly {', '.join(names)}")
    out = np.full((len(names), width), np.nan)
    for i, name in enumerate(names):
        v = table[name]
        if v is None and key == "mounting":
            continue
        try:
            row = np.array(v, dtype=float)
        except (TypeError, ValueError):
            row = np.zeros(0)
        if row.shape != (width,) or not np.all(np.isfinite(row)):
            raise InputError(f"{where}: {key}.{name} must be {width} finite numbers")
        out[i] = row
    return out


def read_calibration(path: str | Path) -> BodyCalibration:
    """A calibration file back (see the module docstring); errors name the file and field."""
    where = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{where}: cannot read ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{where}: not a calibration file (JSON: {exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f'{where}: not a fanfive calibration file (no "format": "{FORMAT}")')
    if doc.get("version") != VERSION:
        raise InputError(f"{where}: calibration file version {doc.get('version')!r} is unknown")
    scatter = doc.get("scatter_m", [None] * 3)
    if not isinstance(scatter, list) or len(scatter) != 3:
        raise InputError(f"{where}: scatter_m must be three numbers or nulls")
    fit = doc.get("shoulder_fit_m")
    try:
        seconds = float(doc.get("seconds", 0.0))
        scatter_values = np.array([np.nan if v is None else float(v) for v in scatter])
        shoulder_fit = float("nan") if fit is None else float(fit)
    except (TypeError, ValueError):
        what = "seconds, scatter_m and shoulder_fit_m"
        raise InputError(f"{where}: {what} must be numbers") from None
    return BodyCalibration(
        Skeleton(_rows(doc, "bones", BONE_NAMES, 3, where)),
        _rows(doc, "mounting", POINT_NAMES, 4, where),
        _rows(doc, "marker_offsets_m", POINT_NAMES, 3, where),
        str(doc.get("kind", "file")),
        seconds,
        scatter_values,
        bool(doc.get("hinted", False)),
        shoulder_fit,
        bool(doc.get("wrists_free", False)),
    )
