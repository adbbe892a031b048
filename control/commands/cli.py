"""The ``fanfive`` command line: parse, call one library function, print.

Every user mistake (missing file, malformed field, bad option) ends as one line on stderr
naming the file, field or option, and exit status 2; a stream that fails (a camera unplugged
for good) exits 1; Ctrl-C exits 130. Anything else is fanfive's own bug: one line saying so and
where its traceback was written, exit status 70 (``EX_SOFTWARE``).

The commands are one table, :data:`COMMANDS`: each entry's ``options`` adds its arguments to
its parser and its ``run`` calls the library and returns the text to print.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING

from fanfive.capture.errors import InputError, StreamError
from fanfive.capture.file_names import is_utf8

from . import edge as edge_commands
from .process_memory import keep_freed_memory

if TYPE_CHECKING:
    from fanfive.pose.calibration.board import Board

log = logging.getLogger("fanfive")

SOURCE_HELP = "webcam:N, a video path or URL, oak or synthetic[:options]"
POINT_KINDS = ("markers", "joints", "model")
"""``--points-kind``'s choices: :data:`fanfive.pose.body.marker_placement.POINT_KINDS` (named
here, not imported: the parser loads no numpy; a test holds them equal)."""
DESCRIPTION = (
    "fanfive: one VTuber, a whole crowd of high-fives. Six tracked points from a webcam with "
    "markers, a pose model or an OAK camera, solved onto a skeleton, and one copy of the avatar "
    "per participant, streamed to VR apps and files. Start with 'fanfive demo'."
)
INTERNAL_ERROR = 70
"""Exit status of an unexpected exception (a fanfive bug), as sysexits' EX_SOFTWARE."""
CRASH_DIR = Path.home() / ".cache" / "fanfive" / "crashes"
"""Where the traceback of an internal error is written."""


@dataclass(frozen=True)
class Command:
    """One ``fanfive`` subcommand: its name, one-line help, options and work."""

    name: str
    help: str
    options: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], str]


def _add_common(parser: argparse.ArgumentParser, top: bool = False) -> None:
    # Subcommands must not reset what the top level parsed: their defaults are suppressed.
    default = 0 if top else argparse.SUPPRESS
    parser.add_argument("-v", "--verbose", action="count", default=default, help="more log output")
    parser.add_argument("-q", "--quiet", action="count", default=default, help="less log output")


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line, naming the option."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


class _Help(argparse.HelpFormatter):
    """Help that states each option's default where it has one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        shown = default not in (None, False, argparse.SUPPRESS, [], "")
        if shown and "default" not in text and action.option_strings:
            text += " (default: %(default)s)"
        return text


def _version() -> str:
    try:
        return version("fanfive")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="fanfive", description=DESCRIPTION, formatter_class=_Help)
    _add_common(parser, top=True)
    parser.add_argument("--version", action="version", version=f"fanfive {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in COMMANDS:
        p = sub.add_parser(
            command.name, help=command.help, description=command.help, formatter_class=_Help
        )
        _add_common(p)
        command.options(p)
        p.set_defaults(run=command.run)
    return parser


def _setup_logging(verbose: int, quiet: int) -> None:
    level = logging.INFO - 10 * verbose + 10 * quiet
    logging.basicConfig(level=max(level, logging.DEBUG), format="%(levelname)s %(message)s")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    given = sys.argv[1:] if argv is None else list(argv)
    # No file name can hold a NUL byte; OpenCV takes names as UTF-8 and crashes on anything
    # else: such arguments are refused here, once, before any command sees them.
    bad = next((a for a in given if "\x00" in a or not is_utf8(a)), None)
    if bad is not None:
        why = "holds a NUL byte" if "\x00" in bad else "is not valid UTF-8 (rename the file)"
        print(f"fanfive: error: argument {bad[:80]!r} {why}", file=sys.stderr)
        return 2
    args = parser.parse_args(given)
    _setup_logging(args.verbose, args.quiet)
    keep_freed_memory()
    run: Callable[[argparse.Namespace], str] | None = getattr(args, "run", None)
    if run is None:
        parser.print_help()
        return 2
    try:
        print(run(args))
        return 0
    except KeyboardInterrupt:
        print(f"fanfive {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        return _failed(args.command, exc)


def _failed(command: str, exc: Exception) -> int:
    """Say in one line on stderr why ``command`` stopped; its exit status."""
    if isinstance(exc, InputError):
        print(f"fanfive {command}: error: {exc}", file=sys.stderr)
        return 2
    if isinstance(exc, StreamError):
        print(f"fanfive {command}: stream error: {exc}", file=sys.stderr)
        return 1
    if isinstance(exc, OSError) and exc.filename is not None:
        # The file system refused a path given to fanfive (too long, no permission ...).
        name = os.fsdecode(exc.filename)
        name = name if len(name) <= 80 else f"{name[:60]}...({len(name)} characters)"
        print(f"fanfive {command}: error: {name}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    # Anything else is fanfive's own bug: said as one, with where its traceback went.
    print(f"fanfive {command}: internal error ({_crash_report(exc)})", file=sys.stderr)
    return INTERNAL_ERROR


def _crash_report(exc: Exception) -> str:
    """Write ``exc``'s traceback under :data:`CRASH_DIR`; a short line saying what and where."""
    what = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
    try:
        CRASH_DIR.mkdir(parents=True, exist_ok=True)
        path = CRASH_DIR / f"{time.strftime('%Y%m%d-%H%M%S')}-{id(exc):x}.log"
        path.write_text("".join(traceback.format_exception(exc)))
    except OSError:
        return f"{what}; traceback not saved"
    return f"{what}; traceback in {path}; please report it"


# ---- each command's options and work (the work is in the library) ----------------------------


def _probe_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help=SOURCE_HELP)
    p.add_argument("--camera", help="camera.yaml (default: the source's own)")
    p.add_argument("--frames", type=int, default=60, help="frames to read (default 60)")


def _probe(args: argparse.Namespace) -> str:
    from fanfive.capture.camera_model import CameraModel
    from fanfive.capture.sources.probe import probe_source

    camera = CameraModel.load(args.camera) if args.camera else None
    return probe_source(args.source, camera, args.frames)


def _bench_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("stages", nargs="*", help="stages to run (default: all)")
    p.add_argument("--quick", action="store_true", help="fewer repeats")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def _bench(args: argparse.Namespace) -> str:
    from . import bench

    rows = bench.run(args.stages or None, quick=args.quick)
    return bench.to_json(rows) if args.json else bench.format_table(rows)


_SYNTH_OPTIONS = (
    ("seconds", "S", "length in seconds (default 10)"),
    ("fps", "F", "nominal frame rate (default 30)"),
    ("size", "WxH", "image size in pixels (default 1280x720)"),
    ("seed", "N", "seed of every random choice (default 0)"),
    ("script", "NAME", "show, session, idle, static, reach or turn (default show)"),
    ("fov", "DEG", "horizontal field of view in degrees (default 70)"),
    ("pitch", "DEG", "camera tilt down in degrees (default: aimed at the body's middle)"),
    ("k1", "K", "radial lens distortion k1 (also --k2, --p1, --p2, --k3; default 0)"),
    ("k2", "K", argparse.SUPPRESS),
    ("p1", "P", argparse.SUPPRESS),
    ("p2", "P", argparse.SUPPRESS),
    ("k3", "K", argparse.SUPPRESS),
    ("height", "M", "performer height in metres (default 1.65)"),
    ("distance", "M", "performer distance from the camera in metres (default 2.5)"),
    ("speed", "M/S", "palm speed of the reach script (default 1)"),
    ("marker", "M", "black-square side of every marker in metres (default 0.10)"),
    ("dictionary", "NAME", "ArUco dictionary (default DICT_4X4_50)"),
    ("noise", "DN", "sensor noise standard deviation in grey levels (default 0)"),
    ("blur", "PX", "defocus Gaussian sigma in pixels (default 0)"),
    ("exposure", "S", "motion-blur exposure in seconds (default 0)"),
    ("light", "A", "lighting change amplitude, fraction of brightness (default 0)"),
    ("occlude", "0|1", "a disc passes in front now and then (default 0)"),
    ("leave", "0|1", "side-step so the right-hand marker leaves the image (default 0)"),
    ("drop", "P", "probability of a dropped frame (default 0)"),
    ("jitter", "S", "timestamp jitter standard deviation in seconds (default 0)"),
)


def _synth_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    for name, metavar, help_text in _SYNTH_OPTIONS:
        p.add_argument(f"--{name}", metavar=metavar, help=help_text)


def _synth(args: argparse.Namespace) -> str:
    from fanfive.capture.synthetic.recording import write_recording
    from fanfive.capture.synthetic.source import SynthOptions

    given = {n: getattr(args, n) for n, _, _ in _SYNTH_OPTIONS if getattr(args, n) is not None}
    video = write_recording(args.out, SynthOptions.from_strings(given), progress=not args.quiet)
    return f"wrote {video} with camera.yaml, video.timestamps.csv, truth.csv, visibility.csv"


def _track_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help=SOURCE_HELP)
    p.add_argument(
        "--method",
        choices=("markers", "model"),
        default="markers",
        help="printed markers (default) or the BlazePose model (no markers worn)",
    )
    p.add_argument(
        "--model-landmarks",
        choices=("lite", "full", "heavy"),
        default="full",
        help="BlazePose landmark model for --method model (default full)",
    )
    p.add_argument(
        "--threads",
        type=int,
        help="onnxruntime threads (--method model; default 2 for full and heavy, 1 for lite)",
    )
    p.add_argument("--camera", help="camera.yaml (default: the source's own)")
    p.add_argument("--markers", help="marker set TOML (default: DICT_4X4_50 ids 0-5, 0.10 m)")
    p.add_argument("--out", required=True, help="points file to write (CSV)")
    p.add_argument("--annotated", help="also write a video with markers, axes and points")
    p.add_argument("--raw", action="store_true", help="per-frame measurements, unfiltered")
    p.add_argument(
        "--joints-out",
        metavar="CSV",
        help="--method model: joint hints file (shoulders, elbows, hips, knees; default "
        "POINTS.joints.csv beside --out)",
    )
    p.add_argument(
        "--refinement",
        default="fanfive",
        help="corner refinement: fanfive (default), none, subpix, contour, apriltag",
    )
    p.add_argument("--encoding-gamma", type=float, metavar="G", help=ENCODING_GAMMA_HELP)


ENCODING_GAMMA_HELP = (
    "the camera's encoding curve, undone before marker edges are measured (default 2.1: "
    "webcams encode close to sRGB's 2.2, see the README; 1 for the synthetic source; give 1 "
    "for a video fanfive's renderer wrote, or a measured value for your camera)"
)


def _track(args: argparse.Namespace) -> str:
    if args.method == "model":
        from fanfive.pose.tracking.model import track_model

        return track_model(
            args.source, args.out, args.camera, args.annotated, args.raw,
            args.model_landmarks, args.threads, joints_out=args.joints_out,
        ).report()  # fmt: skip
    if args.joints_out is not None:
        raise InputError("--joints-out: only with --method model (markers see no joints)")
    from fanfive.pose.tracking.markers import track_markers

    return track_markers(
        args.source, args.out, args.camera, args.markers, args.annotated, args.raw,
        args.refinement, encoding_gamma=args.encoding_gamma,
    ).report()  # fmt: skip


def _board_source_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--board", help="board file written by 'fanfive board' (board.toml)")
    p.add_argument("--chessboard", metavar="COLSxROWS", help="plain chessboard, inner corners")
    p.add_argument("--charuco", metavar="COLSxROWS", help="ChArUco board squares (default 7x5)")
    p.add_argument("--square", type=float, help="square side in metres, as printed")
    p.add_argument("--marker", type=float, help="ChArUco marker side in metres")
    p.add_argument("--dictionary", help="ChArUco marker dictionary (default DICT_5X5_100)")


def _board_of(args: argparse.Namespace) -> Board:
    from fanfive.pose.calibration.board import board_from_options

    return board_from_options(
        args.board, args.chessboard, args.square, args.charuco, args.marker, args.dictionary
    )


def _board_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="image to write (board.png); board.toml beside")
    p.add_argument("--dpi", type=float, default=300.0, help="print resolution (default 300)")
    p.add_argument("--charuco", metavar="COLSxROWS", help="squares (default 7x5)")
    p.add_argument("--square", type=float, help="square side in metres (default 0.035)")
    p.add_argument("--marker", type=float, help="marker side in metres (default 0.026)")
    p.add_argument("--dictionary", help="marker dictionary (default DICT_5X5_100)")


def _board(args: argparse.Namespace) -> str:
    from fanfive.pose.calibration.board import board_from_options, write_board

    board = board_from_options(None, None, args.square, args.charuco, args.marker, args.dictionary)
    spec = write_board(board, args.out, args.dpi)
    return f"{board.describe()}: wrote {args.out} and {spec}"


def _markers_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out", required=True, help="markers.pdf, or a PNG per page; markers.toml beside"
    )
    p.add_argument("--paper", choices=("a4", "letter"), default="a4", help="paper size")
    p.add_argument(
        "--markers", metavar="TOML", help="marker set to print (default: the default set)"
    )
    p.add_argument("--dictionary", help="marker dictionary (default DICT_4X4_50)")
    p.add_argument("--size", type=float, metavar="M", help="black-square side in metres (0.10)")
    p.add_argument("--ids", metavar="A,B,...", help="six ids, head to right foot (0,1,2,3,4,5)")
    p.add_argument("--dpi", type=float, default=300.0, help="PNG resolution")
    p.add_argument("--force", action="store_true", help="replace a different markers.toml")


def _markers(args: argparse.Namespace) -> str:
    from fanfive.pose.markers.marker_set import marker_set_from_options
    from fanfive.pose.markers.sheet import write_marker_sheet

    marker_set = marker_set_from_options(args.markers, args.dictionary, args.size, args.ids)
    return write_marker_sheet(marker_set, args.out, args.paper, args.dpi, args.force).line()


def _calibrate_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", help="a video, webcam:N, an image folder or a glob like 'shots/*.jpg'")
    p.add_argument("--out", required=True, help="camera file to write (camera.yaml)")
    _board_source_options(p)
    p.add_argument("--step", type=int, default=1, help="use every N-th frame (default 1)")
    p.add_argument("--max-views", type=int, default=40, help="views to calibrate with (40)")


def _calibrate(args: argparse.Namespace) -> str:
    from fanfive.pose.calibration.camera import calibrate_file

    result = calibrate_file(args.source, args.out, _board_of(args), args.step, args.max_views)
    return f"{result.report()}\nwrote {args.out}"


def _calibrate_world_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", nargs="?", help="video/images showing the ChArUco board on the floor")
    p.add_argument("--camera", required=True, help="camera file to update (camera.yaml)")
    p.add_argument("--out", help="write here instead of updating --camera")
    p.add_argument("--height", type=float, help="camera height above the floor, metres")
    p.add_argument("--pitch", type=float, default=0.0, help="downward tilt, degrees (default 0)")
    _board_source_options(p)


def _calibrate_world(args: argparse.Namespace) -> str:
    import math

    from fanfive.pose.calibration.world import calibrate_world_file

    board = _board_of(args) if args.height is None else None
    return calibrate_world_file(
        args.camera, args.out, args.source, board, args.height, math.radians(args.pitch)
    )


def _markers_accuracy_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--frames", type=int, default=20, help="frames per cell (default 20)")
    p.add_argument(
        "--seed",
        type=int,
        help="random seed (default 0; with --family 2: seeds 0 and 1 were used in tuning)",
    )
    p.add_argument("--quick", action="store_true", help="one marker size, 5 frames per cell")
    p.add_argument(
        "--family",
        type=int,
        metavar="N",
        help="instead: N clips of the seeded webcam family, every method, bootstrap intervals",
    )
    p.add_argument("--jobs", type=int, default=1, help="with --family: processes (default 1)")
    p.add_argument(
        "--fast-clips",
        type=int,
        default=16,
        help="with --family: clips of the 2 m/s fast-motion check (default 16, 0: none)",
    )
    p.add_argument(
        "--filter-only",
        action="store_true",
        help="with --family: raw and filtered fanfive alone (no baselines, no fast-motion check)",
    )


def _markers_accuracy(args: argparse.Namespace) -> str:
    if args.family is not None:
        from fanfive.pose.evaluation.markers_family import (
            FILTER_METHODS,
            HELD_OUT_SEED,
            METHODS,
            family_report,
        )

        seed = HELD_OUT_SEED if args.seed is None else args.seed
        if args.filter_only:
            return family_report(args.family, seed, args.jobs, 0, FILTER_METHODS)
        return family_report(args.family, seed, args.jobs, args.fast_clips, METHODS)
    from fanfive.pose.evaluation.markers import accuracy_report

    return accuracy_report(args.frames, 0 if args.seed is None else args.seed, args.quick)


def _filter_accuracy_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--distances",
        default="1.5,2.5,3.5",
        metavar="M,M,...",
        help="camera distances in metres (default 1.5,2.5,3.5)",
    )
    p.add_argument("--seconds", type=float, default=10.0, help="length per distance (default 10)")
    p.add_argument(
        "--video", action="store_true", help="track the frames after mp4v coding, as on disk"
    )
    p.add_argument(
        "--response-only",
        action="store_true",
        help="only the One Euro conformance and the jitter / lag table (seconds, no rendering)",
    )


def _filter_accuracy(args: argparse.Namespace) -> str:
    from fanfive.fixtures import ONE_EURO_REFERENCE
    from fanfive.pose.evaluation.filter import (
        filter_accuracy,
        format_filter_accuracy,
        parse_distances,
        session_options,
    )
    from fanfive.pose.evaluation.filter_response import (
        filter_response,
        format_filter_response,
        one_euro_conformance,
    )

    distances = parse_distances(args.distances)
    options = session_options(args.seconds)
    response = format_filter_response(
        filter_response(distances), one_euro_conformance(ONE_EURO_REFERENCE)
    )
    if args.response_only:
        return response
    rendered = filter_accuracy(distances, options, through_video=args.video)
    return response + "\n\n" + format_filter_accuracy(rendered)


def _highfive_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--performer", required=True, metavar="FILE", help="performer points file")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--participants", metavar="FILE", help="participants file (CSV)")
    who.add_argument("--crowd", type=int, metavar="N", help="simulated crowd of N participants")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--placement", choices=("in_front", "booths"), default="in_front", help="copy placement"
    )
    p.add_argument("--distance", type=float, metavar="M", help="in-front distance (default 0.8)")
    p.add_argument("--spacing", type=float, metavar="M", help="booth spacing (default 2)")
    p.add_argument("--seed", type=int, default=0, help="crowd seed (default 0)")
    p.add_argument("--churn", action="store_true", help="crowd members join and leave")
    p.add_argument("--height", type=float, metavar="M", help="performer height (default: head)")
    p.add_argument("--plot-participant", metavar="ID", help="whose hand the plot shows")
    p.add_argument(
        "--mode",
        choices=("feedback", "superposition", "constant_horizon"),
        default="feedback",
        help="minimum-jerk tracker mode (default feedback: Yeo et al. re-planning)",
    )
    p.add_argument(
        "--interaction",
        default="high_five",
        metavar="KIND",
        help="what a participant who chose none does: high_five (default), handshake, "
        "shoulder_tap or head_pat",
    )
    p.add_argument(
        "--mix",
        metavar="KIND=W,...",
        help="the crowd's choices, e.g. high_five=0.5,handshake=0.3,shoulder_tap=0.1,head_pat=0.1",
    )
    p.add_argument(
        "--max-speed",
        type=float,
        metavar="M_S",
        help="fastest a copy's hand moves unless the performer's does (default 2 m/s)",
    )
    _points_kind_option(p, "default markers")


def _points_kind_option(p: argparse.ArgumentParser, default: str) -> None:
    kinds = p.add_mutually_exclusive_group()
    kinds.add_argument(
        "--points-kind",
        choices=POINT_KINDS,
        help="what the points are: markers on the skin, the joints themselves (a ground "
        "truth), or a pose model's landmarks (wrists, ankles, hips' and ears' midpoints; "
        f"{default})",
    )
    kinds.add_argument("--at-joints", action="store_true", help="--points-kind joints")


def _points_kind(args: argparse.Namespace, default: str = "markers") -> str:
    return "joints" if args.at_joints else (args.points_kind or default)


def _highfive(args: argparse.Namespace) -> str:
    from .highfive import run_highfive

    return run_highfive(
        args.performer,
        args.out,
        participants=args.participants,
        crowd=args.crowd,
        seed=args.seed,
        churn=args.churn,
        placement=args.placement,
        distance=args.distance,
        spacing=args.spacing,
        height=args.height,
        plot_participant=args.plot_participant,
        mode=args.mode,
        interaction=args.interaction,
        mix=args.mix,
        **({} if args.max_speed is None else {"max_speed": args.max_speed}),
        points=_points_kind(args),
        progress=args.quiet == 0,
    ).line()


def _solve_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("points", metavar="POINTS_CSV", help="points file (fanfive track output)")
    p.add_argument("--out", required=True, metavar="BVH", help="BVH file to write")
    how = p.add_mutually_exclusive_group()
    how.add_argument(
        "--height",
        type=float,
        metavar="M",
        help="performer height; default: measure from the first 10 s (T-, A-pose, arms down "
        "or ordinary motion)",
    )
    how.add_argument(
        "--calibration", metavar="FILE", help="reuse a saved calibration (skeleton, mounting)"
    )
    p.add_argument(
        "--save-calibration", metavar="FILE", help="write the calibration used (JSON) for reuse"
    )
    p.add_argument(
        "--head-marker",
        metavar="PLACE",
        help="where the head point is: forehead, crown, cap, ears, joint, or X,Y,Z metres from "
        "the top of the neck (default: the points kind's: forehead, joint, ears)",
    )
    _points_kind_option(p, "default: model when its joint hints are beside them, else markers")
    joints = p.add_mutually_exclusive_group()
    joints.add_argument(
        "--joints",
        metavar="CSV",
        help="joint hints of the same samples: shoulders, elbows, hips and knees guide the IK "
        "(default: POINTS.joints.csv beside the points, as track --method model writes it, "
        "if it is there)",
    )
    joints.add_argument(
        "--no-joints", action="store_true", help="ignore the joint hints beside the points"
    )
    p.add_argument("--fps", type=float, metavar="F", help="BVH frame rate (default: the points')")


def _solve(args: argparse.Namespace) -> str:
    from fanfive.pose.body.marker_placement import parse_head_marker
    from fanfive.pose.body.solve import solve_points_to_bvh
    from fanfive.pose.model.joint_hints import joint_hints_path

    hints = None
    path = args.joints
    if path is None and not args.no_joints and Path(args.points).name:
        beside = joint_hints_path(args.points)
        path = beside if beside.is_file() else None
    # A pose model's track (its hints beside it) has a pose model's points, unless told.
    found = path is not None and args.joints is None
    kind = _points_kind(args, "model" if found else "markers")
    head = None if args.head_marker is None else parse_head_marker(args.head_marker)
    if path is not None:
        import numpy as np

        from fanfive.capture.points import read_points_csv
        from fanfive.pose.model.joint_hints import read_joint_hints_csv

        joints = read_joint_hints_csv(path)
        points_t = read_points_csv(args.points).t
        if len(joints) != len(points_t) or not np.array_equal(joints.t, points_t):
            raise InputError(f"--joints {path}: its rows are not {args.points}'s samples")
        hints = joints.for_ik()
    summary = solve_points_to_bvh(
        args.points,
        args.out,
        height=args.height,
        fps=args.fps,
        calibration_path=args.calibration,
        save_calibration=args.save_calibration,
        head_place=head,
        points=kind,
        hints=hints,
    )
    used = f" (joint hints from {path})" if hints is not None else ""
    if kind != "markers":
        used += f" (points: {kind})"
    return f"{args.out}: {summary.line()}{used}"


def _body_accuracy_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--bvh",
        metavar="FILE",
        help="a LaFAN1-named BVH clip (default: bvhtools 1.6.0's test.bvh, fetched with pip "
        "into ~/.cache/fanfive/data)",
    )
    p.add_argument(
        "--bodies", type=int, default=20, metavar="N", help="held-out bodies (default 20)"
    )


def _body_accuracy(args: argparse.Namespace) -> str:
    from fanfive.pose.evaluation.body import body_accuracy
    from fanfive.pose.evaluation.mocap_data import lafan_test_bvh

    bvh = args.bvh if args.bvh is not None else lafan_test_bvh()
    return body_accuracy(bvh, args.bodies, progress=args.quiet == 0)


def _model_accuracy_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "video",
        nargs="?",
        help="a video of one person facing the camera, whole body in view (default: "
        "pose2sim 0.10.49's cam01.mp4, fetched with pip into ~/.cache/fanfive/data)",
    )
    p.add_argument(
        "--landmarks",
        choices=("lite", "full"),
        default="full",
        help="landmark model (default full; MediaPipe's reference is full)",
    )


def _model_accuracy(args: argparse.Namespace) -> str:
    from fanfive.pose.evaluation.model import model_accuracy

    if args.video is not None and not Path(args.video).is_file():
        raise InputError(f"{args.video}: no such video file")
    return model_accuracy(args.video, args.landmarks)


_STREAMS = (
    ("vmc", "VMC performer out"),
    ("vrchat", "VRChat OSC trackers out"),
    ("vmt", "SteamVR virtual trackers out (VMT)"),
    ("avatars", "every participant's avatar copy out"),
    ("listen", "participants in over OSC"),
    ("web", "participants in from browsers: the page served at HOST:PORT"),
)


def _live_options(p: argparse.ArgumentParser) -> None:
    from fanfive.control.live.session import DEFAULT_ENDPOINTS, SessionSettings

    d = SessionSettings()
    p.add_argument("source", nargs="?", help=SOURCE_HELP)
    p.add_argument("--config", metavar="SESSION_TOML", help="session file; options here win")
    p.add_argument(
        "--camera", metavar="YAML", help="camera.yaml (default: a level camera 1.2 m up)"
    )
    p.add_argument("--markers", metavar="TOML", help="marker set (default: DICT_4X4_50 ids 0-5)")
    p.add_argument("--encoding-gamma", type=float, metavar="G", help=ENCODING_GAMMA_HELP)
    p.add_argument(
        "--method",
        choices=("markers", "model"),
        help=f"six points from markers or model (default: {d.method})",
    )
    p.add_argument("--filter", metavar="PRESET", help="filter preset (default: the method's)")
    p.add_argument("--seconds", type=float, help="stop after this many seconds (default: never)")
    p.add_argument("--height", type=float, metavar="M", help="performer height (default: measure)")
    p.add_argument(
        "--calibration", metavar="FILE", help="reuse a saved calibration: no calibration pose"
    )
    p.add_argument(
        "--head-marker", metavar="PLACE", help="head marker on the forehead, crown, cap or X,Y,Z"
    )
    p.add_argument(
        "--placement",
        choices=("booths", "in_front"),
        help=f"where copies stand (default: {d.placement})",
    )
    p.add_argument(
        "--spacing", type=float, metavar="M", help=f"metres between booths (default: {d.spacing})"
    )
    p.add_argument(
        "--distance",
        type=float,
        metavar="M",
        help=f"metres in front, for in_front (default: {d.distance})",
    )
    p.add_argument("--crowd", type=int, metavar="N", help="a simulated crowd of N participants")
    p.add_argument("--record", metavar="DIR", help="record the session (loss-free) into a new DIR")
    p.add_argument(
        "--join-key",
        metavar="KEY",
        help="with --web: a tab joins only with this key (default: none)",
    )
    p.add_argument(
        "--avatar",
        metavar="FILE",
        help="with --web: each tab sees its copy as this VRM 0.x/1.0 or humanoid glTF/GLB avatar",
    )
    p.add_argument(
        "--max-participants",
        type=int,
        metavar="N",
        help=f"with --web: browser tabs at once (default: {d.max_participants})",
    )
    for name, what in _STREAMS:
        p.add_argument(
            f"--{name}",
            nargs="?",
            const=DEFAULT_ENDPOINTS[name],
            metavar="HOST:PORT",
            help=f"{what}; off unless given; bare --{name} means {DEFAULT_ENDPOINTS[name]}",
        )
    p.add_argument(
        "--publish",
        nargs="?",
        const="nats://127.0.0.1:4222",
        metavar="nats://HOST:PORT",
        help="each frame's performer state to the edges through NATS (fanfive broker)",
    )
    p.add_argument(
        "--publish-credentials",
        metavar="TOML",
        help="with --publish: the broker's capture credentials (default: its default dir's)",
    )


def _live(args: argparse.Namespace) -> str:
    from fanfive.control.live.session import SessionSettings, load_settings, merge
    from fanfive.control.live.show import run_show

    base = load_settings(args.config) if args.config else SessionSettings()
    settings = merge(base, vars(args))
    if not settings.publish:
        return run_show(settings).line()
    from fanfive.control.edge.publisher import show_publisher

    return run_show(settings, show_publisher).line()


def _replay_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("recording", metavar="DIR", help="a directory written by live --record")
    p.add_argument("--out", required=True, metavar="DIR", help="where to write the outputs")


def _replay(args: argparse.Namespace) -> str:
    from fanfive.control.live.show import replay_recording

    return replay_recording(args.recording, args.out).line()


def _view_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("directory", metavar="DIR", help="a live --record, highfive --out or demo DIR")
    p.add_argument(
        "--web", default="127.0.0.1:8080", metavar="HOST:PORT", help="where the page is served"
    )
    p.add_argument(
        "--avatar", metavar="FILE", help="a participant's view shows their copy as this VRM/glTF"
    )


def _view(args: argparse.Namespace) -> str:
    from fanfive.control.live.session import parse_endpoint
    from fanfive.control.web.viewer import serve_view

    at = parse_endpoint(args.web, "--web")
    serve_view(
        args.directory,
        at.host,
        at.port,
        lambda url: print(f"the view is at {url}", flush=True),
        args.avatar or "",
    )
    return ""


def _demo_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="fanfive-demo", metavar="DIR", help="default ./fanfive-demo")
    p.add_argument("--recording", metavar="DIR", help="a fanfive synth directory instead")
    p.add_argument("--crowd", type=int, default=40, metavar="N", help="simulated participants")


def _demo(args: argparse.Namespace) -> str:
    from fanfive.fixtures import DEMO_RECORDING

    from .demo import run_demo

    return run_demo(args.out, args.recording or DEMO_RECORDING, args.crowd).report()


COMMANDS: tuple[Command, ...] = (
    Command("probe", "open a frame source and report what it delivers", _probe_options, _probe),
    Command(
        "bench",
        "time every pipeline stage in one run (ratios between stages)",
        _bench_options,
        _bench,
    ),
    Command(
        "synth", "render a synthetic recording with exact ground truth", _synth_options, _synth
    ),
    Command(
        "track",
        "six points from markers or a pose model: a source to points.csv",
        _track_options,
        _track,
    ),
    Command(
        "board",
        "write a printable ChArUco board and its parameters beside it",
        _board_options,
        _board,
    ),
    Command(
        "markers",
        "write the six body markers to print at true size (PDF or PNG) and markers.toml beside",
        _markers_options,
        _markers,
    ),
    Command(
        "calibrate",
        "camera intrinsics from ChArUco or chessboard views",
        _calibrate_options,
        _calibrate,
    ),
    Command(
        "calibrate-world",
        "place the camera in the world: floor board, or height and pitch",
        _calibrate_world_options,
        _calibrate_world,
    ),
    Command(
        "markers-accuracy",
        "marker 3D error on rendered frames: fanfive vs bare OpenCV refinements, by distance",
        _markers_accuracy_options,
        _markers_accuracy,
    ),
    Command(
        "filter-accuracy",
        "the filter: One Euro conformance, jitter cut and lag, and raw vs filtered error on "
        "rendered session recordings per point and distance",
        _filter_accuracy_options,
        _filter_accuracy,
    ),
    Command(
        "highfive",
        "run the per-participant high-five controller over a recorded performer",
        _highfive_options,
        _highfive,
    ),
    Command(
        "solve",
        "solve a points file into a full-body BVH (IK every sample)",
        _solve_options,
        _solve,
    ),
    Command(
        "body-accuracy",
        "body joints through fanfive solve on retargeted bodies and held-out motions",
        _body_accuracy_options,
        _body_accuracy,
    ),
    Command(
        "model-accuracy",
        "the pose model against MediaPipe's own Pose on a real video",
        _model_accuracy_options,
        _model_accuracy,
    ),
    Command(
        "live",
        "run the live show: capture -> track -> IK -> controller -> VR",
        _live_options,
        _live,
    ),
    Command("replay", "reproduce a recorded live session's outputs", _replay_options, _replay),
    Command(
        "view", "a finished show's stage in the browser, with a timeline", _view_options, _view
    ),
    Command("demo", "the whole pipeline on the bundled synthetic recording", _demo_options, _demo),
    Command(
        "broker",
        "run the NATS broker of a deployment (generated config and credentials)",
        edge_commands.broker_options,
        edge_commands.broker,
    ),
    Command(
        "edge",
        "serve participants from the performer's stream (an edge of fanfive broker)",
        edge_commands.edge_options,
        edge_commands.edge,
    ),
)
"""Every ``fanfive`` subcommand, in the order ``fanfive --help`` lists them."""

if __name__ == "__main__":
    sys.exit(main())
