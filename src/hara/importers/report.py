"""What an importer assumed, mapped and left out: returned as data and printed for the user.

Every importer returns an :class:`ImportReport` with its result. Nothing an importer decides
on its own (units, frame rate, axis convention, which body is which object, what it
dropped) stays hidden: each decision is an :class:`Assumption` that names what it was based
on and the option that overrides it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
