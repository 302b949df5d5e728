"""A thread that works on the newest job only: what keeps slow anticipation steps off the recognition path.

:class:`NewestOnlyWorker` runs a function on submitted jobs in a thread of its own. It holds
at most one waiting job: a job that has not started when a newer one comes is dropped (the
newer one is what matters to a live stream), so nothing queues up however slow the
function is. Results are collected by the submitting thread (:meth:`NewestOnlyWorker.results`),
which keeps publishing on one thread (ZeroMQ sockets are not thread-safe). An exception in
the function is raised again there, not swallowed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

Job = TypeVar("Job")
Result = TypeVar("Result")


class NewestOnlyWorker(Generic[Job, Result]):
    """Runs ``function`` on the newest submitted job in a daemon thread.

    Parameters
    ----------
    function : callable
        Job -> result; runs on the worker's thread.
    name : str
        The thread's name.
    """

    def __init__(self, function: Callable[[Job], Result], *, name: str = "hara-live-worker") -> None:
        self.function = function
        self.dropped = 0
        self._waiting: Job | None = None
        self._has_waiting = False
        self._busy = False
        self._results: list[Result] = []
        self._error: BaseException | None = None
        self._closed = False
        self._condition = threading.Condition()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Job) -> Job | None:
        """Hand over a job; the waiting job it replaces (dropped), or None."""
        with self._condition:
            replaced = self._waiting if self._has_waiting else None
            if self._has_waiting:
                self.dropped += 1
            self._waiting, self._has_waiting = job, True
            self._condition.notify_all()
        return replaced

    def results(self) -> list[Result]:
        """The results finished since the last call, oldest first.

        Raises
        ------
        BaseException
            What the function raised, once.
        """
        with self._condition:
            out, self._results = self._results, []
            error, self._error = self._error, None
        if error is not None:
            raise error
        return out

    @property
    def idle(self) -> bool:
        with self._condition:
            return not self._busy and not self._has_waiting

    def wait_idle(self, timeout_s: float | None = None) -> bool:
        """Wait until no job is waiting or running; whether that happened within ``timeout_s``."""
        with self._condition:
            return self._condition.wait_for(lambda: not self._busy and not self._has_waiting, timeout_s)

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the thread after the job it runs (a waiting job is dropped)."""
        with self._condition:
            self._closed = True
            self._has_waiting, self._waiting = False, None
            self._condition.notify_all()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._condition:
                self._condition.wait_for(lambda: self._has_waiting or self._closed)
                if self._closed:
                    return
                job, self._waiting, self._has_waiting = self._waiting, None, False
                self._busy = True
            try:
                result = self.function(job)  # type: ignore[arg-type]
            except BaseException as exc:  # handed to the submitting thread, which raises it
                with self._condition:
                    self._error, self._busy = exc, False
                    self._condition.notify_all()
                continue
            with self._condition:
                self._results.append(result)
                self._busy = False
                self._condition.notify_all()


__all__ = ["NewestOnlyWorker"]
