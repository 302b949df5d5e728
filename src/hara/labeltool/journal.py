"""Never lose labeling work: the autosave journal beside a session file.

While a session is edited, :class:`Autosaver` writes the editor's labels to
``SESSION.h5.labels-journal.json`` at most ``interval_s`` after each change (the window ticks it
four times a second, so an edit reaches the disk within about 1.25 s). Each write is atomic: a
temporary file in the same folder, flushed to disk, renamed over the journal, so a crash at any
moment leaves the previous journal or the new one. Saving into the session file
(:func:`hara.recording_file.write_labels`, itself atomic) removes the journal. On opening,
:func:`pending_journal` finds a journal that holds other labels than the file and is newer
than it: the edits of a session that crashed or was closed unsaved.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.atomic_files import write_text_atomically
from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.labeltool.model import LabelEditor

JOURNAL_FORMAT = "hara-labels-journal"
JOURNAL_VERSION = 1
JOURNAL_SUFFIX = ".labels-journal.json"
#: Longest time a change waits before the autosaver writes it, seconds.
AUTOSAVE_INTERVAL_S = 1.0


def journal_path(session_path: str | Path) -> Path:
    """Where the journal of ``session_path`` lives: beside it, named after it."""
    session = Path(session_path)
    return session.with_name(session.name + JOURNAL_SUFFIX)


@dataclass(frozen=True)
class JournalEntry:
    """What a journal holds: the labels, their confidence, and when and at which revision they were written.

    Attributes
    ----------
    segments : Segments
    confidence : ndarray, shape (K,)
        NaN where unknown.
    revision : int
        The editor's revision when written.
    written_unix : float
        Wall-clock time of the write, seconds since the Unix epoch.
    session : str
        The session file's name.
    """

    segments: Segments
    confidence: NDArray[np.float64]
    revision: int
    written_unix: float
    session: str


def write_journal(path: str | Path, segments: Segments, *, confidence: npt.ArrayLike, revision: int,
                  session: str) -> None:
    """Write a journal atomically (temporary file, fsync, rename).

    Raises
    ------
    HaraInputError
        When the folder is not writable.
    """
    path = Path(path)
    values = np.asarray(confidence, dtype=np.float64)
    payload = {
        "format": JOURNAL_FORMAT,
        "format_version": JOURNAL_VERSION,
        "session": session,
        "revision": int(revision),
        "written_unix": time.time(),
        "vocabulary": list(segments.vocabulary.names),
        "background": segments.vocabulary.background,
        "boundaries_s": segments.boundaries_s.tolist(),
        "label_ids": segments.label_ids.tolist(),
        "confidence": [None if not np.isfinite(c) else float(c) for c in values],
    }
    try:
        write_text_atomically(path, json.dumps(payload, separators=(",", ":")), durable=True)
    except OSError as exc:
        raise HaraInputError(f"{path}: cannot write the labels journal ({exc}).") from exc


def read_journal(path: str | Path) -> JournalEntry:
    """Read a journal.

    Raises
    ------
    HaraInputError
        When it is missing, not JSON, of another format, or its labels are invalid.
    """
    path = Path(path)
    try:
        data: Any = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise HaraInputError(f"{path}: no such labels journal.") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise HaraInputError(f"{path}: the labels journal is damaged ({exc}).") from exc
    if not isinstance(data, dict) or data.get("format") != JOURNAL_FORMAT:
        raise HaraInputError(f"{path}: not a hara labels journal (its 'format' is not {JOURNAL_FORMAT!r}).")
    if data.get("format_version") != JOURNAL_VERSION:
        raise HaraInputError(f"{path}: labels journal version {data.get('format_version')!r} is not supported; "
                             f"this hara reads version {JOURNAL_VERSION}.")
    try:
        vocabulary = LabelVocabulary(tuple(str(n) for n in data["vocabulary"]), str(data["background"]))
        segments = Segments(np.array(data["boundaries_s"], dtype=np.float64),
                            np.array(data["label_ids"], dtype=np.int64), vocabulary)
        confidence = np.array([np.nan if c is None else c for c in data["confidence"]], dtype=np.float64)
        if confidence.shape != (len(segments),):
            raise HaraInputError(f"one confidence per segment ({len(segments)}) expected, got {confidence.size}")
        return JournalEntry(segments, confidence, int(data["revision"]), float(data["written_unix"]),
                            str(data.get("session", "")))
    except (KeyError, TypeError, ValueError) as exc:
        raise HaraInputError(f"{path}: the labels journal is damaged ({exc}).") from exc


def same_labels(a: Segments | None, b: Segments | None) -> bool:
    """Whether two labelings are equal: vocabulary, boundaries and label ids."""
    if a is None or b is None:
        return a is b
    return (a.vocabulary == b.vocabulary and np.array_equal(a.boundaries_s, b.boundaries_s)
            and np.array_equal(a.label_ids, b.label_ids))


def pending_journal(session_path: str | Path, file_labels: Segments | None) -> JournalEntry | None:
    """The journal of ``session_path`` when it holds edits the file lacks; None otherwise.

    A journal equal to the file's labels is left from a save that crashed before removing it,
    and is removed. A journal older than the file is kept but not offered: the file was
    written (by another tool) after it.

    Raises
    ------
    HaraInputError
        When the journal is damaged (it is left where it is).
    """
    path = journal_path(session_path)
    if not path.exists():
        return None
    entry = read_journal(path)
    if same_labels(entry.segments, file_labels):
        path.unlink(missing_ok=True)
        return None
    if path.stat().st_mtime_ns < Path(session_path).stat().st_mtime_ns:
        return None
    return entry


def remove_journal(session_path: str | Path) -> None:
    """Remove the journal of ``session_path`` (after a save, or when its edits are discarded)."""
    journal_path(session_path).unlink(missing_ok=True)


class Autosaver:
    """Writes an editor's labels to the session's journal soon after every change.

    Parameters
    ----------
    editor : LabelEditor
    session_path : path
        The session file; the journal goes beside it.
    interval_s : float
        Longest time between a change and its write when :meth:`tick` is called often, seconds;
        changes closer together than this are written together.
    clock : callable, optional
        Monotonic seconds (``time.monotonic`` by default; tests pass their own).
    """

    def __init__(self, editor: LabelEditor, session_path: str | Path, *, interval_s: float = AUTOSAVE_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.editor = editor
        self.session_path = Path(session_path)
        self.path = journal_path(session_path)
        self.interval_s = interval_s
        self._clock = clock
        self.written_revision = editor.revision
        self._last_write = -np.inf

    @property
    def pending(self) -> bool:
        """Whether a change is not in the journal yet."""
        return self.editor.revision != self.written_revision

    def tick(self, *, force: bool = False) -> bool:
        """Write the journal when a change is pending and ``interval_s`` has passed since the last write.

        A state equal to the saved file removes the journal instead. Returns whether it wrote.
        """
        now = self._clock()
        # a nanosecond of slack: clock readings summed in floating point may fall short of the interval by rounding
        if not self.pending or (not force and now - self._last_write < self.interval_s - 1e-9):
            return False
        if self.editor.is_saved:
            remove_journal(self.session_path)
        else:
            write_journal(self.path, self.editor.segments(), confidence=self.editor.confidence,
                          revision=self.editor.revision, session=self.session_path.name)
        self.written_revision = self.editor.revision
        self._last_write = now
        return True

    def saved(self) -> None:
        """The labels were saved into the session file: the journal goes."""
        remove_journal(self.session_path)
        self.written_revision = self.editor.revision
