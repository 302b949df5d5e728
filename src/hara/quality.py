"""Tracking quality of a recording: teleports, frozen poses and likely id swaps.

A tracker can report a body as tracked while its pose is wrong: Motive's rigid-body solver
snaps to another marker cluster for a frame (a jump of metres in 8 ms), or holds the last
pose while the markers are occluded (identical values for many frames), and two bodies with
similar marker sets can exchange identities. Counting such frames as tracked made a real
take report "100.0 % tracked" with 30-38 jumps faster than 10 m/s per body. This module finds
them, vectorized over frames and bodies, so that ``hara info`` and importers can say so and the
tracked fraction can leave them out ("tracked (plausible)").

Bodies are the scene's objects followed by the skeleton's joints (stand-in rigid bodies
included), in that order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numpy.typing import NDArray

from hara.recording import Recording

#: A body moving faster than this between two tracked samples jumped (m/s). People in a
#: manipulation lab move a hand at up to about 2-5 m/s (a fast reach, a throw); a step faster
#: than 10 m/s between frames is a tracking error (a snap to other markers, a flipped solve).
TELEPORT_SPEED_M_S = 10.0

#: A body whose 7 pose values are identical in this many consecutive frames is frozen. A real
#: tracker's noise (tenths of a millimetre even for a body at rest) changes the last digits of
#: every frame, so identical poses are a held last value (occlusion), not a measurement; two
#: equal frames may still come from a bridge that resent one frame, three may not.
FROZEN_MIN_FRAMES = 3

#: Candidate steps of the id-swap test are checked this many at a time (memory: steps x B x B).
_SWAP_CHUNK = 8192


@dataclass(frozen=True)
class BodyQuality:
    """The quality of one body's track.

    Attributes
    ----------
    name : str
    kind : {"object", "joint"}
    tracked_fraction : float
        Frames with a finite pose, 0..1 (what the tracker calls tracked).
    plausible_fraction : float
        Frames with a finite pose that is neither a jump's landing nor a frozen repeat, 0..1.
    teleports : int
        Steps between tracked samples faster than the speed threshold.
    worst_speed_m_s : float
        The fastest step between tracked samples, m/s (0 with fewer than 2 samples).
    frozen_stretches : int
        Runs of at least ``FROZEN_MIN_FRAMES`` identical poses.
    frozen_s : float
        How long those poses were held, seconds (from each run's first frame to its last).
    id_swaps : int
        Steps where this body and another one exchanged positions.
    swapped_with : tuple of str
        The other bodies of those swaps, each named once.
    """

    name: str
    kind: str
    tracked_fraction: float
    plausible_fraction: float
    teleports: int
    worst_speed_m_s: float
    frozen_stretches: int
    frozen_s: float
    id_swaps: int
    swapped_with: tuple[str, ...] = ()

    @property
    def has_problems(self) -> bool:
        return bool(self.teleports or self.frozen_stretches or self.id_swaps)

    def to_json(self) -> dict[str, Any]:
        return {
            "teleports": {"count": self.teleports, "worst_speed_m_s": self.worst_speed_m_s},
            "frozen": {"count": self.frozen_stretches, "total_s": self.frozen_s},
            "id_swaps": {"count": self.id_swaps, "with": list(self.swapped_with)},
            "tracked_plausible_fraction": self.plausible_fraction,
        }


@dataclass(frozen=True)
class QualityReport:
    """Per-body quality and the frames that count as tracked.

    Attributes
    ----------
    bodies : tuple of BodyQuality
        Objects, then joints.
    plausible : ndarray of bool, shape (T, B)
        Per frame and body: tracked and neither a jump's landing nor a frozen repeat.
    speed_threshold_m_s : float
    frozen_min_frames : int
    """

    bodies: tuple[BodyQuality, ...]
    plausible: NDArray[np.bool_]
    speed_threshold_m_s: float = TELEPORT_SPEED_M_S
    frozen_min_frames: int = FROZEN_MIN_FRAMES

    def body(self, name: str) -> BodyQuality:
        """The entry of the body called ``name`` (objects are searched first)."""
        for entry in self.bodies:
            if entry.name == name:
                return entry
        raise KeyError(name)


#: Frames per block of the first pass: blocks of about 20 MB stay in cache-friendly sizes
#: (a 60-minute session at 120 Hz with 22 bodies holds 530 MB of poses).
_BLOCK_FRAMES = 16384
_ONES7 = np.ones(7)


@dataclass(frozen=True)
class _Steps:
    """Per frame and body: tracked, the speed from the previous tracked sample, a repeated pose."""

    finite: NDArray[np.bool_]  # (T, B): the pose is finite
    speed_m_s: NDArray[np.float64]  # (T, B): NaN where there is no step into the frame
    same: NDArray[np.bool_]  # (T, B): the pose equals the previous frame's, both finite
    finite_keys: NDArray[np.int64] | None  # sorted body * T + frame of every finite pose; None: all finite

    def previous(self, frames: NDArray[np.int64], bodies: NDArray[np.int64]) -> NDArray[np.int64]:
        """The previous tracked frame of each (frame, body), -1 when there is none."""
        if self.finite_keys is None:
            return frames - 1
        count = self.finite.shape[0]
        where = np.searchsorted(self.finite_keys, bodies * count + frames) - 1
        key = self.finite_keys[np.maximum(where, 0)]
        return np.where((where >= 0) & (key // count == bodies), key % count, -1)


class _Tracks:
    """The poses of several groups of bodies (objects, joints) read as one (T, B, 7) array, uncopied."""

    def __init__(self, groups: list[NDArray[np.float64]]) -> None:
        self.groups = groups
        self.starts = np.cumsum([0] + [g.shape[1] for g in groups])

    def rows(self, frames: NDArray[np.int64]) -> NDArray[np.float64]:
        """Every body's pose at ``frames``, shape (F, B, 7)."""
        return np.concatenate([g[frames] for g in self.groups], axis=1)

    def at(self, frames: NDArray[np.int64], bodies: NDArray[np.int64]) -> NDArray[np.float64]:
        """The pose of each (frame, body) pair, shape (K, 7)."""
        out = np.empty((frames.size, 7))
        group = np.searchsorted(self.starts, bodies, side="right") - 1
        for index, poses in enumerate(self.groups):
            mine = group == index
            out[mine] = poses[frames[mine], bodies[mine] - self.starts[index]]
        return out


def _frame_steps(times_s: NDArray[np.float64], poses: NDArray[np.float64]
                 ) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """One pass over one group's poses, block by block: tracked, and the speed from the frame before."""
    count, n_bodies = poses.shape[:2]
    finite = np.zeros((count, n_bodies), dtype=bool)
    speed = np.full((count, n_bodies), np.nan)
    for first in range(0, count, _BLOCK_FRAMES):
        block = slice(first, min(first + _BLOCK_FRAMES, count))
        finite[block] = np.isfinite(poses[block] @ _ONES7)  # NaN and inf propagate through the sum
        if block.stop < 2:
            continue
        start = max(first, 1)
        delta = poses[start:block.stop, :, :3] - poses[start - 1 : block.stop - 1, :, :3]
        elapsed = (times_s[start:block.stop] - times_s[start - 1 : block.stop - 1])[:, None]
        speed[start:block.stop] = np.sqrt(np.einsum("tbi,tbi->tb", delta, delta)) / elapsed
    return finite, speed


def _steps(times_s: NDArray[np.float64], tracks: _Tracks) -> _Steps:
    """Tracked, speeds and repeats of every body.

    Most steps go from one frame to the next; only the first sample after an untracked
    stretch looks back further, gathered separately.
    """
    parts = [_frame_steps(times_s, poses) for poses in tracks.groups]
    finite = np.concatenate([p[0] for p in parts], axis=1)
    speed = np.concatenate([p[1] for p in parts], axis=1)
    # a repeated pose has a zero step first: compare the rotations of those few only
    same = np.zeros_like(finite)
    frames, bodies = np.nonzero(speed == 0.0)
    same[frames, bodies] = (tracks.at(frames, bodies)[:, 3:] == tracks.at(frames - 1, bodies)[:, 3:]).all(axis=-1)
    if finite.all():
        return _Steps(finite, speed, same, None)
    # NaN propagates: the speed into and out of an untracked frame is already NaN
    steps = _Steps(finite, speed, same, np.flatnonzero(finite.T).astype(np.int64))
    resumed = np.zeros_like(finite)
    resumed[1:] = finite[1:] & ~finite[:-1]
    frames, bodies = np.nonzero(resumed)
    back = steps.previous(frames, bodies)
    known = back >= 0
    frames, bodies, back = frames[known], bodies[known], back[known]
    delta = tracks.at(frames, bodies)[:, :3] - tracks.at(back, bodies)[:, :3]
    speed[frames, bodies] = np.linalg.norm(delta, axis=-1) / (times_s[frames] - times_s[back])
    return steps


def _landings(times_s: NDArray[np.float64], tracks: _Tracks, steps: _Steps,
              threshold: float) -> NDArray[np.bool_]:
    """Frames a jump landed on, leaving out the frame after a one-frame glitch (the jump back).

    A glitch out and back is two jumps; the second lands where the body was before the
    glitch, so that frame is a good one and stays tracked.
    """
    jumped = steps.speed_m_s > threshold  # NaN compares False
    frames, bodies = np.nonzero(jumped)
    prev = steps.previous(frames, bodies)
    second = jumped[prev, bodies]  # prev >= 0 here: a jump needs a previous sample
    frames, bodies, prev = frames[second], bodies[second], prev[second]
    before = steps.previous(prev, bodies)
    known = before >= 0
    frames, bodies, before = frames[known], bodies[known], before[known]
    distance = np.linalg.norm(tracks.at(frames, bodies)[:, :3] - tracks.at(before, bodies)[:, :3], axis=-1)
    back = distance <= threshold * (times_s[frames] - times_s[before])
    jumped[frames[back], bodies[back]] = False
    return jumped


def _frozen_repeats(same: NDArray[np.bool_], min_frames: int
                    ) -> tuple[NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Frames that repeat the previous pose within a frozen run, and the runs.

    Returns
    -------
    repeats : ndarray of bool, shape (T, B)
        True on every frame of a run but its first.
    run_body, run_first, run_last : ndarray of int, shape (R,)
        Each run's body and its first and last frame.
    """
    count, n_bodies = same.shape
    # runs of `same` per body: pad each body's column with False on both ends
    padded = np.zeros((n_bodies, count + 2), dtype=np.int8)
    padded[:, 1:-1] = same.T
    edges = np.diff(padded, axis=1)
    start_body, start = np.nonzero(edges == 1)  # first repeating frame
    _, end = np.nonzero(edges == -1)  # one past the last repeating frame (row-major: same order)
    long = (end - start) >= min_frames - 1
    run_body, run_first, run_last = start_body[long], start[long] - 1, end[long] - 1
    repeats = np.zeros((count, n_bodies), dtype=bool)
    if run_body.size:
        marks = np.zeros((n_bodies, count + 1), dtype=np.int64)
        np.add.at(marks, (run_body, run_first + 1), 1)
        np.add.at(marks, (run_body, run_last + 1), -1)
        repeats = np.cumsum(marks, axis=1)[:, :count].T > 0
    return repeats, run_body.astype(np.int64), run_first.astype(np.int64), run_last.astype(np.int64)


def _id_swaps(times_s: NDArray[np.float64], tracks: _Tracks, finite: NDArray[np.bool_],
              speed_m_s: NDArray[np.float64], threshold: float) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Pairs of bodies that jumped in the same step into each other's previous position.

    Returns
    -------
    first, second : ndarray of int, shape (S,)
        Body indices of each swap (first < second), one entry per step and pair.
    """
    jumped = np.zeros_like(finite)
    jumped[1:] = (speed_m_s[1:] > threshold) & finite[:-1]
    candidates = np.flatnonzero(jumped.sum(axis=1) >= 2)
    firsts, seconds = [], []
    for chunk in np.array_split(candidates, max(1, -(-candidates.size // _SWAP_CHUNK))):
        if chunk.size == 0:
            continue
        now, before = tracks.rows(chunk)[..., :3], tracks.rows(chunk - 1)[..., :3]  # (C, B, 3)
        reach = threshold * (times_s[chunk] - times_s[chunk - 1])[:, None, None]
        # cross[c, a, b]: body a now lies within reach of where body b was one frame before
        cross = np.linalg.norm(now[:, :, None, :] - before[:, None, :, :], axis=-1) <= reach
        both = jumped[chunk][:, :, None] & jumped[chunk][:, None, :]
        swapped = np.triu(cross & np.swapaxes(cross, 1, 2) & both, k=1)
        _, a, b = np.nonzero(swapped)
        firsts.append(a)
        seconds.append(b)
    if not firsts:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(firsts).astype(np.int64), np.concatenate(seconds).astype(np.int64)


def track_quality(
    times_s: npt.ArrayLike,
    poses: npt.ArrayLike | Sequence[npt.ArrayLike],
    names: tuple[str, ...],
    kinds: tuple[str, ...],
    *,
    speed_threshold_m_s: float = TELEPORT_SPEED_M_S,
    frozen_min_frames: int = FROZEN_MIN_FRAMES,
) -> QualityReport:
    """Find teleports, frozen stretches and id swaps in body tracks.

    Parameters
    ----------
    times_s : array_like, shape (T,)
        Frame times, seconds, increasing.
    poses : array_like, shape (T, B, 7), or a list of such arrays (T, B_i, 7)
        Position (m) and quaternion (x, y, z, w) per frame and body; NaN where untracked.
        A list (objects, joints) is read as the bodies of all its arrays in order, uncopied.
    names, kinds : tuple of str, length B
        Each body's name and kind ("object" or "joint").
    speed_threshold_m_s : float
        Steps between tracked samples faster than this are jumps (default
        :data:`TELEPORT_SPEED_M_S`).
    frozen_min_frames : int
        Runs of at least this many identical poses are frozen (default :data:`FROZEN_MIN_FRAMES`).

    Returns
    -------
    QualityReport
    """
    times = np.asarray(times_s, dtype=np.float64)
    groups = list(poses) if isinstance(poses, (list, tuple)) else [poses]
    tracks = _Tracks([np.asarray(g, dtype=np.float64) for g in groups])
    count, n_bodies = times.size, int(tracks.starts[-1])
    steps = _steps(times, tracks)
    finite = steps.finite
    landings = _landings(times, tracks, steps, speed_threshold_m_s)
    repeats, run_body, run_first, run_last = _frozen_repeats(steps.same, frozen_min_frames)
    swap_a, swap_b = _id_swaps(times, tracks, finite, steps.speed_m_s, speed_threshold_m_s)
    plausible = finite & ~landings & ~repeats

    jumps = (steps.speed_m_s > speed_threshold_m_s).sum(axis=0)
    worst = np.nan_to_num(np.nanmax(steps.speed_m_s, axis=0, initial=0.0)) if count else np.zeros(n_bodies)
    stretches = np.bincount(run_body, minlength=n_bodies)
    held_s = np.bincount(run_body, weights=times[run_last] - times[run_first], minlength=n_bodies)
    swaps = np.bincount(np.concatenate([swap_a, swap_b]), minlength=n_bodies)
    tracked = finite.mean(axis=0) if count else np.zeros(n_bodies)
    kept = plausible.mean(axis=0) if count else np.zeros(n_bodies)
    bodies = tuple(
        BodyQuality(
            name=names[i],
            kind=kinds[i],
            tracked_fraction=float(tracked[i]),
            plausible_fraction=float(kept[i]),
            teleports=int(jumps[i]),
            worst_speed_m_s=float(worst[i]),
            frozen_stretches=int(stretches[i]),
            frozen_s=float(held_s[i]),
            id_swaps=int(swaps[i]),
            swapped_with=tuple(dict.fromkeys(
                [names[int(b)] for b in swap_b[swap_a == i]] + [names[int(a)] for a in swap_a[swap_b == i]])),
        )
        for i in range(n_bodies)
    )
    return QualityReport(bodies, plausible, speed_threshold_m_s, frozen_min_frames)


def recording_quality(recording: Recording, **thresholds: Any) -> QualityReport:
    """:func:`track_quality` of a recording's objects, then its joints.

    Keyword arguments (``speed_threshold_m_s``, ``frozen_min_frames``) pass through.
    """
    scene = recording.scene
    poses = [recording.object_poses, recording.joint_poses]
    names = (*scene.object_names, *scene.skeleton.joints)
    kinds = ("object",) * len(scene.objects) + ("joint",) * len(scene.skeleton.joints)
    return track_quality(recording.times_s, poses, names, kinds, **thresholds)


def quality_summary(recording: Recording) -> str:
    """One or two lines on the recording's tracking quality, for an importer's report.

    Returns
    -------
    str
        "quality  ok: ..." when no body jumped, froze or swapped; otherwise the counts, the
        worst body and the plausible against the raw tracked share of the tracked bodies.
    """
    report = recording_quality(recording)
    tracked = [b for b in report.bodies if b.tracked_fraction > 0]
    if not tracked:
        return "quality  no body is tracked in any frame"
    raw = float(np.mean([b.tracked_fraction for b in tracked]))
    kept = float(np.mean([b.plausible_fraction for b in tracked]))
    bad = [b for b in tracked if b.has_problems]
    if not bad:
        return (f"quality  ok: no jump faster than {report.speed_threshold_m_s:g} m/s, no frozen pose, no id swap "
                f"in {len(tracked)} tracked bodies")
    fastest = max(tracked, key=lambda b: b.worst_speed_m_s)
    jumps = sum(b.teleports for b in tracked)
    frozen = sum(b.frozen_stretches for b in tracked)
    frozen_s = sum(b.frozen_s for b in tracked)
    swaps = sum(b.id_swaps for b in tracked) // 2
    first = (f"quality  {len(bad)} of {len(tracked)} tracked bodies look wrong: {jumps} jumps faster than "
             f"{report.speed_threshold_m_s:g} m/s (worst {fastest.worst_speed_m_s:.0f} m/s, {fastest.name}), "
             f"{frozen} frozen poses ({frozen_s:.1f} s), {swaps} likely id swaps")
    second = (f"         tracked (plausible) {100 * kept:.1f} % of frames against {100 * raw:.1f} % raw "
              f"(mean over tracked bodies); per body: hara info SESSION")
    return f"{first}\n{second}"
