"""The live loop: frames and gaze in, recognition and anticipation at fixed rates out.

:class:`LiveLoop` is fed motion-capture frames and gaze samples from any source (a replayed
session, NatNet and Pupil, a test) into a :class:`~hara.live.buffer.LiveBuffer`. Recognition
runs on the grid ``t_k = t_0 + k / rate`` of session times from the first frame (the times
of ``hara predict``), each step once its window is complete: the frame at or after ``t_k``
has arrived, and the first valid gaze sample after ``t_k`` (which the gaze at the step's
frame is interpolated towards), or ``gaze_wait_s`` of motion capture has passed without one
(then the gaze there is missing, a blink: gaze that arrives late does not blank the gaze
features, and gaze that stopped is not waited for). The window is a
:class:`~hara.recording.Recording` and the step is :func:`hara.recognition.recognize` with
the online smoother, so a replay gives exactly what ``hara predict --smooth online`` gives.
Anticipation runs on its own grid the same way.

It never lags: when several steps are due at once (a slow step, a burst of frames), it
computes the newest and counts the others as skipped; ``catch_up=True`` (a replay as fast
as possible) computes every step instead. Latency is measured per message from the arrival
of the frame or sample that completed its window to the return of ``publish``.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.anticipation import Anticipator, anticipate_step
from hara.anticipation.state import MOTION_LOOKBACK_S
from hara.data.inputs import WINDOW_MARGIN_S
from hara.errors import HaraInputError
from hara.features.frames import FRAME_TIME_TOLERANCE_S, frame_indices_at
from hara.live.buffer import DEFAULT_FRAME_RATE_HZ, DEFAULT_GAZE_RATE_HZ, WINDOW_AFTER_S, LiveBuffer
from hara.live.messages import (
    AnticipatedFuture,
    AnticipationMessage,
    Inputs,
    Message,
    RecognitionMessage,
    SourceStatus,
    StatusMessage,
    StreamStatus,
    softmax_confidence,
)
from hara.live.stats import StreamCounts
from hara.live.worker import NewestOnlyWorker
from hara.models.base import Recognizer
from hara.recognition import recognize, smoother_for_model
from hara.recording import GAZE_MAX_GAP_S, GazeStream, Recording, align_gaze
from hara.scene import Scene
from hara.smoothing import OnlineSmoother

FloatArray = NDArray[np.float64]

#: How long a step waits for the gaze its window holds, in motion-capture time (seconds).
DEFAULT_GAZE_WAIT_S = 0.1
#: Gaze silent for this long (session time) counts as missing: not waited for, and the fallback model takes over.
DEFAULT_GAZE_TIMEOUT_S = 1.0
#: A source from which nothing arrived for this long (wall clock) is reported as not alive.
DEFAULT_SILENCE_S = 1.0
#: A step's frame at most this much older than the step counts as motion capture being present.
MOCAP_PRESENT_S = 0.1
#: How many of the newest latencies a status message summarises.
STATUS_LATENCIES = 1000


@dataclass(frozen=True)
class _AnticipationJob:
    """An anticipation step's window and times, made on the loop's thread."""

    step: int
    time_s: float
    window: Recording
    completed_s: float
    frame_arrival_s: float
    skipped: int
    window_s: float = 0.0
    #: The step's stages (seconds), filled where the step runs.
    stages_s: dict[str, float] = dataclasses.field(default_factory=dict)


#: What the loop hands its messages to; False means the message was dropped (it would have blocked).
Publish = Callable[[Message], bool | None]


class LiveLoop:
    """Recognition (and anticipation) at fixed rates over a live stream, published as messages.

    Parameters
    ----------
    model : Recognizer
        A fitted recognizer.
    scene : Scene
        The scene the frames are of (its objects and joints in order).
    rate_hz : float
        Recognition steps per second of session time (default 10).
    smoother : OnlineSmoother, optional
        Labels by the HMM's forward filter (``smoother_for_model(model).online(...)``); arg-max without.
    anticipator : Anticipator, optional
        Anticipation on its own grid when given.
    anticipation_rate_hz : float
    publish : callable, optional
        Takes each message (a :class:`~hara.live.publish.Publisher`, a list's ``append``).
    fallback : Recognizer, optional
        A model without gaze inputs that stands in while gaze is missing for ``gaze_timeout_s``.
    fallback_smoother : OnlineSmoother, optional
    gaze_timeout_s : float
        Gaze missing for longer than this (session time) is not waited for and brings in the fallback.
    gaze_wait_s : float
        How long (motion-capture time) a step waits for the gaze its window holds; 0: not at all.
    expects_gaze : bool
        Whether a gaze source feeds the loop (a step waits for gaze only then).
    catch_up : bool
        Compute every due step (a replay as fast as possible) rather than only the newest.
    anticipate_in_thread : bool
        Run anticipation steps on a thread of their own (:class:`~hara.live.worker.NewestOnlyWorker`),
        so that a slow one does not hold up recognition; a step still waiting when the next is
        due is skipped. Call :meth:`close` at the end.
    capacity_s : float, optional
        Seconds the buffer keeps; default: the longest window read plus the gaze wait plus 2 s.
    silence_s : float
        A source silent for this long (wall clock) is reported as not alive.
    clock : callable
        Monotonic seconds: what the arrival times given to :meth:`add_frames` are on.
    wall_clock : callable
        Seconds since the Unix epoch, for the messages' ``wall_time_s``.
    start_time_unix : float
        Wall-clock time of session time 0.

    Raises
    ------
    HaraInputError
        When a rate or time is not positive, or the fallback model has other labels.
    """

    def __init__(self, model: Recognizer, scene: Scene, *, rate_hz: float = 10.0,
                 smoother: OnlineSmoother | None = None, anticipator: Anticipator | None = None,
                 anticipation_rate_hz: float = 10.0, publish: Publish | None = None,
                 fallback: Recognizer | None = None, fallback_smoother: OnlineSmoother | None = None,
                 gaze_timeout_s: float = DEFAULT_GAZE_TIMEOUT_S, gaze_wait_s: float = DEFAULT_GAZE_WAIT_S,
                 expects_gaze: bool = True, catch_up: bool = False, anticipate_in_thread: bool = False,
                 capacity_s: float | None = None,
                 frame_rate_hz: float = DEFAULT_FRAME_RATE_HZ, gaze_rate_hz: float = DEFAULT_GAZE_RATE_HZ,
                 silence_s: float = DEFAULT_SILENCE_S, clock: Callable[[], float] = time.monotonic,
                 wall_clock: Callable[[], float] = time.time, start_time_unix: float = 0.0) -> None:
        for name, value in (("rate_hz", rate_hz), ("anticipation_rate_hz", anticipation_rate_hz),
                            ("gaze_timeout_s", gaze_timeout_s), ("silence_s", silence_s)):
            if not math.isfinite(value) or value <= 0:
                raise HaraInputError(f"The live loop's {name} must be a positive number. Got {value!r} instead.")
        if not math.isfinite(gaze_wait_s) or gaze_wait_s < 0:
            raise HaraInputError(f"The live loop's gaze_wait_s must be 0 or more seconds. Got {gaze_wait_s!r} instead.")
        model._require_fitted()
        if fallback is not None and tuple(fallback.vocabulary_.names) != tuple(model.vocabulary_.names):
            raise HaraInputError(f"The fallback model {fallback.name!r} knows the labels "
                                 f"{list(fallback.vocabulary_.names)}; the model {list(model.vocabulary_.names)}.")
        self.model, self.smoother = model, smoother
        self.fallback, self.fallback_smoother = fallback, fallback_smoother
        self.anticipator = anticipator
        self.rate_hz, self.anticipation_rate_hz = float(rate_hz), float(anticipation_rate_hz)
        self.publish = publish
        self.gaze_timeout_s, self.gaze_wait_s = float(gaze_timeout_s), float(gaze_wait_s)
        self.expects_gaze, self.catch_up, self.silence_s = expects_gaze, catch_up, float(silence_s)
        self.clock, self.wall_clock = clock, wall_clock
        self.recognition_reach_s = max(m.input_kind.reach_s for m in (model, fallback) if m is not None)
        self.anticipation_reach_s = 0.0
        if anticipator is not None:
            prior = anticipator.prior
            self.anticipation_reach_s = max(anticipator.model.input_kind.reach_s, MOTION_LOOKBACK_S,
                                            prior.input_kind.reach_s if prior is not None else 0.0)
        if capacity_s is None:
            capacity_s = max(self.recognition_reach_s, self.anticipation_reach_s) + WINDOW_MARGIN_S \
                + WINDOW_AFTER_S + self.gaze_wait_s + 2.0
        self.buffer = LiveBuffer(scene, capacity_s=capacity_s, frame_rate_hz=frame_rate_hz,
                                 gaze_rate_hz=gaze_rate_hz, start_time_unix=start_time_unix)
        self.first_frame_s = math.nan
        self.recognition = StreamCounts()
        self.anticipation = StreamCounts()
        self.status_published = 0
        self.unsent = 0
        #: Windows that reached further back than the buffer keeps (it is too small for the stream's rate).
        self.short_windows = 0
        self.fallback_active = False
        self.fallback_switches = 0
        self._next_step = 0
        self._next_anticipation = 0
        self._last_anticipation = -1
        self._worker: NewestOnlyWorker[_AnticipationJob, int] | None = None
        # The anticipation thread publishes its messages itself, the moment they are done (waiting for
        # the loop's thread to come round cost up to a poll and a recognition step); a ZeroMQ socket may
        # be used from several threads one at a time, which this lock makes sure of.
        self._publish_lock = threading.Lock()
        if anticipator is not None and anticipate_in_thread:
            self._worker = NewestOnlyWorker(self._anticipate_job, name="hara-live-anticipation")
        self._started_s = clock()
        self._events: list[str] = []
        self._alive: dict[str, bool] = {}
        self._status_at_s = self._started_s
        self._received_at_status = {"mocap": 0, "gaze": 0}

    # ----------------------------------------------------------------------------------
    # Input

    def add_frames(self, times_s: npt.ArrayLike, object_poses: npt.ArrayLike, joint_poses: npt.ArrayLike, *,
                   arrival_s: npt.ArrayLike | float | None = None) -> int:
        """Take motion-capture frames (see :meth:`LiveBuffer.add_frames`); the number kept.

        ``arrival_s`` defaults to now on the loop's clock.
        """
        kept = self.buffer.add_frames(times_s, object_poses, joint_poses,
                                      arrival_s=self.clock() if arrival_s is None else arrival_s)
        if kept and math.isnan(self.first_frame_s):
            self.first_frame_s = self.buffer.oldest_frame_s  # t_0 of the grids
        return kept

    def add_gaze(self, times_s: npt.ArrayLike, origins: npt.ArrayLike, far_points: npt.ArrayLike,
                 confidence: npt.ArrayLike, *, arrival_s: npt.ArrayLike | float | None = None) -> int:
        """Take gaze samples in the world frame (see :meth:`LiveBuffer.add_gaze`); the number kept."""
        return self.buffer.add_gaze(times_s, origins, far_points, confidence,
                                    arrival_s=self.clock() if arrival_s is None else arrival_s)

    # ----------------------------------------------------------------------------------
    # Steps

    def step_time(self, k: int) -> float:
        """``t_k = t_0 + k / rate``: the time of recognition step ``k`` (as ``uniform_sample_times`` makes it)."""
        return self.first_frame_s + k / self.rate_hz

    def anticipation_time(self, j: int) -> float:
        return self.first_frame_s + j / self.anticipation_rate_hz

    def _gaze_missing(self, time_s: float) -> bool:
        """No valid gaze sample for longer than the timeout before ``time_s`` (session time)."""
        newest = self.buffer.newest_valid_gaze_s
        reference = newest if math.isfinite(newest) else self.first_frame_s
        return bool(time_s - reference > self.gaze_timeout_s)

    def _waits_for_gaze(self) -> bool:
        return self.expects_gaze and self.gaze_wait_s > 0 and not self._gaze_missing(self.buffer.newest_frame_s)

    def ready_until_s(self) -> float:
        """The newest session time whose window is complete (-inf before the first frame)."""
        newest = self.buffer.newest_frame_s
        if not self._waits_for_gaze():
            return newest
        # A step is complete once a valid gaze sample after it (and its frame tolerance) has arrived.
        gaze_until = math.nextafter(self.buffer.newest_valid_gaze_s - FRAME_TIME_TOLERANCE_S, -math.inf)
        return min(newest, max(gaze_until, newest - self.gaze_wait_s))

    def _last_due(self, until_s: float, rate_hz: float) -> int:
        """The largest ``k`` with ``t_0 + k / rate <= until_s`` (-1 for none)."""
        if not math.isfinite(until_s) or math.isnan(self.first_frame_s):
            return -1
        k = math.floor((until_s - self.first_frame_s) * rate_hz)
        while self.first_frame_s + (k + 1) / rate_hz <= until_s:
            k += 1
        while k >= 0 and self.first_frame_s + k / rate_hz > until_s:
            k -= 1
        return k

    def step(self) -> int:
        """Compute and publish the steps whose windows are complete; the number of messages published."""
        return self._collect_anticipations() + self._run_due(self.ready_until_s(), final=False)

    def finish(self, timeout_s: float = 10.0) -> int:
        """At the end of a stream: the steps up to the last frame (the grid ``hara predict`` uses).

        With an anticipation thread, waits up to ``timeout_s`` for its last step.
        """
        published = self._run_due(self.buffer.newest_frame_s, final=True)
        if self._worker is not None:
            self._worker.wait_idle(timeout_s)
        return published + self._collect_anticipations()

    def _run_due(self, until_s: float, *, final: bool) -> int:
        published = 0
        last = self._last_due(until_s, self.rate_hz)
        if final and math.isfinite(until_s):
            last = max(last, math.floor((until_s - self.first_frame_s) * self.rate_hz + 1e-6))
        if self.anticipator is not None and self._worker is not None:
            # Hand the anticipation step to its thread first: it runs while this one recognizes.
            published += self._run_grid(self._last_due(until_s, self.anticipation_rate_hz), anticipation=True,
                                        final=final)
        published += self._run_grid(last, anticipation=False, final=final)
        if self.anticipator is not None and self._worker is None:
            published += self._run_grid(self._last_due(until_s, self.anticipation_rate_hz), anticipation=True,
                                        final=final)
        return published

    def _run_grid(self, last: int, *, anticipation: bool, final: bool) -> int:
        first = self._next_anticipation if anticipation else self._next_step
        if last < first:
            return 0
        steps = range(first, last + 1) if self.catch_up else range(last, last + 1)
        skipped = 0 if self.catch_up else last - first
        counts = self.anticipation if anticipation else self.recognition
        counts.skipped += skipped
        for k in steps:
            if anticipation:
                self._anticipate(k, skipped, final=final)
            else:
                self._recognize(k, skipped, final=final)
            skipped = 0
        if anticipation:
            self._next_anticipation = last + 1
        else:
            self._next_step = last + 1
        return len(steps)

    def _completed_at(self, time_s: float, *, final: bool) -> tuple[float, float]:
        """When the window of ``time_s`` was completed, and when its frame arrived (the loop's clock)."""
        frame = self.buffer.frame_arrival_from(time_s)
        if math.isnan(frame):  # the last steps of a finished stream: no frame at or after them
            frame = self.buffer.newest_frame_arrival_s
        if final or not self._waits_for_gaze():
            return frame, frame
        if self.buffer.newest_valid_gaze_s > time_s + FRAME_TIME_TOLERANCE_S:
            gaze = self.buffer.valid_gaze_arrival_after(time_s + FRAME_TIME_TOLERANCE_S)
        else:
            gaze = self.buffer.frame_arrival_from(time_s + self.gaze_wait_s)
        return max(frame, gaze) if math.isfinite(gaze) else frame, frame

    def _window(self, time_s: float, reach_s: float, *, final: bool) -> Recording:
        if not self.buffer.covers(time_s - reach_s - WINDOW_MARGIN_S):
            self.short_windows += 1
        # Motion capture went on for the gaze wait (and past the gaze gap) without a valid gaze
        # sample: the gaze at the step is missing, as the recorded stream will show it.
        went_on = not final and self.buffer.newest_frame_s - time_s >= max(
            self.gaze_wait_s, GAZE_MAX_GAP_S + FRAME_TIME_TOLERANCE_S)
        return self.buffer.window(time_s, reach_s, gaze_went_on=went_on)

    def _active_model(self, time_s: float) -> tuple[Recognizer, OnlineSmoother | None]:
        if self.fallback is not None and self.expects_gaze:
            missing = self._gaze_missing(time_s)
            if missing != self.fallback_active:
                self.fallback_active = missing
                self.fallback_switches += 1
                active = self.fallback if missing else self.model
                smoother = self.fallback_smoother if missing else self.smoother
                if smoother is not None:
                    smoother.reset()
                self._events.append(f"{time_s:.2f} s: gaze {'missing' if missing else 'back'}: "
                                    f"recognizing with {active.name}")
        if self.fallback_active and self.fallback is not None:
            return self.fallback, self.fallback_smoother
        return self.model, self.smoother

    def _inputs(self, window: Recording, time_s: float) -> Inputs:
        frame = int(frame_indices_at(window.times_s, [time_s])[0])
        if frame < 0:
            return Inputs(mocap=False, gaze=False)
        gaze = align_gaze(window.gaze, window.times_s[frame:frame + 1]).valid[0]  # at the one frame read
        return Inputs(mocap=bool(time_s - window.times_s[frame] <= MOCAP_PRESENT_S), gaze=bool(gaze))

    def _recognize(self, k: int, skipped: int, *, final: bool) -> None:
        time_s = self.step_time(k)
        completed, frame_arrival = self._completed_at(time_s, final=final)
        model, smoother = self._active_model(time_s)
        started = self.clock()
        window = self._window(time_s, model.input_kind.reach_s, final=final)
        cut = self.clock()
        result = recognize(model, window, [time_s], smoother=smoother)
        stages = {"window": cut - started, "recognize": self.clock() - cut}
        scores = tuple(float(v) for v in result.scores[0])
        label = int(result.label_ids[0])
        posteriors = None if result.posteriors is None else tuple(float(v) for v in result.posteriors[0])
        if posteriors is not None:
            confidence = posteriors[label]
        elif model.score_kind == "probability":
            confidence = scores[label]
        else:
            confidence = softmax_confidence(scores, label)
        message = RecognitionMessage(
            session_time_s=time_s, wall_time_s=self.wall_clock(), step=k, model=model.name,
            labels=tuple(model.vocabulary_.names), label_id=label, confidence=confidence, scores=scores,
            score_kind=model.score_kind, posteriors=posteriors, inputs=self._inputs(window, time_s), skipped=skipped,
            latency_ms=(self.clock() - completed) * 1000.0)
        self._send(message, self.recognition, completed, frame_arrival, stages)

    def _anticipate(self, j: int, skipped: int, *, final: bool) -> None:
        time_s = self.anticipation_time(j)
        completed, frame_arrival = self._completed_at(time_s, final=final)
        started = self.clock()
        window = self._window(time_s, self.anticipation_reach_s, final=final)
        window_s = self.clock() - started
        if frame_indices_at(window.times_s, [time_s])[0] < 0:
            # No frame at or before the step (the first after a gap in motion capture): nothing to roll out from.
            self.anticipation.skipped += 1
            self.anticipation.without_frame += 1
            return
        job = _AnticipationJob(j, time_s, window, completed, frame_arrival, skipped, window_s)
        if self._worker is None:
            self._send(self._anticipation_message(job), self.anticipation, completed, frame_arrival, job.stages_s)
        elif self._worker.submit(job) is not None:
            self.anticipation.skipped += 1  # the waiting step it replaced

    def _collect_anticipations(self) -> int:
        """How many messages the anticipation thread published since the last call (and what it raised, raised here)."""
        if self._worker is None:
            return 0
        return len(self._worker.results())

    def _anticipation_message(self, job: _AnticipationJob) -> AnticipationMessage:
        """One anticipation step (on whichever thread runs it: it reads only the job and the anticipator)."""
        assert self.anticipator is not None
        time_s, window, completed = job.time_s, job.window, job.completed_s
        # The step every caller runs, with the seed of its time (so a replay samples what
        # `hara predict --anticipate` and the evaluation sample).
        result = anticipate_step(self.anticipator, window, time_s)
        job.stages_s.update({"window": job.window_s, **result.stages_s})
        futures = tuple(AnticipatedFuture(
            label=a.label, label_id=a.label_id, score=a.score, object=a.object, hand=a.hand,
            times_s=time_s + np.asarray(a.times_s, dtype=np.float64),
            hand_positions=None if a.hand_poses is None else a.hand_poses[:, :3],
            object_positions=None if a.object_poses is None else a.object_poses[:, :3],
            object_orientations=None if a.object_poses is None else a.object_poses[:, 3:]) for a in result.ranked)
        return AnticipationMessage(
            session_time_s=time_s, wall_time_s=self.wall_clock(), step=job.step, model=self.anticipator.model.name,
            horizon_s=self.anticipator.horizon_s, futures=futures, inputs=self._inputs(window, time_s),
            skipped=job.skipped, latency_ms=(self.clock() - completed) * 1000.0)

    def _anticipate_job(self, job: _AnticipationJob) -> int:
        """One step on the anticipation thread, published from there; 1."""
        message = self._anticipation_message(job)
        with self._publish_lock:
            skipped = message.step - self._last_anticipation - 1 if self._last_anticipation >= 0 else message.step
            self._last_anticipation = message.step
        self._send(dataclasses.replace(message, skipped=max(skipped, 0)), self.anticipation, job.completed_s,
                   job.frame_arrival_s, job.stages_s)
        return 1

    def warm_up(self) -> float:
        """Compile the kernels a step runs (or load them from numba's cache) before frames arrive; seconds taken.

        numba compiles a kernel on its first call; without this the first steps of a stream would
        wait for it (tens of seconds on a machine's first run, well under one once cached). Runs a
        step of each model and of the anticipator on a short window of untracked frames, with
        smoothers of its own, so the loop's state is untouched.
        """
        started = time.perf_counter()
        scene = self.buffer.scene
        frames = int(round((max(self.recognition_reach_s, self.anticipation_reach_s) + 0.5) * 120.0))
        times = np.arange(frames) / 120.0
        nan = np.full((frames, len(scene.objects), 7), np.nan)
        window = Recording(scene=scene, times_s=times, object_poses=nan,
                           joint_poses=np.full((frames, len(scene.skeleton.joints), 7), np.nan),
                           gaze=GazeStream(times, np.zeros((frames, 3)), np.ones((frames, 3)), np.ones(frames)),
                           source="warm-up")
        now = float(times[-1])
        for model in (self.model, self.fallback):
            if model is not None:
                smoother = None if getattr(model, "label_transitions_", None) is None else \
                    smoother_for_model(model).online(score_kind=model.score_kind)
                recognize(model, window, [now], smoother=smoother)
        if self.anticipator is not None:
            self.anticipator.anticipate(window, now, seed=0)
        return time.perf_counter() - started

    def close(self) -> None:
        """Stop the anticipation thread (if any)."""
        if self._worker is not None:
            self._worker.close()

    def _send(self, message: Message, counts: StreamCounts, completed_s: float, frame_arrival_s: float,
              stages_s: Mapping[str, float]) -> None:
        with self._publish_lock:
            started = self.clock()
            if self.publish is not None and self.publish(message) is False:
                self.unsent += 1
            done = self.clock()
            for stage, seconds in stages_s.items():
                counts.stage(stage).add(seconds * 1000.0)
            counts.stage("publish").add((done - started) * 1000.0)
        counts.published += 1
        counts.latency.add((done - completed_s) * 1000.0)
        counts.delay.add((done - frame_arrival_s) * 1000.0)

    # ----------------------------------------------------------------------------------
    # Status

    def status(self, *, mocap_counters: Mapping[str, int] | None = None,
               gaze_counters: Mapping[str, int] | None = None, mocap_alive: bool = True,
               gaze_alive: bool = True) -> StatusMessage:
        """The status now, with the sources' own counters and liveness; rates since the previous status."""
        now = self.clock()
        elapsed = max(now - self._status_at_s, 1e-9)
        mocap = self._source_status("mocap", self.buffer.newest_frame_arrival_s, self.buffer.frames_received,
                                    mocap_counters, mocap_alive, now, elapsed)
        gaze = None
        if self.expects_gaze:
            gaze = self._source_status("gaze", self.buffer.newest_gaze_arrival_s, self.buffer.gaze_received,
                                       gaze_counters, gaze_alive, now, elapsed)
        recognition = self._stream_status(self.recognition, elapsed)
        anticipation = self._stream_status(self.anticipation, elapsed) if self.anticipator is not None else None
        events, self._events = tuple(self._events[-20:]), []
        self._status_at_s = now
        model = self.fallback.name if self.fallback_active and self.fallback is not None else self.model.name
        return StatusMessage(session_time_s=self.buffer.newest_frame_s, wall_time_s=self.wall_clock(),
                             uptime_s=now - self._started_s, model=model, fallback_active=self.fallback_active,
                             mocap=mocap, gaze=gaze, recognition=recognition, anticipation=anticipation,
                             unsent=self.unsent, events=events)

    def publish_status(self, **sources: object) -> StatusMessage:
        """Make the status (see :meth:`status`) and publish it."""
        message = self.status(**sources)  # type: ignore[arg-type]
        with self._publish_lock:
            if self.publish is not None and self.publish(message) is False:
                self.unsent += 1
        self.status_published += 1
        return message

    def _source_status(self, name: str, newest_arrival_s: float, received: int,
                       counters: Mapping[str, int] | None, source_alive: bool, now: float,
                       elapsed: float) -> SourceStatus:
        silent = now - newest_arrival_s if math.isfinite(newest_arrival_s) else math.inf
        alive = bool(source_alive and silent <= self.silence_s)
        if self._alive.get(name, True) != alive:
            if alive:
                self._events.append(f"{name} back")
            else:
                self._events.append(f"{name} silent for {silent:.1f} s" if math.isfinite(silent)
                                    else f"{name} never arrived")
        self._alive[name] = alive
        rate = (received - self._received_at_status[name]) / elapsed
        self._received_at_status[name] = received
        return SourceStatus(alive=alive, rate_hz=rate, received=received, silent_s=silent,
                            counters=dict(counters or {}))

    @staticmethod
    def _stream_status(counts: StreamCounts, elapsed: float) -> StreamStatus:
        rate = (counts.published - counts.published_at_status) / elapsed
        counts.published_at_status = counts.published
        return StreamStatus(rate_hz=rate, published=counts.published, skipped=counts.skipped,
                            latency_ms=counts.latency.percentiles(STATUS_LATENCIES),
                            stages_ms=counts.stage_percentiles(STATUS_LATENCIES))

    def summary(self) -> dict[str, object]:
        """Totals since the start (for ``--stats``): counts, skipped steps, latency percentiles over all messages."""
        def stream(counts: StreamCounts) -> dict[str, object]:
            return {"published": counts.published, "skipped": counts.skipped, "without_frame": counts.without_frame,
                    "latency_ms": counts.latency.percentiles(), "delay_ms": counts.delay.percentiles(),
                    "stages_ms": counts.stage_percentiles()}

        uptime = self.clock() - self._started_s
        return {
            "uptime_s": uptime, "frames": self.buffer.frames_received, "gaze_samples": self.buffer.gaze_received,
            "frames_out_of_order": self.buffer.frames_out_of_order, "gaze_out_of_order": self.buffer.gaze_out_of_order,
            "recognition": stream(self.recognition) | {"rate_hz": self.recognition.published / max(uptime, 1e-9)},
            "anticipation": None if self.anticipator is None else
            stream(self.anticipation) | {"rate_hz": self.anticipation.published / max(uptime, 1e-9)},
            "status_messages": self.status_published, "unsent": self.unsent, "short_windows": self.short_windows,
            "fallback_switches": self.fallback_switches,
        }


def check_model_fits(model: Recognizer, scene: Scene) -> None:
    """Refuse a model whose inputs the scene cannot give (other objects or joints than it was trained on).

    Raises
    ------
    HaraInputError
        With the model's reason.
    """
    nan_objects = np.full((1, len(scene.objects), 7), np.nan)
    nan_joints = np.full((1, len(scene.skeleton.joints), 7), np.nan)
    model.check_inputs(model.input_kind.compute(Recording(scene, np.zeros(1), nan_objects, nan_joints), [0.0]))


__all__ = ["DEFAULT_GAZE_TIMEOUT_S", "DEFAULT_GAZE_WAIT_S", "DEFAULT_SILENCE_S", "MOCAP_PRESENT_S",
           "LiveLoop", "Publish", "check_model_fits"]
