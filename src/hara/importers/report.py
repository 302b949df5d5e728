"""What an importer assumed, mapped and left out: returned as data and printed for the user.

Every importer returns an :class:`ImportReport` with its result. Nothing an importer decides
on its own (units, frame rate, axis convention, which body is which object, what it
dropped) stays hidden: each decision is an :class:`Assumption` that names what it was based
on and the option that overrides it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from hara.recording import Recording


@dataclass(frozen=True)
class Assumption:
    """One decision an importer made about its input.

    Attributes
    ----------
    topic : str
        What was decided: "length units", "frame rate", "up axis", ...
    value : str
        The decision, in words ("millimetres", "120 Hz", "y up, rotated to z up").
    basis : str
        What it rests on: "the header's 'Length Units'", "guessed from magnitudes", ...
    override : str
        The option (CLI) or keyword (API) that changes it; empty when nothing does.
    guessed : bool
        True when the value was not stated by the file but inferred.
    """

    topic: str
    value: str
    basis: str
    override: str = ""
    guessed: bool = False

    def format(self) -> str:
        mark = "guessed" if self.guessed else "assumed"
        tail = f"; override with {self.override}" if self.override else ""
        return f"  {mark:<8} {self.topic}: {self.value} ({self.basis}{tail})"


@dataclass(frozen=True)
class ImportReport:
    """What an import read, assumed, mapped and left out.

    Attributes
    ----------
    importer : str
        "motive-csv", "pupil-export", "pupil-raw", "table", "rosbag", "labels".
    source : str
        The file or folder read.
    frames : int
        Motion-capture frames produced (gaze samples for a gaze import, segments for labels).
    frame_rate_hz : float
        The rate of those frames or samples (0 when it does not apply).
    assumptions : tuple of Assumption
    mapped : tuple of (str, str)
        Source body -> target ("object cup", "joint RHand").
    untracked : tuple of str
        Scene objects and joints that no source body fills (their poses are NaN).
    dropped : tuple of str
        What the file holds that was not imported, and why.
    notes : tuple of str
        Anything else the user should know (counts, gaps, ranges).
    """

    importer: str
    source: str
    frames: int = 0
    frame_rate_hz: float = 0.0
    assumptions: tuple[Assumption, ...] = ()
    mapped: tuple[tuple[str, str], ...] = ()
    untracked: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default_factory=tuple)

    def assumption(self, topic: str) -> Assumption:
        """The assumption about ``topic``; KeyError when the importer made none."""
        for item in self.assumptions:
            if item.topic == topic:
                return item
        raise KeyError(f"The {self.importer} import made no assumption about {topic!r}.")

    def format(self) -> str:
        """The report as short text for a terminal."""
        rate = f" at {self.frame_rate_hz:.6g} Hz" if self.frame_rate_hz > 0 else ""
        lines = [f"{self.importer}: {self.source}: {self.frames} {self._unit()}{rate}"]
        lines += [a.format() for a in self.assumptions]
        for body, target in self.mapped:
            lines.append(f"  mapped   {body} -> {target}")
        if self.untracked:
            lines.append(f"  untracked (NaN): {', '.join(self.untracked)}")
        lines += [f"  dropped  {item}" for item in self.dropped]
        lines += [f"  note     {item}" for item in self.notes]
        return "\n".join(lines)

    def summary(self) -> str:
        """One line for the recording's metadata."""
        assumed = "; ".join(f"{a.topic}={a.value}" for a in self.assumptions)
        return f"{self.importer} from {self.source}: {self.frames} {self._unit()}; {assumed}"

    def _unit(self) -> str:
        return {"labels": "segments", "pupil-export": "gaze samples", "pupil-raw": "gaze samples"}.get(
            self.importer, "frames"
        )


@dataclass(frozen=True)
class ImportResult:
    """A recording made (or extended) by an importer, and the report of what it did."""

    recording: Recording
    report: ImportReport


#: A gap longer than this is a real loss of tracking, better left untracked than bridged (seconds).
BRIDGE_AT_MOST_S = 0.5


def gap_note(tracks: Sequence[tuple[str, npt.ArrayLike]], max_gap_s: float, *, option: str) -> str | None:
    """One line on the gaps between a body's samples that resampling leaves untracked, and the setting to bridge them.

    Parameters
    ----------
    tracks : sequence of (str, array_like)
        Per body its name and its sample times (seconds).
    max_gap_s : float
        The longest gap the resampling interpolates across.
    option : str
        Where the setting goes (``"max_gap_s: in the bag map"``).

    Returns
    -------
    str or None
        None when no gap is left.
    """
    lengths, counts = [], {}
    for name, times in tracks:
        steps = np.diff(np.sort(np.asarray(times, dtype=np.float64)))
        left = steps[steps > max_gap_s]
        if left.size:
            lengths.append(left)
            counts[name] = int(left.size)
    if not lengths:
        return None
    gaps = np.concatenate(lengths)
    worst = ", ".join(f"{name} {count}" for name, count in sorted(counts.items(), key=lambda kv: -kv[1])[:3])
    text = (f"{gaps.size} gap{'' if gaps.size == 1 else 's'} over {1000 * max_gap_s:.0f} ms left untracked (median {1000 * np.median(gaps):.0f} ms, "
            f"longest {gaps.max():.2f} s; {worst})")
    bridge = float(np.ceil(np.quantile(gaps, 0.9) * 100.0) / 100.0)
    if bridge <= BRIDGE_AT_MOST_S:
        return f"{text}: {option} {bridge:g} would bridge 90 % of them"
    return f"{text}: most last over {BRIDGE_AT_MOST_S:g} s, real losses of tracking better left untracked"
