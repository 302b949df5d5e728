"""Reading a session's frames (and a model's pre-labels of them) on a thread of their own (no Qt).

The window opens from the file's header (:meth:`hara.labeltool.session.LabelSession.open_header`)
and asks a :class:`FrameLoader` for the frames; it polls :meth:`FrameLoader.done` from its timer
and takes :meth:`FrameLoader.result` in the GUI thread, so no Qt object crosses threads. HDF5
reads and NumPy's conversions release the GIL, so the window stays responsive meanwhile.

>>> loader = FrameLoader("session_000.h5")          # doctest: +SKIP
>>> loaded = loader.result()                        # doctest: +SKIP
>>> len(loaded.recording)                           # doctest: +SKIP
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hara.errors import HaraInputError
from hara.labeltool.prelabel import PreLabels
from hara.recording import Recording
from hara.recording_file import read_recording


@dataclass(frozen=True)
class LoadedFrames:
    """What a :class:`FrameLoader` read.

    Attributes
    ----------
    path : Path
    recording : Recording
    prelabels : PreLabels or None
        The pre-labeler's result, when one was given and it succeeded.
    prelabel_problem : HaraInputError or None
        Why the pre-labeler refused the session (the frames are still there).
    read_s : float
        Seconds the file took to read.
    """

    path: Path
    recording: Recording
    prelabels: PreLabels | None
    prelabel_problem: HaraInputError | None
    read_s: float


class FrameLoader:
    """Read ``path`` with :func:`hara.recording_file.read_recording` on a new thread, then pre-label it.

    The reading thread is not a daemon: an application closed during a read waits for it
    (seconds) rather than stopping the HDF5 library in the middle of a call. Pre-labeling, which
    can take a minute on a long session, runs on a daemon thread of its own, so closing the
    window does not wait for the model.

    Parameters
    ----------
    path : path
        A session file whose header has been read.
    prelabeler : callable, optional
        Makes the pre-labels from the recording, after the reading.
    """

    def __init__(self, path: str | Path, prelabeler: Callable[[Recording], PreLabels] | None = None) -> None:
        self.path = Path(path)
        self.prelabeler = prelabeler
        self._done = threading.Event()
        self._result: LoadedFrames | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._read, name=f"hara-label frames of {self.path.name}")
        self._thread.start()

    def _read(self) -> None:
        try:
            started = time.perf_counter()
            recording = read_recording(self.path)
            read_s = time.perf_counter() - started
        except BaseException as exc:  # kept, and raised again in the GUI thread by result()
            self._error = exc
            self._done.set()
            return
        if self.prelabeler is None:
            self._result = LoadedFrames(self.path, recording, None, None, read_s)
            self._done.set()
            return
        threading.Thread(target=self._prelabel, args=(recording, read_s), daemon=True,
                         name=f"hara-label pre-labels of {self.path.name}").start()

    def _prelabel(self, recording: Recording, read_s: float) -> None:
        assert self.prelabeler is not None
        try:
            try:
                prelabels, problem = self.prelabeler(recording), None
            except HaraInputError as exc:
                prelabels, problem = None, exc
            self._result = LoadedFrames(self.path, recording, prelabels, problem, read_s)
        except BaseException as exc:  # kept, and raised again in the GUI thread by result()
            self._error = exc
        finally:
            self._done.set()

    def done(self) -> bool:
        """Whether the reading (and pre-labeling) has ended, well or not."""
        return self._done.is_set()

    def result(self, timeout_s: float | None = None) -> LoadedFrames:
        """Wait for the frames and return them.

        Raises
        ------
        HaraInputError
            When the file's frames cannot be read (the message says why), or ``timeout_s`` passed.
            Any other error of the reading thread is raised here as it came.
        """
        if not self._done.wait(timeout_s):
            raise HaraInputError(f"{self.path}: the frames are not read after {timeout_s:g} s.")
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result
