"""Time in one place: how other clocks map to a session's, and streams resampled at other times.

A session has one time base: seconds from its start, float64 (DESIGN.md 2). Other devices
keep their own clocks (Pupil Capture's, Motive's); their samples reach the session's time
through an offset, ``session_time = device_time + offset_s``:

* :class:`ClockSync` says how an importer learns the offset of a recorded device stream
  (given, one event seen on both clocks, or the wall clocks of both);
* :func:`offset_from_round_trips` estimates it live from request/reply round trips (the
  reply carries the device's time; the quickest round trip bounds the error best), as
  capture asks Pupil Remote for its clock;
* :func:`poses_at_times` resamples pose tracks at other times (linear positions, slerp
  rotations), across short gaps only.

The gaze stream is aligned to the motion-capture frames when a recording is loaded
(:func:`hara.recording.align_gaze`), so nothing is lost when recording.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.errors import HaraInputError
from hara.geometry import slerp_quaternions


@dataclass(frozen=True)
class ClockSync:
    """How Pupil's clock maps to the session's: exactly one way must be given.

    Attributes
    ----------
    offset_s : float, optional
        ``session_time = pupil_time + offset_s``.
    pupil_time_s, session_time_s : float, optional
        One event seen on both clocks (give both, or ``annotation`` with ``session_time_s``).
    annotation : str, optional
        Label of a Pupil annotation that marks the event (``annotations.csv`` of an
        export, or ``annotation.pldata`` of a recording).
    wall_clock : bool
        Use the recording's ``info.player.json`` (Pupil clock to Unix time) and the
        session's ``start_time_unix``.
    """

    offset_s: float | None = None
    pupil_time_s: float | None = None
    session_time_s: float | None = None
    annotation: str | None = None
    wall_clock: bool = False

    @classmethod
    def parse(cls, text: str) -> ClockSync:
        """A sync event from the CLI: ``PUPIL_TIME=SESSION_TIME`` or ``annotation:LABEL=SESSION_TIME``."""
        left, sep, right = text.partition("=")
        try:
            session_time = float(right)
        except ValueError:
            session_time = float("nan")
        if not sep or not np.isfinite(session_time):
            raise HaraInputError(
                f"A sync event is PUPIL_TIME=SESSION_TIME or annotation:LABEL=SESSION_TIME. Got {text!r} instead."
            )
        if left.startswith("annotation:"):
            return cls(annotation=left.removeprefix("annotation:"), session_time_s=session_time)
        try:
            return cls(pupil_time_s=float(left), session_time_s=session_time)
        except ValueError:
            raise HaraInputError(f"The Pupil time of the sync event {text!r} is not a number.") from None


@dataclass(frozen=True)
class ClockOffset:
    """An estimated clock offset: ``session_time = device_time + offset_s``.

    Attributes
    ----------
    offset_s : float
    round_trip_s : float
        The round trip it was measured in; the offset is off by at most half of it.
    """

    offset_s: float
    round_trip_s: float

    @property
    def uncertainty_s(self) -> float:
        """The largest error of :attr:`offset_s` if the device answered any time during the round trip."""
        return self.round_trip_s / 2.0


def offset_from_round_trips(sent_s: npt.ArrayLike, device_s: npt.ArrayLike, received_s: npt.ArrayLike) -> ClockOffset:
    """The device clock's offset from request/reply round trips; the quickest one wins.

    Each round trip sends a request at local time ``sent_s``, the device answers with its
    time ``device_s``, and the reply arrives at ``received_s``; the device's time is taken
    as that of the round trip's midpoint (network delay the same both ways).

    Parameters
    ----------
    sent_s, device_s, received_s : array_like, shape (R,)
        Seconds; the local times on the session's clock.

    Raises
    ------
    HaraInputError
        When there is no round trip, the arrays differ in length or hold non-finite values,
        or a reply arrived before its request.
    """
    sent = np.asarray(sent_s, dtype=np.float64).reshape(-1)
    device = np.asarray(device_s, dtype=np.float64).reshape(-1)
    received = np.asarray(received_s, dtype=np.float64).reshape(-1)
    if not sent.size or not (sent.size == device.size == received.size):
        raise HaraInputError(f"A clock offset needs round trips of three equal lengths; got {sent.size}, "
                             f"{device.size} and {received.size} times.")
    if not (np.all(np.isfinite(sent)) and np.all(np.isfinite(device)) and np.all(np.isfinite(received))):
        raise HaraInputError("The round-trip times of a clock offset must be finite numbers.")
    trips = received - sent
    if np.any(trips < 0):
        raise HaraInputError("A reply cannot arrive before its request: the round-trip times are out of order.")
    best = int(np.argmin(trips))
    return ClockOffset(offset_s=float((sent[best] + received[best]) / 2.0 - device[best]), round_trip_s=float(trips[best]))


def poses_at_times(
    times_s: npt.ArrayLike,
    poses: npt.ArrayLike,
    query_times_s: npt.ArrayLike,
    *,
    max_gap_s: float,
    snap_s: float = 1e-6,
) -> NDArray[np.float64]:
    """Interpolate pose tracks at other times (linear positions, slerp rotations).

    A query time gets a pose when tracked samples lie on both sides of it no more than
    ``max_gap_s`` apart, or one lies within ``snap_s`` of it (clock rounding); otherwise NaN.

    Parameters
    ----------
    times_s : array_like, shape (T,)
        Sample times, seconds, increasing.
    poses : array_like, shape (T, B, 7)
        Position and quaternion (x, y, z, w); NaN where not tracked.
    query_times_s : array_like, shape (Q,)
    max_gap_s : float
        Largest gap between two samples that is interpolated across, seconds.
    snap_s : float
        A sample this close to a query time is taken as lying on it, seconds.

    Returns
    -------
    ndarray, shape (Q, B, 7)
    """
    times = np.asarray(times_s, dtype=np.float64)
    values = np.asarray(poses, dtype=np.float64)
    query = np.asarray(query_times_s, dtype=np.float64)
    out = np.full((query.size, values.shape[1], 7), np.nan)
    for body in range(values.shape[1]):  # a handful of bodies; the frames are vectorized
        tracked = np.isfinite(values[:, body]).all(axis=1)
        sample_times, samples = times[tracked], values[tracked, body]
        if sample_times.size == 0:
            continue
        after = np.searchsorted(sample_times, query, side="left")
        after_c = np.clip(after, 0, sample_times.size - 1)
        before_c = np.clip(after - 1, 0, sample_times.size - 1)
        near_after = np.abs(sample_times[after_c] - query) <= snap_s
        near_before = np.abs(sample_times[before_c] - query) <= snap_s
        gap = sample_times[after_c] - sample_times[before_c]
        valid = near_after | near_before | ((after > 0) & (after < sample_times.size) & (gap <= max_gap_s))
        weight = np.clip((query - sample_times[before_c]) / np.where(gap > 0, gap, 1.0), 0, 1)
        position = (1 - weight[:, None]) * samples[before_c, :3] + weight[:, None] * samples[after_c, :3]
        rotation = slerp_quaternions(samples[before_c, 3:], samples[after_c, 3:], weight)
        on_after = (near_after & ~near_before)[:, None]  # a sample on the query time is taken as it is
        position = np.where(near_before[:, None], samples[before_c, :3],
                            np.where(on_after, samples[after_c, :3], position))
        rotation = np.where(near_before[:, None], samples[before_c, 3:],
                            np.where(on_after, samples[after_c, 3:], rotation))
        out[valid, body, :3] = position[valid]
        out[valid, body, 3:] = rotation[valid]
    return out


__all__ = ["ClockOffset", "ClockSync", "offset_from_round_trips", "poses_at_times"]
