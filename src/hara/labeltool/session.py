"""One session opened for labeling: its editor, autosave journal, pre-labels and saving (no Qt).

>>> session, recording = LabelSession.open("session_000.h5")     # doctest: +SKIP
>>> session.editor.split(12.5)                                   # doctest: +SKIP
>>> session.autosaver.tick()                                     # doctest: +SKIP
>>> session.save()                                               # doctest: +SKIP
"""

from __future__ import annotations

import datetime
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hara.errors import HaraInputError
from hara.labels import Segments, read_labels_csv, write_labels_csv
from hara.labeltool.journal import Autosaver, JournalEntry, pending_journal, remove_journal
from hara.labeltool.model import LabelEditor
from hara.labeltool.prelabel import PreLabels, header_span
from hara.recording import Recording
from hara.recording_file import RecordingHeader, is_recording_file, read_recording, read_recording_header, write_labels


@dataclass
class LabelSession:
    """The labeling state of one session file.

    Attributes
    ----------
    path : Path
    editor : LabelEditor
    autosaver : Autosaver
    start_s, end_s : float
        The span the labels cover, seconds.
    journal : JournalEntry or None
        Unsaved edits found on opening, until restored or discarded.
    journal_problem : str or None
        Why a journal found on opening could not be read (it is left in place).
    prelabels : PreLabels or None
        A model's labeling, shown beneath the labels.
    has_file_labels : bool
        Whether the file carried labels a person made (:func:`has_person_labels`) when opened.
    header : RecordingHeader or None
        The file's header as read on opening (scene, frame count and span).
    """

    path: Path
    editor: LabelEditor
    autosaver: Autosaver
    start_s: float
    end_s: float
    journal: JournalEntry | None = None
    journal_problem: str | None = None
    prelabels: PreLabels | None = None
    has_file_labels: bool = False
    header: RecordingHeader | None = None

    @classmethod
    def open(cls, path: str | Path, *, autosave_interval_s: float | None = None) -> tuple[LabelSession, Recording]:
        """Read a session file and set up its editor from the file's labels (one background segment if none).

        Raises
        ------
        HaraInputError
            When the file is not a readable recording, or has no frames and no labels.
        """
        session, _ = cls.open_header(path, autosave_interval_s=autosave_interval_s)
        return session, read_recording(path)

    @classmethod
    def open_header(cls, path: str | Path, *,
                    autosave_interval_s: float | None = None) -> tuple[LabelSession, RecordingHeader]:
        """Set up the session from the file's header (scene, labels, frame span), without reading its frames.

        What :meth:`open` sets up, in the time the header takes to read: the window opens with
        this and reads the frames (:func:`hara.recording_file.read_recording`) in the background.

        Raises
        ------
        HaraInputError
            When the file is not a readable recording, or has no frames and no labels.
        """
        path = Path(path)
        header = read_recording_header(path)
        try:
            start, end = header_span(header)
        except HaraInputError as exc:
            raise HaraInputError(f"{path}: {exc}") from exc
        editor = LabelEditor(header.labels or Segments.single(start, end))
        autosaver = Autosaver(editor, path) if autosave_interval_s is None else Autosaver(
            editor, path, interval_s=autosave_interval_s)
        session = cls(path, editor, autosaver, start, end, has_file_labels=has_person_labels(header.labels),
                      header=header)
        try:
            session.journal = pending_journal(path, header.labels)
        except HaraInputError as exc:
            session.journal_problem = str(exc)
        return session, header

    @property
    def name(self) -> str:
        return self.path.name

    def restore_journal(self) -> str:
        """Take the journal's labels, as one undoable edit (undo returns to the file's labels)."""
        if self.journal is None:
            raise HaraInputError(f"{self.path}: there is no journal to restore.")
        entry, self.journal = self.journal, None
        when = datetime.datetime.fromtimestamp(entry.written_unix).strftime("%Y-%m-%d %H:%M:%S")
        return self.editor.replace(entry.segments, confidence=entry.confidence,
                                   description=f"restored the unsaved labels of {when}")

    def discard_journal(self) -> None:
        """Drop the journal's edits: the file's labels stay."""
        self.journal = None
        remove_journal(self.path)

    def apply_prelabels(self, prelabels: PreLabels) -> str:
        """Start from a model's labeling (one undoable edit) and keep it for the rows beneath the labels."""
        self.prelabels = prelabels
        return self.editor.replace(prelabels.segments, confidence=prelabels.confidence,
                                   description=f"pre-labeled by {prelabels.model or 'the model'} "
                                               f"({len(prelabels.segments)} segments)")

    def save(self) -> str:
        """Store the labels in the session file (atomically) and remove the journal.

        Raises
        ------
        HaraInputError
            When the file cannot be written.
        """
        write_labels(self.path, self.editor.segments())
        self.editor.mark_saved()
        self.autosaver.saved()
        return f"saved {len(self.editor)} segments to {self.path.name}"

    def export_csv(self, path: str | Path) -> str:
        """Write the labels as CSV (``start_s,end_s,label``), replacing the file."""
        write_labels_csv(path, self.editor.segments(), force=True)
        return f"exported {len(self.editor)} segments to {Path(path).name}"

    def import_csv(self, path: str | Path) -> str:
        """Take the labels of a CSV file (one undoable edit); gaps become the background label.

        Raises
        ------
        HaraInputError
            For a CSV file that cannot be read (the message names the row).
        """
        segments = read_labels_csv(path, vocabulary=self.editor.vocabulary, duration_s=self.end_s)
        return self.editor.replace(segments, description=f"imported {len(segments)} segments from {Path(path).name}")


def session_paths(path: str | Path) -> list[Path]:
    """The sessions ``path`` names: itself for a file, the recording files of a folder (by name).

    Raises
    ------
    HaraInputError
        When ``path`` does not exist, or is a folder without session files.
    """
    path = Path(path)
    if path.is_dir():
        found = sorted(p for p in path.glob("*.h5") if is_recording_file(p))
        if not found:
            raise HaraInputError(f"{path}: the folder holds no session files (*.h5 hara recordings).")
        return found
    if not path.exists():
        raise HaraInputError(f"{path}: no such session file or folder.")
    return [path]


def has_person_labels(labels: Segments | None) -> bool:
    """Whether labels are a person's work: anything but none or one background segment."""
    return labels is not None and not (len(labels) == 1 and labels.label_ids[0] == labels.vocabulary.background_id)


#: Makes a session's pre-labels from its recording (a model's, or a predictions file's).
PreLabeler = Callable[[Recording], PreLabels]
