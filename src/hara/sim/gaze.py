"""The simulated eye tracker: a gaze ray from between the eyes at about 200 Hz.

The script plans fixations (see :class:`hara.sim.tracks.Fixations`); this module turns
them into the tracker's stream, vectorized over samples: irregular timestamps on the
tracker's own clock, saccades between fixations with durations from the main sequence
(about 2.2 ms per degree plus 21 ms, so they are fast), angular noise (a slowly wandering
part and a white part), and blinks, during which samples are invalid (confidence 0).

A :class:`GazeRenderer` makes the stream piece by piece, as the motion-capture frames come:
the samples up to a time, from the frames around them. For a session of known length it
draws exactly the numbers that the whole session drawn at once would (see
:mod:`hara.sim.streams`); an endless session draws each kind of number from a stream of its
own instead.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import scipy.signal
from numpy.typing import NDArray

from hara.recording import GazeStream
from hara.sim.motion import minimum_jerk
from hara.sim.scenario import GazeModel
from hara.sim.streams import accumulated, differences, exact_median, forked, normals, skip, uniforms
from hara.sim.tracks import Fixations

FloatArray = NDArray[np.float64]

#: Distance of the far point along the gaze ray, metres.
FAR_POINT_M = 10.0

#: Sample times made per piece of the clock.
_CLOCK_PIECE = 1 << 16


def _betas(rng: np.random.Generator, count: int) -> FloatArray:
    """The beta draws behind the confidence of valid samples."""
    return rng.beta(5.0, 1.5, count)


@dataclass(frozen=True)
class FrameWindow:
    """Noise-free frames that gaze samples are rendered from.

    Attributes
    ----------
    first_frame : int
        Index of the first frame in the session.
    times_s : ndarray, shape (W,)
    eyes : ndarray, shape (W, 3)
        Midpoint between the eyes.
    object_poses : ndarray, shape (W, N, 7)
    base_poses : ndarray, shape (W, 7)
        The actor's base on the floor.
    """

    first_frame: int
    times_s: FloatArray
    eyes: FloatArray
    object_poses: FloatArray
    base_poses: FloatArray


@dataclass(frozen=True)
class GazeClock:
    """The tracker's sample times on ``[0, end_s)``: irregular, about ``model.rate_hz`` per second.

    Intervals vary by ``model.timestamp_jitter`` (relative), and about 1 % of the samples
    are missing, as with the Pupil tracker. The clock can be read any number of times; each
    reading gives the same times.

    Attributes
    ----------
    model : GazeModel
    offset_s : float
        Time of the first sample.
    jitter_rng : numpy.random.Generator
        Where the interval noise starts (copied, never drawn from).
    missing_rng : numpy.random.Generator or None
        Where the missing-sample draws start; None without timestamp jitter.
    count : int or None
        Samples drawn in all (the first ``count`` times); None for no limit.
    end_s : float
        The session's end (inf for an endless one).
    """

    model: GazeModel
    offset_s: float
    jitter_rng: np.random.Generator
    missing_rng: np.random.Generator | None
    count: int | None
    end_s: float

    @classmethod
    def for_session(cls, duration_s: float, model: GazeModel, rng: np.random.Generator) -> GazeClock:
        """The clock of a session of ``duration_s``, drawing from ``rng`` as the whole session would.

        Advances ``rng`` past every number the clock uses.
        """
        count = int(duration_s * model.rate_hz * 1.1) + 16
        jitter_rng = forked(rng)
        skip(rng, normals, count)
        missing_rng = None
        if model.timestamp_jitter > 0:
            missing_rng = forked(rng)
            skip(rng, uniforms, count)
        offset = float(rng.uniform(0.0, 1.0 / model.rate_hz))
        return cls(model, offset, jitter_rng, missing_rng, count, duration_s)

    @classmethod
    def endless(cls, model: GazeModel, rng: np.random.Generator) -> GazeClock:
        """A clock without end, each kind of draw from its own stream spawned from ``rng``."""
        offset_rng, jitter_rng, missing_rng = rng.spawn(3)
        offset = float(offset_rng.uniform(0.0, 1.0 / model.rate_hz))
        return cls(model, offset, jitter_rng, missing_rng if model.timestamp_jitter > 0 else None, None, np.inf)

    def pieces(self) -> Iterator[FloatArray]:
        """The sample times in order, in pieces of at most 65536."""
        period = 1.0 / self.model.rate_hz
        jitter_rng = forked(self.jitter_rng)
        missing_rng = forked(self.missing_rng) if self.missing_rng is not None else None
        yield from self._times_below_end(self._all_times(period, jitter_rng, missing_rng))

    def _all_times(
        self, period: float, jitter_rng: np.random.Generator, missing_rng: np.random.Generator | None
    ) -> Iterator[FloatArray]:
        # times[0] is the offset; times[j] adds the first j intervals, summed left to right.
        yield np.array([self.offset_s + 0.0])
        made, carry = 1, None
        while self.count is None or made < self.count:
            size = _CLOCK_PIECE if self.count is None else min(_CLOCK_PIECE, self.count - made)
            intervals = period * np.clip(1.0 + self.model.timestamp_jitter * jitter_rng.standard_normal(size), 0.3, 3.0)
            if missing_rng is not None:
                intervals += period * (missing_rng.random(size) < 0.01)
            sums = accumulated(intervals, carry)
            carry = float(sums[-1])
            yield self.offset_s + sums
            made += size

    def _times_below_end(self, pieces: Iterator[FloatArray]) -> Iterator[FloatArray]:
        for piece in pieces:
            inside = int(np.searchsorted(piece, self.end_s, side="left"))
            if inside:
                yield piece[:inside]
            if inside < piece.size:
                return


@dataclass(frozen=True)
class _StreamFacts:
    """What the whole-session stream needs to know before its first sample."""

    sample_count: int
    last_time_s: float
    interval_s: float


def _stream_facts(clock: GazeClock) -> _StreamFacts:
    count, last = 0, 0.0
    for piece in clock.pieces():
        count, last = count + piece.size, float(piece[-1])
    interval = exact_median(lambda: differences(clock.pieces())) if count > 1 else 1.0 / clock.model.rate_hz
    return _StreamFacts(count, last, interval)


def _frame_interval_s(frame_count: int, frame_rate_hz: float) -> float:
    """``np.median(np.diff(frame_times))`` of ``frame_count`` frames, exactly, without holding them."""

    def pieces() -> Iterator[FloatArray]:
        step = 1 << 16
        return differences(
            np.arange(start, min(start + step, frame_count)) / frame_rate_hz for start in range(0, frame_count, step)
        )

    return exact_median(pieces)


def _perpendicular_basis(directions: FloatArray) -> tuple[FloatArray, FloatArray]:
    helper = np.where(np.abs(directions[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    first = np.cross(directions, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    return first, np.cross(directions, first)


def _unit(vectors: FloatArray) -> FloatArray:
    out: FloatArray = vectors / np.maximum(np.linalg.norm(vectors, axis=1, keepdims=True), 1e-12)
    return out


def blink_mask(times_s: FloatArray, onsets_s: FloatArray, ends_s: FloatArray) -> NDArray[np.bool_]:
    """Samples that fall inside a blink ``[onset, end)``, shape (G,).

    Parameters
    ----------
    times_s : ndarray, shape (G,)
        Sorted sample times.
    onsets_s, ends_s : ndarray, shape (B,)
        Blinks.
    """
    first = np.searchsorted(times_s, onsets_s)
    last = np.searchsorted(times_s, ends_s)
    marks = np.zeros(times_s.size + 1, dtype=np.int64)
    np.add.at(marks, first, 1)
    np.add.at(marks, last, -1)
    return np.cumsum(marks[:-1]) > 0


def gaze_directions(
    fixations: Fixations, times_s: FloatArray, frame_index: NDArray[np.int64], window: FrameWindow
) -> tuple[FloatArray, FloatArray]:
    """Noise-free gaze rays: origins between the eyes and unit directions with saccades.

    Parameters
    ----------
    fixations : Fixations
    times_s : ndarray, shape (G,)
        Sample times, within the window's frames.
    frame_index : ndarray of int, shape (G,)
        The motion-capture frame nearest each sample, counted from the window's first.
    window : FrameWindow

    Returns
    -------
    origins, directions : ndarray, shape (G, 3)
    """
    origins = np.stack([np.interp(times_s, window.times_s, window.eyes[:, k]) for k in range(3)], axis=-1)
    target, fixation = fixations.targets(times_s, frame_index, window.object_poses, window.base_poses)
    before, _ = fixations.targets(times_s, frame_index, window.object_poses, window.base_poses, previous=True)
    direction = _unit(target - origins)
    previous = _unit(before - origins)

    # Saccade from the previous target to the current one, with main-sequence duration.
    starts = fixations.start_times_s(fixation)
    amplitude_deg = np.degrees(np.arccos(np.clip(np.sum(direction * previous, axis=1), -1.0, 1.0)))
    saccade_s = 0.021 + 0.0022 * amplitude_deg
    elapsed = times_s - starts
    blend = np.where(fixation > 0, minimum_jerk(elapsed / saccade_s), 1.0)[:, None]
    return origins, _unit((1.0 - blend) * previous + blend * direction)


class GazeRenderer:
    """Makes the gaze stream of one session piece by piece (see :meth:`render`).

    Use :meth:`for_session` or :meth:`endless`.
    """

    def __init__(
        self,
        *,
        model: GazeModel,
        clock: GazeClock,
        frame_rate_hz: float,
        last_frame: int | None,
        interval_s: float,
        streams: dict[str, np.random.Generator],
        slow_state: FloatArray | None,
        blinks: tuple[FloatArray, FloatArray],
        blink_rng: np.random.Generator | None,
    ) -> None:
        self.model = model
        self.frame_rate_hz = frame_rate_hz
        self.last_frame = last_frame
        self.alpha = np.exp(-interval_s / 0.3)
        self._streams = streams
        self._slow_state = slow_state
        self._onsets, self._ends = blinks
        self._blink_rng = blink_rng
        self._blinks_until_s = 0.0
        self._clock = clock.pieces()
        self._pending = np.zeros(0)
        self._clock_done = False

    @classmethod
    def for_session(
        cls, model: GazeModel, rng: np.random.Generator, *, duration_s: float, frame_count: int, frame_rate_hz: float
    ) -> GazeRenderer:
        """The gaze of a session of known length, drawing what the session drawn at once would.

        Parameters
        ----------
        model : GazeModel
        rng : numpy.random.Generator
            The gaze stage's generator, fresh; it is used up.
        duration_s : float
        frame_count : int
            Motion-capture frames of the session.
        frame_rate_hz : float
        """
        clock = GazeClock.for_session(duration_s, model, rng)
        facts = _stream_facts(clock)
        frame_rate = 1.0 / _frame_interval_s(frame_count, frame_rate_hz) if frame_count > 1 else 120.0
        # The draws in the order of the whole session: noise (drive, filter start, white),
        # blinks, confidence, then the garbage rays of the blinks.
        streams: dict[str, np.random.Generator] = {}
        slow_state = None
        if np.radians(model.noise_deg) > 0:
            streams["drive"] = forked(rng)
            skip(rng, normals, 2 * facts.sample_count)
            slow_state = rng.standard_normal((1, 2)) * np.exp(-facts.interval_s / 0.3)
            streams["white"] = forked(rng)
            skip(rng, normals, 2 * facts.sample_count)
        onsets, ends = np.zeros(0), np.zeros(0)
        if model.blinks_per_min > 0 and facts.sample_count > 0:
            count = rng.poisson(model.blinks_per_min * facts.last_time_s / 60.0)
            onsets = np.sort(rng.uniform(0.0, facts.last_time_s, count))
            ends = onsets + rng.gamma(4.0, model.blink_mean_s / 4.0, count)
        streams["confidence"] = forked(rng)
        skip(rng, _betas, facts.sample_count)
        streams["garbage"] = rng
        return cls(
            model=model,
            clock=clock,
            frame_rate_hz=frame_rate,
            last_frame=frame_count - 1,
            interval_s=facts.interval_s,
            streams=streams,
            slow_state=slow_state,
            blinks=(onsets, ends),
            blink_rng=None,
        )

    @classmethod
    def endless(cls, model: GazeModel, rng: np.random.Generator, *, frame_rate_hz: float) -> GazeRenderer:
        """The gaze of an endless session; each kind of draw has a stream spawned from ``rng``."""
        clock_rng, drive, state, white, blinks, confidence, garbage = rng.spawn(7)
        interval = 1.0 / model.rate_hz
        streams = {"confidence": confidence, "garbage": garbage}
        slow_state = None
        if np.radians(model.noise_deg) > 0:
            streams.update(drive=drive, white=white)
            slow_state = state.standard_normal((1, 2)) * np.exp(-interval / 0.3)
        return cls(
            model=model,
            clock=GazeClock.endless(model, clock_rng),
            frame_rate_hz=frame_rate_hz,
            last_frame=None,
            interval_s=interval,
            streams=streams,
            slow_state=slow_state,
            blinks=(np.zeros(0), np.zeros(0)),
            blink_rng=blinks if model.blinks_per_min > 0 else None,
        )

    # ----------------------------------------------------------------------------------

    def sample_times(self, until_s: float) -> FloatArray:
        """The next sample times before ``until_s`` (all that are left for inf)."""
        while not self._clock_done and (self._pending.size == 0 or self._pending[-1] < until_s):
            piece = next(self._clock, None)
            if piece is None:
                self._clock_done = True
            else:
                self._pending = np.concatenate([self._pending, piece])
        split = int(np.searchsorted(self._pending, until_s, side="left"))
        times, self._pending = self._pending[:split], self._pending[split:]
        return times

    def render(self, times_s: FloatArray, fixations: Fixations, window: FrameWindow) -> GazeStream:
        """The samples at ``times_s`` (the next ones of the stream, see :meth:`sample_times`).

        Parameters
        ----------
        times_s : ndarray, shape (G,)
        fixations : Fixations
            The plan's fixations, held from before the first sample on.
        window : FrameWindow
            Noise-free frames from the one at or before the first sample to the one after
            the last.

        Returns
        -------
        GazeStream
            Origins between the eyes, far points 10 m along the ray, confidence 0 in blinks
            and 0.8-1.0 otherwise.
        """
        count = times_s.size
        if count == 0:
            return GazeStream.empty()
        frame = np.rint(times_s * self.frame_rate_hz).astype(np.int64)
        frame = np.clip(frame, 0, self.last_frame) if self.last_frame is not None else np.maximum(frame, 0)
        local = frame - window.first_frame
        origins, direction = gaze_directions(fixations, times_s, local, window)

        # Angular noise: half of the variance wanders slowly (fixation scatter, drift), half is white.
        sigma = np.radians(self.model.noise_deg) / np.sqrt(2.0)
        if self._slow_state is not None:
            drive = self._streams["drive"].standard_normal((count, 2)) * np.sqrt(1.0 - self.alpha**2)
            slow, self._slow_state = scipy.signal.lfilter(
                [1.0], [1.0, -self.alpha], drive, axis=0, zi=self._slow_state
            )
            noise = sigma * np.sqrt(0.5) * (slow + self._streams["white"].standard_normal((count, 2)))
            first, second = _perpendicular_basis(direction)
            direction = _unit(direction + noise[:, :1] * first + noise[:, 1:] * second)

        blinking = self._blinking(times_s)
        confidence = np.clip(0.8 + 0.2 * _betas(self._streams["confidence"], count), 0.0, 1.0)
        if blinking.any():
            # The eyelid covers the pupil: the tracker reports a garbage ray with no confidence.
            first, second = _perpendicular_basis(direction[blinking])
            garbage = np.radians(15.0) * self._streams["garbage"].standard_normal((int(blinking.sum()), 2))
            direction[blinking] = _unit(direction[blinking] + garbage[:, :1] * first + garbage[:, 1:] * second)
            confidence[blinking] = 0.0
        return GazeStream(
            times_s=times_s,
            origins=origins,
            far_points=origins + FAR_POINT_M * direction,
            confidence=confidence,
        )

    def _blinking(self, times_s: FloatArray) -> NDArray[np.bool_]:
        if self._blink_rng is not None and times_s[-1] >= self._blinks_until_s:
            # Endless: Poisson onsets over the span up to a little past the last sample.
            start, end = self._blinks_until_s, float(times_s[-1]) + 1.0
            count = self._blink_rng.poisson(self.model.blinks_per_min * (end - start) / 60.0)
            onsets = np.sort(self._blink_rng.uniform(start, end, count))
            ends = onsets + self._blink_rng.gamma(4.0, self.model.blink_mean_s / 4.0, count)
            self._onsets = np.concatenate([self._onsets, onsets])
            self._ends = np.concatenate([self._ends, ends])
            self._blinks_until_s = end
        mask = blink_mask(times_s, self._onsets, self._ends)
        # Blinks over before the last sample are of no further use.
        keep = self._ends > times_s[-1]
        self._onsets, self._ends = self._onsets[keep], self._ends[keep]
        return mask


def look_targets_at_frames(
    fixations: Fixations, frame_times_s: FloatArray, object_poses: FloatArray, base_poses: FloatArray
) -> FloatArray:
    """The fixated point at every frame (no saccade, no noise), shape (T, 3): what the head follows."""
    frame = np.arange(frame_times_s.size, dtype=np.int64)
    points, _ = fixations.targets(frame_times_s, frame, object_poses, base_poses)
    return points
