"""``fanfive highfive``: run the high-five controller over a recorded performer and a participants
file or a simulated crowd, and write what every copy did.

Outputs in the output directory: ``avatars.csv`` and ``events.csv``
(:mod:`fanfive.control.outputs.avatars_file`), and ``highfive.png``: one participant's hand against
their copy's hand, in the copy's frame, with both speed profiles and the events.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import HEAD, read_points_csv
from fanfive.control.controller.contact import ContactEvents
from fanfive.control.controller.copies_controller import CopiesController, PerformerUnseen
from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.controller.high_five import HighFive
from fanfive.control.controller.interaction import CopyFrames
from fanfive.control.controller.placement import (
    DEFAULT_BOOTH_SPACING_M,
    DEFAULT_IN_FRONT_DISTANCE_M,
    placement_for,
    ring_slots,
)
from fanfive.control.crowd.simulated import CROWD_SPACING_M, SimulatedCrowd
from fanfive.control.outputs.avatars_file import AvatarsWriter
from fanfive.control.participants.file import read_participants_csv
from fanfive.pose.body.skeleton import BONE, Skeleton
from fanfive.pose.body.solve import solve_points

DEFAULT_HEIGHT_M = 1.7
"""Performer height when the points file never shows the head."""


@dataclass(frozen=True)
class HighFiveSummary:
    """What a run did.

    Attributes:
        frames: performer frames the controller ran; skipped: leading frames before the
            performer's waist and right hand were first seen.
        participants: distinct participants seen; most_present: most at once.
        events: every event of the run.
        plot_participant: whose hand the plot shows.
        avatars_csv, events_csv, plot: the files written.
    """

    frames: int
    skipped: int
    participants: int
    most_present: int
    events: ContactEvents
    plot_participant: str
    avatars_csv: Path
    events_csv: Path
    plot: Path

    def line(self) -> str:
        """One line for the terminal."""
        speeds = self.events.speed
        mean = f"{speeds.mean():.2f} m/s" if len(speeds) else "-"
        return (
            f"{self.frames} frames ({self.skipped} skipped), {self.participants} participants "
            f"(at most {self.most_present} at once), {len(self.events)} high-fives "
            f"(mean hand speed at contact {mean}); wrote {self.avatars_csv.parent}"
        )


def _height(head_y: np.ndarray) -> float:
    seen = head_y[np.isfinite(head_y)]
    if not seen.size:
        return DEFAULT_HEIGHT_M
    return float(np.median(seen)) / (Skeleton.from_height(1.0).rest_positions()[BONE["Head"], 1])


def run_highfive(
    performer: str | Path,
    out_dir: str | Path,
    *,
    participants: str | Path | None = None,
    crowd: int | None = None,
    seed: int = 0,
    churn: bool = False,
    placement: str = "in_front",
    distance: float | None = None,
    spacing: float | None = None,
    height: float | None = None,
    plot_participant: str | None = None,
    mode: str = "feedback",
    progress: bool = True,
) -> HighFiveSummary:
    """Run the controller at every performer frame of the points file ``performer`` with the
    participants of a participants file (``participants``) or a simulated crowd of ``crowd``
    (``seed``, ``churn``), and write ``avatars.csv``, ``events.csv`` and ``highfive.png`` into
    ``out_dir``. ``placement``: ``"in_front"`` (``distance`` m, default
    :data:`~fanfive.control.controller.placement.DEFAULT_IN_FRONT_DISTANCE_M`) or ``"booths"``
    (``spacing`` m apart: a ring for a file, a grid in front of the crowd). ``height``: the
    performer's, in metres (default from the head point). ``mode``: the minimum-jerk tracker's
    (:data:`fanfive.control.controller.minimum_jerk.MODES`). The performer's pose is solved as
    ``fanfive solve`` does, the markers' mounting measured over the first
    :data:`~fanfive.pose.body.solve.CALIBRATION_SECONDS` (the performer standing, hands apart)."""
    from tqdm import tqdm

    if (participants is None) == (crowd is None):
        raise InputError("give exactly one of --participants FILE and --crowd N")
    track = read_points_csv(performer)
    if len(track) == 0:
        raise InputError(f"{performer}: no performer samples")
    recording = read_participants_csv(participants) if participants is not None else None
    if recording is not None and len(recording.samples):
        first, last = float(recording.times[0]), float(recording.times[-1])
        if last < track.t[0] or first > track.t[-1]:
            raise InputError(
                f"{participants}: its times ({first:.3f} to {last:.3f} s) do not overlap the "
                f"performer's ({track.t[0]:.3f} to {track.t[-1]:.3f} s in {performer}); "
                "both files must share one time base"
            )
    sim = SimulatedCrowd(crowd, seed, churn=churn) if crowd is not None else None
    ids = recording.ids if recording is not None else ()
    known = ids if recording is not None else sim.ids  # type: ignore[union-attr]
    if plot_participant is not None and plot_participant not in known:
        raise InputError(
            f"--plot-participant {plot_participant}: no such participant "
            f"(ids: {', '.join(known[:3])}{' ...' if len(known) > 3 else ''})"
        )
    gap = spacing if spacing is not None else (CROWD_SPACING_M if sim else DEFAULT_BOOTH_SPACING_M)
    # As `fanfive solve`: the skeleton and the markers' mounting from the first seconds (a
    # pose held or ordinary motion), unless a height is given or nothing can be measured.
    try:
        solved = solve_points(track, height)
    except InputError:
        solved = solve_points(track, _height(track.positions[:, HEAD, 1]))
    skeleton, poses = solved.calibration.skeleton, solved.poses
    reach = DEFAULT_IN_FRONT_DISTANCE_M if distance is None else distance
    booths = sim.booth_slots(gap, reach) if sim else ring_slots(max(len(ids), 1), gap)
    controller = CopiesController(
        placement_for(placement, reach, booths), skeleton, [HighFive(mode=mode)]
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    events: list[ContactEvents] = []
    seen: dict[str, None] = {}
    most = frames = skipped = 0
    plot = _PlotTrace(plot_participant)
    with AvatarsWriter(out) as files:
        for i in tqdm(range(len(track)), desc="highfive", unit="frame", disable=not progress):
            t = float(track.t[i])
            sample = recording.sample(t) if recording is not None else sim.sample(t)  # type: ignore[union-attr]
            try:
                result = controller.update(t, track[i], sample, poses[i])
            except PerformerUnseen:
                skipped += 1
                continue
            frames += 1
            copies = result.copies
            seen.update(dict.fromkeys(copies.ids))
            most = max(most, len(copies))
            hands = controller.table.in_row_order(sample.right_hand)
            files.write(copies, hands, result.events)
            events.append(result.events)
            plot.add(copies, hands, controller, result.events)
    if frames == 0:
        raise InputError(f"{performer}: the performer's waist and right hand are never seen")
    if not seen:
        raise InputError(f"{participants}: no participant is present at any performer frame")
    png = out / "highfive.png"
    plot.write(png)
    return HighFiveSummary(
        frames,
        skipped,
        len(seen),
        most,
        ContactEvents.concat(events),
        plot.pid or "",
        files.avatars_csv,
        files.events_csv,
        png,
    )


_TRACE_KEYS = ("t", "copy", "theirs", "target", "ev")
PLOT_CANDIDATES = 64
"""Participants traced for the plot when none is named: the first this many to join; the plot
shows the one of them with the most high-fives."""


class _PlotTrace:
    """Participants' hands and their copies' hands over the run, in each copy's frame: the
    named participant's, or the first :data:`PLOT_CANDIDATES`' (the plot then shows the one
    with the most events)."""

    def __init__(self, pid: str | None) -> None:
        self.named = pid
        self.traces: dict[str, dict[str, list]] = {}

    def _traced(self, ids: tuple[str, ...]) -> list[str]:
        """Who of ``ids`` is traced, starting a trace for a newly joined candidate."""
        candidates = [self.named] if self.named is not None else ids
        for pid in candidates:
            if len(self.traces) >= PLOT_CANDIDATES:
                break
            if pid in ids:
                self.traces.setdefault(pid, {k: [] for k in _TRACE_KEYS})
        return [pid for pid in ids if pid in self.traces]

    def add(
        self,
        copies: CopyPoses,
        hands: np.ndarray,
        controller: CopiesController,
        events: ContactEvents,
    ) -> None:
        """Record this frame; ``hands``: (N, 3) participants' right hands in row order."""
        pids = self._traced(copies.ids)
        if not pids:
            return
        rows = controller.table.rows(pids)
        frame = CopyFrames(copies.roots[rows], copies.body_yaw[rows])
        mine = frame.to_local(copies.right_hand[rows])
        theirs = frame.to_local(hands[rows])
        aim = frame.to_local(copies.right_hand_target[rows])
        for k, pid in enumerate(pids):
            trace = self.traces[pid]
            trace["t"].append(copies.t)
            trace["copy"].append(mine[k])
            trace["theirs"].append(theirs[k])
            trace["target"].append(aim[k])
        for te, p in zip(events.t.tolist(), events.participant, strict=True):
            if p in self.traces:
                self.traces[p]["ev"].append(te)

    @property
    def pid(self) -> str | None:
        """Whose hand the plot shows: the named participant, else the traced one with the most
        events (the first to join among equals)."""
        if self.named is not None or not self.traces:
            return self.named
        return max(self.traces, key=lambda p: len(self.traces[p]["ev"]))

    def write(self, path: Path) -> None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        empty: dict[str, list] = {k: [] for k in _TRACE_KEYS}
        trace = self.traces.get(self.pid or "", empty)
        events = trace["ev"]
        fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
        t = np.array(trace["t"])
        mine = np.array(trace["copy"]).reshape(-1, 3)
        theirs = np.array(trace["theirs"]).reshape(-1, 3)
        target = np.array(trace["target"]).reshape(-1, 3)
        for k, name in enumerate(("x (right)", "y (up)", "z (toward participant)")):
            axes[k].plot(t, theirs[:, k], label="participant's hand")
            axes[k].plot(t, mine[:, k], label="avatar copy's hand (after IK)")
            axes[k].plot(t, target[:, k], ":", label="avatar hand target")
            axes[k].set_ylabel(f"{name} [m]")
        axes[0].legend(loc="upper right")
        for series, label in ((theirs, "participant's hand"), (mine, "avatar copy's hand")):
            if len(t) > 1:
                speed = np.linalg.norm(np.gradient(series, t, axis=0), axis=1)
                axes[3].plot(t, speed, label=label)
        axes[3].set_ylabel("speed [m/s]")
        axes[3].set_xlabel("t [s]")
        for ax in axes:
            for te in events:
                ax.axvline(te, color="k", lw=0.8, ls="--")
        fig.suptitle(f"high-five, participant {self.pid} (copy frame; dashed: events)")
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
