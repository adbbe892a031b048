"""The command line under fuzzing: for every command, random mutations of valid arguments and
input files (missing, empty, truncated, wrong types, NaN/inf, non-UTF-8, huge values, folders
where files are expected) must end in exit 0, or exit 2 with exactly one line on stderr —
never a traceback, never an internal error (exit 70), never a hang, and never a result file
left half-written.

Most cases run in-process through the CLI's entry point (a subprocess each would take over an
hour); a sample runs as real subprocesses, where a traceback would show on stderr.
``FANFIVE_FUZZ_CASES`` and ``FANFIVE_FUZZ_SUBPROCESSES`` set how many: the defaults below keep
the suite within its time; ``FANFIVE_FUZZ_CASES=6000 pytest -n 0 -m slow
tests/control/commands/test_cli_fuzz.py`` is the full run (about 9 minutes here).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import random
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from fanfive.capture.points import write_points_csv
from fanfive.capture.synthetic.performer import Performer
from fanfive.control.commands import cli
from fanfive.control.participants.file import write_participants_csv
from fanfive.control.participants.table import ParticipantsSample

IN_PROCESS_CASES = int(os.environ.get("FANFIVE_FUZZ_CASES", "1500"))
SUBPROCESS_CASES = int(os.environ.get("FANFIVE_FUZZ_SUBPROCESSES", "150"))
CASE_SECONDS = 30
"""A case still running after this long is a hang (a value nothing bounds)."""
ALLOWED = {0, 2}
HEAVY = {"markers-accuracy", "filter-accuracy", "demo", "bench"}
"""Commands whose valid run takes seconds (accuracy harnesses, the demo, bench): drawn a fifth
as often as the others, so the fuzz spends its time on inputs rather than on whole runs."""


@dataclass(frozen=True)
class Inputs:
    """Valid input files for every command, made once."""

    root: Path
    video: Path
    camera: Path
    points: Path
    participants: Path
    session: Path
    recording: Path
    synth: Path


def _tiny_synth(out: Path, seconds: float) -> Path:
    from fanfive.capture.synthetic.recording import write_recording
    from fanfive.capture.synthetic.source import SynthOptions

    write_recording(
        out, SynthOptions(seconds=seconds, fps=10, size="160x120", script="session"), False
    )
    return out


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Inputs:
    root = tmp_path_factory.mktemp("fuzz-inputs")
    synth = _tiny_synth(root / "synth", 3.0)
    points = root / "points.csv"
    write_points_csv(points, Performer("session").truth(np.arange(0.0, 3.0, 0.1)))
    participants = root / "participants.csv"
    write_participants_csv(
        participants,
        [
            ParticipantsSample(
                t, ("a", "b"), np.array([[0, 1.6, 1.5], [1, 1.6, 1.5]]), np.full((2, 3), 1.2)
            )
            for t in np.arange(0.0, 3.0, 0.5)
        ],
    )
    session = root / "session.toml"
    session.write_text('source = "synthetic:seconds=0.5,size=64x48,fps=10"\nseconds = 0.5\n')
    recording = root / "recording"
    code = cli.main(
        ["live", "synthetic:seconds=2.5,size=160x120,fps=10", "--seconds", "2.5",
         "--crowd", "2", "--record", str(recording), "-q"]
    )  # fmt: skip
    assert code == 0
    return Inputs(
        root, synth / "video.mp4", synth / "camera.yaml", points, participants, session,
        recording, synth,
    )  # fmt: skip


def _bases(i: Inputs, out: Path) -> list[list[str]]:
    """One valid, quick argument list per command (``out``: a fresh output folder)."""
    return [
        ["probe", str(i.video), "--frames", "3", "--camera", str(i.camera)],
        ["probe", "synthetic:seconds=0.3,size=64x48"],
        ["synth", "--out", str(out / "s"), "--seconds", "0.2", "--fps", "5", "--size", "64x48"],
        ["track", str(i.video), "--camera", str(i.camera), "--out", str(out / "p.csv")],
        ["track", str(i.video), "--out", str(out / "r.csv"), "--raw", "--refinement", "subpix"],
        ["board", "--out", str(out / "board.png"), "--dpi", "30"],
        ["markers", "--out", str(out / "m.pdf"), "--size", "0.05", "--paper", "letter"],
        ["markers", "--out", str(out / "m.png"), "--dpi", "40", "--ids", "0,1,2,3,4,5"],
        ["calibrate", str(i.video), "--out", str(out / "c.yaml"), "--max-views", "4"],
        ["calibrate-world", "--camera", str(i.camera), "--height", "1.3",
         "--out", str(out / "w.yaml")],
        ["markers-accuracy", "--frames", "1"],
        ["filter-accuracy", "--distances", "2.5", "--seconds", "3"],
        ["highfive", "--performer", str(i.points), "--crowd", "3", "--out", str(out / "h")],
        ["highfive", "--performer", str(i.points), "--participants", str(i.participants),
         "--out", str(out / "h2"), "--placement", "booths"],
        ["solve", str(i.points), "--out", str(out / "x.bvh")],
        ["live", "synthetic:seconds=0.3,size=64x48,fps=10", "--seconds", "0.3"],
        ["live", "--config", str(i.session), "--crowd", "2"],
        ["replay", str(i.recording), "--out", str(out / "replay")],
        ["demo", "--recording", str(i.synth), "--out", str(out / "demo"), "--crowd", "2"],
        ["bench", "--quick", "osc", "ik"],
    ]  # fmt: skip


# ---- mutations -------------------------------------------------------------------------------

_VALUES = [
    "",
    " ",
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e308",
    "-1e308",
    "1e-320",
    "abc",
    "3x",
    "1,2,x",
    "0x10",
    "\x00",
    "é",
    "x" * 5000,
    "webcam:99",
    "rtsp://127.0.0.1:9/x",
    "synthetic:fps=0",
    "synthetic:bogus=1",
    "synthetic:size=1x1",
    "127.0.0.1:0",
    ":70000",
    "--help-me",
]
_OPTIONS = ["--out", "--camera", "--seconds", "--frames", "--fps", "--crowd", "--height",
            "--distances", "--placement", "--vmc", "--bogus", "-v", "-q"]  # fmt: skip


def _file_variants(rng: random.Random, src: Path, scratch: Path) -> Path:
    """A damaged copy of ``src``: empty, truncated, bytes flipped, NaN/inf in a number,
    non-UTF-8, a folder of that name, or missing."""
    scratch.mkdir(parents=True, exist_ok=True)
    dst = scratch / f"{rng.randrange(10**9)}{src.suffix}"
    kind = rng.choice(["empty", "truncate", "flip", "nan", "binary", "folder", "missing"])
    data = src.read_bytes() if src.is_file() else b""
    if kind == "empty":
        dst.write_bytes(b"")
    elif kind == "truncate":
        dst.write_bytes(data[: rng.randrange(max(1, len(data)))])
    elif kind == "flip" and data:
        b = bytearray(data)
        for _ in range(rng.randint(1, 20)):
            b[rng.randrange(len(b))] = rng.randrange(256)
        dst.write_bytes(bytes(b))
    elif kind == "nan" and data:
        text = data.decode("utf-8", "replace")
        numbers = [k for k, c in enumerate(text) if c.isdigit()]
        if numbers:
            k = rng.choice(numbers)
            text = text[:k] + rng.choice(["nan", "inf", "-inf", "1e999", "x"]) + text[k + 1 :]
        dst.write_text(text)
    elif kind == "binary":
        dst.write_bytes(bytes(rng.randrange(256) for _ in range(rng.randint(1, 3000))))
    elif kind == "folder":
        dst.mkdir()
    return dst  # "missing" (and an empty source): a path that does not exist


def _exists(arg: str) -> bool:
    try:
        return Path(arg).exists()
    except (OSError, ValueError):  # a name too long, a NUL byte
        return False


def _mutate(rng: random.Random, argv: list[str], scratch: Path) -> list[str]:
    """``argv`` with one to three random changes."""
    out = list(argv)
    for _ in range(rng.randint(1, 3)):
        k = rng.randrange(1, len(out) + 1)
        op = rng.random()
        if op < 0.35 and k < len(out) and _exists(out[k]):
            out[k] = str(_file_variants(rng, Path(out[k]), scratch))
        elif op < 0.6 and k < len(out):
            out[k] = rng.choice(_VALUES)
        elif op < 0.7 and k < len(out):
            del out[k]
        elif op < 0.8:
            out.insert(k, rng.choice(_OPTIONS))
        elif op < 0.9:
            out[k:k] = [rng.choice(_OPTIONS), rng.choice(_VALUES)]
        elif k < len(out):
            # non-UTF-8 bytes in an argument, as a shell passes them
            out[k] = os.fsdecode(os.fsencode(out[k]) + b"\xff\xfe")
    return out


def cli_bench_stages() -> set[str]:
    from fanfive.control.commands.bench import STAGES

    return set(STAGES)


def _cases(inputs: Inputs, n: int, seed: int) -> Iterator[tuple[int, list[str], Path]]:
    rng = random.Random(seed)
    for case in range(n):
        out = inputs.root / "out" / str(case)
        bases = _bases(inputs, out)
        weights = [0.2 if base[0] in HEAVY else 1.0 for base in bases]
        base = rng.choices(bases, weights)[0]
        argv = _mutate(rng, base, inputs.root / "scratch" / str(case))
        if argv[0] == "bench" and not any(a in cli_bench_stages() for a in argv):
            argv.append("osc")  # every stage at once is the bench smoke test's job (45 s)
        yield case, argv, out


class _Hang(BaseException):
    """A case over :data:`CASE_SECONDS` (a BaseException: the CLI's handlers let it by)."""


def _alarm(signum, frame):  # pragma: no cover - only on a hang
    raise _Hang


def _run_in_process(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(CASE_SECONDS)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                code = cli.main(argv)
            except SystemExit as done:  # argparse: --help, usage errors
                code = int(done.code or 0) if not isinstance(done.code, str) else 2
    except _Hang:
        code = -1
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
        logging.getLogger().handlers.clear()
    return code, err.getvalue()


def _no_partial_results(out: Path) -> list[str]:
    """Half-written result files left behind (partial files of an atomic write)."""
    return [str(p) for p in out.rglob(".*partial*")] if out.exists() else []


def _verdict(code: int, stderr: str, out: Path, command: str) -> str | None:
    if code == -1 and command in HEAVY:
        return None  # a harness given its default size runs for minutes: slow, not hung
    if code not in ALLOWED:
        return f"exit {code}"
    lines = [line for line in stderr.splitlines() if line.strip()]
    if "Traceback" in stderr:
        return "traceback"
    errors = [line for line in lines if " error" in line or "error:" in line]
    if code == 2 and len(errors) != 1:
        return f"{len(errors)} error lines"
    if left := _no_partial_results(out):
        return f"partial files {left}"
    return None


def _report(failures: list[tuple[int, str, list[str], str]]) -> None:
    if failures:
        shown = [f"case {c}: {why}: {argv}\n{err}" for c, why, argv, err in failures[:5]]
        pytest.fail(f"{len(failures)} failing cases; the first:\n" + "\n".join(shown))


@pytest.mark.slow
def test_fuzzed_command_lines_in_process_end_in_0_or_one_line_2(inputs, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)  # relative names a mutation makes land here
    monkeypatch.setattr(cli, "CRASH_DIR", tmp_path / "crashes")
    monkeypatch.setattr(cli, "_setup_logging", lambda verbose, quiet: None)
    failures, codes = [], {}
    for case, argv, out in _cases(inputs, IN_PROCESS_CASES, seed=1):
        code, stderr = _run_in_process(argv)
        codes[code] = codes.get(code, 0) + 1
        if (why := _verdict(code, stderr, out, argv[0])) is not None:
            failures.append((case, why, [a[:80] for a in argv], stderr[-1500:]))
        shutil.rmtree(out, ignore_errors=True)
    print(f"fuzz: {IN_PROCESS_CASES} in-process cases, exit codes {codes}")
    _report(failures)


@pytest.mark.slow
def test_fuzzed_command_lines_as_real_processes(inputs, tmp_path):
    env = {**os.environ, "HOME": str(tmp_path)}  # crash logs, if any, go here
    failures = []
    for case, argv, out in _cases(inputs, SUBPROCESS_CASES, seed=2):
        if any("\x00" in a for a in argv):
            continue  # no process can be given a NUL byte (the in-process cases try it)
        try:
            done = subprocess.run(
                [sys.executable, "-m", "fanfive.control", *argv],
                capture_output=True, env=env, timeout=CASE_SECONDS * 3, cwd=tmp_path,
            )  # fmt: skip
            code, stderr = done.returncode, done.stderr.decode("utf-8", "replace")
        except subprocess.TimeoutExpired:
            code, stderr = -1, ""
        if (why := _verdict(code, stderr, out, argv[0])) is not None:
            failures.append((case, why, [a[:80] for a in argv], stderr[-1500:]))
        shutil.rmtree(out, ignore_errors=True)
    _report(failures)
