"""``fanfive highfive``: run the copies' controller over a recorded performer and a participants
file or a simulated crowd, and write what every copy did. Each participant's copy does the
interaction they chose (the file's ``interaction`` column, the crowd's ``--mix``), else
``--interaction`` (default high-five).

Outputs in the output directory: ``avatars.csv`` and ``events.csv``
(:mod:`fanfive.control.outputs.avatars_file`), and ``highfive.png``: one participant's hand against
their copy's hand, in the copy's frame, with both speed profiles and the events; the legend names
the copy's interaction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fanfive.capture.errors import InputError
from fanfive.capture.points import HEAD, read_points_csv
from fanfive.control.controller.chosen import ChosenInteractions
from fanfive.control.controller.contact import ContactEvents
from fanfive.control.controller.copies_controller import CopiesController, PerformerUnseen
from fanfive.control.controller.copy_poses import CopyPoses
from fanfive.control.controller.interaction import CopyFrames
from fanfive.control.controller.minimum_jerk import HUMAN_PEAK_SPEED_M_S
from fanfive.control.controller.placement import (
    DEFAULT_BOOTH_SPACING_M,
    DEFAULT_IN_FRONT_DISTANCE_M,
    placement_for,
    ring_slots,
)
from fanfive.control.crowd.simulated import CROWD_SPACING_M, SimulatedCrowd, parse_mix
from fanfive.control.outputs.avatars_file import AvatarsWriter
from fanfive.control.participants.file import read_participants_csv
from fanfive.control.participants.table import INTERACTION_KINDS, interaction_code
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
        return (
            f"{self.frames} frames ({self.skipped} skipped), {self.participants} participants "
            f"(at most {self.most_present} at once), {event_counts(self.events)}; "
            f"wrote {self.avatars_csv.parent}"
        )


def event_counts(events: ContactEvents) -> str:
    """``"12 high-fives (mean hand speed at contact 1.10 m/s), 3 handshakes (mean grip 1.4 s),
    2 shoulder taps (5 taps), 1 head pat (4 strokes)"``: every kind, high-fives always."""
    kinds = np.array(events.kind, dtype=object)
    parts = []
    for kind, name, detail in (
        ("highfive", "high-five", ""),
        ("handshake", "handshake", "grip"),
        ("shoulder_tap", "shoulder tap", "taps"),
        ("head_pat", "head pat", "strokes"),
    ):
        mine = kinds == kind
        k = int(mine.sum())
        if kind != "highfive" and not k:
            continue
        plural = "" if k == 1 else ("es" if name.endswith("h") else "s")
        if kind == "highfive":
            mean = f"{events.speed[mine].mean():.2f} m/s" if k else "-"
            parts.append(f"{k} {name}{plural} (mean hand speed at contact {mean})")
        elif detail == "grip":
            grip = (events.end - events.t)[mine].mean()
            parts.append(f"{k} {name}{plural} (mean grip {grip:.1f} s)")
        else:
            parts.append(f"{k} {name}{plural} ({int(events.count[mine].sum())} {detail})")
    return ", ".join(parts)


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
    interaction: str = "high_five",
    mix: str | None = None,
    max_speed: float | None = HUMAN_PEAK_SPEED_M_S,
    points: str = "markers",
    progress: bool = True,
) -> HighFiveSummary:
    """Run the controller at every performer frame of the points file ``performer`` with the
    participants of a participants file (``participants``) or a simulated crowd of ``crowd``
    (``seed``, ``churn``), and write ``avatars.csv``, ``events.csv`` and ``highfive.png`` into
    ``out_dir``. ``placement``: ``"in_front"`` (``distance`` m, default
    :data:`~fanfive.control.controller.placement.DEFAULT_IN_FRONT_DISTANCE_M`) or ``"booths"``
    (``spacing`` m apart: a ring for a file, a grid in front of the crowd). ``height``: the
    performer's, in metres (default from the head point). ``mode``: the minimum-jerk tracker's
    (:data:`fanfive.control.controller.minimum_jerk.MODES`). ``interaction``: what a participant
    who chose nothing does (:data:`~fanfive.control.participants.table.INTERACTION_KINDS`);
    ``mix``: the crowd's choices (``"high_five=0.5,handshake=0.3,..."``); ``max_speed``: the
    copies' hand speed limit, m/s (``None``: none; only the "feedback" mode has one);
    ``points``: what the performer's points are
    (:data:`~fanfive.pose.body.marker_placement.POINT_KINDS`). The performer's pose is solved
    as ``fanfive solve`` does (:func:`~fanfive.pose.body.solve.solve_points`)."""
    from tqdm import tqdm

    if (participants is None) == (crowd is None):
        raise InputError("give exactly one of --participants FILE and --crowd N")
    interaction_code(interaction, "--interaction")
    if mix is not None and crowd is None:
        raise InputError("--mix is the simulated crowd's: give it with --crowd N")
    if max_speed is not None and not (max_speed > 0 and np.isfinite(max_speed)):
        raise InputError(f"--max-speed must be a positive speed in m/s, got {max_speed}")
    crowd_mix = parse_mix(mix) if mix is not None else None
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
    sim = SimulatedCrowd(crowd, seed, churn=churn, mix=crowd_mix) if crowd is not None else None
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
        solved = solve_points(track, height, points=points)
    except InputError:
        solved = solve_points(track, _height(track.positions[:, HEAD, 1]), points=points)
    skeleton, poses = solved.calibration.skeleton, solved.poses
    reach = DEFAULT_IN_FRONT_DISTANCE_M if distance is None else distance
    booths = sim.booth_slots(gap, reach) if sim else ring_slots(max(len(ids), 1), gap)
    chosen = ChosenInteractions(
        default=interaction, max_speed=max_speed if mode == "feedback" else None, mode=mode
    )
    controller = CopiesController(placement_for(placement, reach, booths), skeleton, [chosen])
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
        closed = controller.finish()
        files.write_events(closed)
        events.append(closed)
        plot.add_events(closed)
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


_TRACE_KEYS = ("t", "copy", "theirs", "target", "ev", "end", "kind")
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
        codes = None if copies.interaction is None else copies.interaction[rows]
        for k, pid in enumerate(pids):
            trace = self.traces[pid]
            trace["t"].append(copies.t)
            trace["copy"].append(mine[k])
            trace["theirs"].append(theirs[k])
            trace["target"].append(aim[k])
            trace["kind"].append(INTERACTION_KINDS[codes[k]] if codes is not None else "high_five")
        self.add_events(events)

    def add_events(self, events: ContactEvents) -> None:
        """Events of traced participants (start and end)."""
        for te, end, p in zip(
            events.t.tolist(), events.end.tolist(), events.participant, strict=True
        ):
            if p in self.traces:
                self.traces[p]["ev"].append(te)
                self.traces[p]["end"].append(end)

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
        kinds = list(dict.fromkeys(trace["kind"])) or ["high_five"]
        doing = " then ".join(k.replace("_", " ") for k in kinds)
        for k, name in enumerate(("x (right)", "y (up)", "z (toward participant)")):
            axes[k].plot(t, theirs[:, k], label="participant's hand")
            axes[k].plot(t, mine[:, k], label=f"avatar copy's hand (after IK), {doing}")
            axes[k].plot(t, target[:, k], ":", label=f"avatar hand target, {doing}")
            axes[k].set_ylabel(f"{name} [m]")
        axes[0].legend(loc="upper right")
        for series, label in ((theirs, "participant's hand"), (mine, "avatar copy's hand")):
            if len(t) > 1:
                speed = np.linalg.norm(np.gradient(series, t, axis=0), axis=1)
                axes[3].plot(t, speed, label=label)
        axes[3].set_ylabel("speed [m/s]")
        axes[3].set_xlabel("t [s]")
        for ax in axes:
            for te, end in zip(events, trace["end"], strict=True):
                ax.axvline(te, color="k", lw=0.8, ls="--")
                if end > te:
                    ax.axvspan(te, end, color="k", alpha=0.08)
        plural = "" if len(events) == 1 else "s"
        fig.suptitle(
            f"{doing}, participant {self.pid}: {len(events)} event{plural} "
            "(copy frame; dashed: event start, shaded: until its end)"
        )
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
