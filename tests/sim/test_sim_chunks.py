"""Sessions in chunks: put together, bit for bit the session made at once; endless ones stay small."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.signal

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.recording import GazeStream, Recording
from hara.recording_file import read_recording, write_recording
from hara.sim import (
    Scenario,
    SimChunk,
    SimulatedSession,
    simulate_chunks,
    simulate_session,
    simulate_session_with_truth,
    write_simulated_session,
)
from hara.sim.actor import Body, _low_pass, _unwrapped, skeleton_poses
from hara.sim.annotation import LabelTracker
from hara.sim.gaze import FrameWindow, blink_mask, gaze_directions, look_targets_at_frames
from hara.sim.script import SessionScript
from hara.sim.streams import accumulated, differences, exact_median, forked, normals, skip
from hara.sim.tracking import jittered_with
from hara.sim.tracks import base_poses

# --------------------------------------------------------------------------------------
# The reference: the simulator before chunks (simulator version 1), every stage over the
# whole session at once, each stage's generator drawn in this order.


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def _basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(d[:, 2:3]) < 0.9, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    first = np.cross(d, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    return first, np.cross(d, first)


def _runs_at_once(frames: int, rate_per_min: float, mean_s: float, rate: float, rng: np.random.Generator) -> np.ndarray:
    mask = np.zeros(frames, dtype=bool)
    count = rng.poisson(rate_per_min * frames / rate / 60.0) if rate_per_min > 0 else 0
    if count == 0:
        return mask
    starts = rng.integers(0, frames, count)
    lengths = np.maximum(1, np.rint(rng.gamma(2.0, mean_s / 2.0, count) * rate).astype(np.int64))
    marks = np.zeros(frames + 1, dtype=np.int64)
    np.add.at(marks, starts, 1)
    np.add.at(marks, np.minimum(starts + lengths, frames), -1)
    return np.cumsum(marks[:-1]) > 0


def _labels_at_once(segments: list[tuple[float, float, str]], end_s: float, jitter_s: float, rng) -> tuple:
    bounds = [segments[0][0]] + [end for _, end, _ in segments]
    bounds[-1] = end_s
    keep = np.diff(bounds) > 1e-6
    kept = np.concatenate([[bounds[0]], np.asarray(bounds[1:])[keep]])
    names = [label for (_, _, label), k in zip(segments, keep, strict=True) if k]
    exact = Segments.from_labels(kept, names, LabelVocabulary()).merged_runs()
    if jitter_s <= 0 or len(exact) < 2:
        return exact, exact
    moved = exact.boundaries_s.copy()
    durations = np.diff(moved)
    room = 0.45 * np.minimum(durations[:-1], durations[1:])
    moved[1:-1] += np.clip(jitter_s * rng.standard_normal(room.size), -room, room)
    return exact, Segments(moved, exact.label_ids, exact.vocabulary)


def session_at_once(duration_s: float, seed: int, scenario: Scenario, session_index: int = 0) -> tuple:
    """(recording, noise-free object poses, exact labels) as the simulator made them before chunks."""
    actor = scenario.actors[session_index % len(scenario.actors)]
    plan_rng, gaze_rng, noise_rng, label_rng = (np.random.default_rng((seed, session_index, s)) for s in range(4))
    plan = SessionScript(scenario, actor, plan_rng, duration_s).run()
    rate, scene = scenario.frame_rate_hz, scenario.scene
    times = np.arange(int(np.floor(duration_s * rate + 1e-9))) / rate
    base = plan.base.at(times)
    base_pose = base_poses(base)
    objects = np.empty((times.size, len(scene.objects), 7))
    for index in range(len(scene.objects)):
        if index not in plan.lids:
            objects[:, index] = plan.objects[index].render(times)
    for index, lid in plan.lids.items():
        objects[:, index] = lid.poses(times, objects[:, lid.base_index])
    body = Body.from_height(actor.height_m)
    hands = {s: plan.hands[s].render(times, base_pose, body.rest_hand_in_base(s), objects) for s in "LR"}
    look = look_targets_at_frames(plan.fixations, times, objects, base_pose)
    walk_speed = np.hypot(*np.gradient(base[:, :2], axis=0).T) * rate
    skeleton = skeleton_poses(body, base, hands, look, walk_speed=walk_speed, times_s=times, frame_rate_hz=rate)
    joints = np.full((times.size, len(scene.skeleton.joints), 7), np.nan)
    for k, name in enumerate(scene.skeleton.joints):
        if name in skeleton.joint_poses:
            joints[:, k] = skeleton.joint_poses[name]

    model, rng = scenario.gaze, gaze_rng
    period, count = 1.0 / model.rate_hz, int(duration_s * model.rate_hz * 1.1) + 16
    intervals = period * np.clip(1.0 + model.timestamp_jitter * rng.standard_normal(count), 0.3, 3.0)
    if model.timestamp_jitter > 0:
        intervals += period * (rng.random(count) < 0.01)
    gaze_times = rng.uniform(0.0, period) + np.concatenate([[0.0], np.cumsum(intervals[:-1])])
    gaze_times = gaze_times[gaze_times < duration_s]
    frame = np.clip(np.rint(gaze_times * (1.0 / np.median(np.diff(times)))).astype(np.int64), 0, times.size - 1)
    window = FrameWindow(0, times, skeleton.eyes, objects, base_pose)
    origins, direction = gaze_directions(plan.fixations, gaze_times, frame, window)
    sigma, g = np.radians(model.noise_deg) / np.sqrt(2.0), gaze_times.size
    if sigma > 0:
        alpha = np.exp(-float(np.median(np.diff(gaze_times))) / 0.3)
        drive = rng.standard_normal((g, 2)) * np.sqrt(1.0 - alpha**2)
        slow, _ = scipy.signal.lfilter([1.0], [1.0, -alpha], drive, axis=0, zi=rng.standard_normal((1, 2)) * alpha)
        noise = sigma * np.sqrt(0.5) * (slow + rng.standard_normal((g, 2)))
        first, second = _basis(direction)
        direction = _unit(direction + noise[:, :1] * first + noise[:, 1:] * second)
    blinking = np.zeros(g, dtype=bool)
    if model.blinks_per_min > 0:
        blinks = rng.poisson(model.blinks_per_min * float(gaze_times[-1]) / 60.0)
        onsets = np.sort(rng.uniform(0.0, float(gaze_times[-1]), blinks))
        blinking = blink_mask(gaze_times, onsets, onsets + rng.gamma(4.0, model.blink_mean_s / 4.0, blinks))
    confidence = np.clip(0.8 + 0.2 * rng.beta(5.0, 1.5, g), 0.0, 1.0)
    if blinking.any():
        first, second = _basis(direction[blinking])
        garbage = np.radians(15.0) * rng.standard_normal((int(blinking.sum()), 2))
        direction[blinking] = _unit(direction[blinking] + garbage[:, :1] * first + garbage[:, 1:] * second)
        confidence[blinking] = 0.0
    gaze = GazeStream(gaze_times, origins, origins + 10.0 * direction, confidence)

    exact, labels = _labels_at_once(plan.segments, duration_s, scenario.annotator_jitter_s, label_rng)

    tracking, rng = scenario.tracking, noise_rng
    noisy_objects, noisy_joints = objects.copy(), joints.copy()
    if tracking.marker_jitter_m > 0:
        shape = objects.shape[:-1] + (3,)
        noisy_objects = jittered_with(objects, tracking.marker_jitter_m, rng.standard_normal(shape), rng.standard_normal(shape))
    for index in range(objects.shape[1]):
        noisy_objects[_runs_at_once(times.size, tracking.dropouts_per_min, tracking.dropout_mean_s, rate, rng), index] = np.nan
    if tracking.marker_jitter_m > 0:
        shape = joints.shape[:-1] + (3,)
        noisy_joints = jittered_with(joints, tracking.marker_jitter_m, rng.standard_normal(shape), rng.standard_normal(shape))
    head = scene.skeleton.index(scene.skeleton.head)
    if head is not None:
        glitched = _runs_at_once(times.size, tracking.head_glitches_per_min, tracking.head_glitch_mean_s, rate, rng)
        if glitched.any():
            from hara.geometry import compose_quaternions
            from hara.sim.actor import head_glitch_rotation

            run_id = np.cumsum(np.diff(np.concatenate([[0], glitched.astype(np.int64)])) == 1)[glitched]
            rotations = head_glitch_rotation(rng, int(run_id.max()))[run_id - 1]
            poses = noisy_joints[:, head]
            poses[glitched, 3:] = compose_quaternions(poses[glitched, 3:], rotations)
    recording = Recording(scene, times, noisy_objects, noisy_joints, gaze, labels, source="simulator")
    return recording, objects, exact


def _joined(chunks: list[SimChunk]) -> dict[str, np.ndarray]:
    def cat(get):  # noqa: ANN001, ANN202
        return np.concatenate([get(c) for c in chunks])

    return {
        "times_s": cat(lambda c: c.times_s),
        "object_poses": cat(lambda c: c.object_poses),
        "joint_poses": cat(lambda c: c.joint_poses),
        "gaze.times_s": cat(lambda c: c.gaze.times_s),
        "gaze.origins": cat(lambda c: c.gaze.origins),
        "gaze.far_points": cat(lambda c: c.gaze.far_points),
        "gaze.confidence": cat(lambda c: c.gaze.confidence),
        "truth.object_poses": cat(lambda c: c.truth.object_poses),
    }


def _same_labels(a: Segments | None, b: Segments | None) -> bool:
    return (
        a is not None
        and b is not None
        and np.array_equal(a.boundaries_s, b.boundaries_s)
        and np.array_equal(a.label_ids, b.label_ids)
        and a.vocabulary == b.vocabulary
    )


def _assert_identical(actual: np.ndarray, expected: np.ndarray, name: str) -> None:
    assert actual.shape == expected.shape, name
    same = (actual == expected) | (np.isnan(actual) & np.isnan(expected))
    assert same.all(), f"{name}: {int((~same).sum())} values differ"


@pytest.mark.parametrize(
    ("duration_s", "chunk_s", "seed", "session_index", "variant"),
    [
        (30.0, 10.0, 11, 0, "thesis"),
        (30.0, 37 / 120.0, 4, 1, "thesis"),
        (47.3, 3.3, 2, 0, "annotator jitter"),
        (60.0, 60.0, 5, 1, "thesis"),
        (90.0, 25.0, 9, 2, "no noise"),
        (120.0, 10.0, 8, 0, "annotator jitter"),
    ],
)
def test_the_chunks_put_together_are_the_session_made_at_once(duration_s, chunk_s, seed, session_index, variant) -> None:
    scenario = {
        "thesis": Scenario(),
        "annotator jitter": dataclasses.replace(Scenario(), annotator_jitter_s=0.1),
        "no noise": Scenario().without_noise(),
    }[variant]
    reference, truth_objects, exact = session_at_once(duration_s, seed, scenario, session_index)
    chunks = list(
        simulate_chunks(duration_s=duration_s, seed=seed, scenario=scenario, session_index=session_index, chunk_s=chunk_s)
    )
    joined = _joined(chunks)
    for name in ("times_s", "object_poses", "joint_poses"):
        _assert_identical(joined[name], getattr(reference, name), name)
    for name in ("times_s", "origins", "far_points", "confidence"):
        _assert_identical(joined[f"gaze.{name}"], getattr(reference.gaze, name), f"gaze.{name}")
    _assert_identical(joined["truth.object_poses"], truth_objects, "truth.object_poses")
    labels, exact_labels = chunks[-1].labels, chunks[-1].truth.labels
    assert labels is not None and exact_labels is not None and reference.labels is not None
    np.testing.assert_array_equal(labels.boundaries_s, reference.labels.boundaries_s)
    np.testing.assert_array_equal(labels.label_ids, reference.labels.label_ids)
    np.testing.assert_array_equal(exact_labels.boundaries_s, exact.boundaries_s)


def test_chunks_tile_the_session_and_carry_the_labels_final_so_far() -> None:
    scenario = dataclasses.replace(Scenario(), annotator_jitter_s=0.1)
    recording = simulate_session(duration_s=30.0, seed=3, scenario=scenario)
    chunks = list(simulate_chunks(duration_s=30.0, seed=3, scenario=scenario, chunk_s=7.0))
    assert [c.index for c in chunks] == list(range(5))
    assert [c.times_s.size for c in chunks] == [840] * 4 + [240]
    assert chunks[0].start_s == 0.0 and chunks[-1].end_s == 30.0
    for chunk, following in zip(chunks, chunks[1:], strict=False):
        assert chunk.end_s == following.start_s == following.times_s[0]
        assert chunk.gaze.times_s.min() >= chunk.start_s and chunk.gaze.times_s.max() < chunk.end_s
    final = recording.labels
    assert final is not None
    known = [c.labels.boundaries_s.size if c.labels is not None else 0 for c in chunks]
    assert known == sorted(known) and known[-1] == final.boundaries_s.size
    for chunk in chunks:
        if chunk.labels is not None:
            n = chunk.labels.boundaries_s.size
            np.testing.assert_array_equal(chunk.labels.boundaries_s, final.boundaries_s[:n])
            assert chunk.labels.boundaries_s[-1] <= chunk.end_s


def test_the_session_with_truth_is_the_chunks_too() -> None:
    recording, truth = simulate_session_with_truth(duration_s=40.0, seed=6)
    session = SimulatedSession(duration_s=40.0, seed=6, chunk_s=4.0)
    grasps = [e for e in session.plan.events if e.kind == "grasp"]
    joined = _joined(list(session.chunks()))
    _assert_identical(joined["object_poses"], recording.object_poses, "object_poses")
    _assert_identical(joined["truth.object_poses"], truth.object_poses, "truth.object_poses")
    assert [e for e in truth.events if e.kind == "grasp"] == grasps
    assert recording.metadata["grasps"] == str(len(grasps)) == session.metadata["grasps"]


# --------------------------------------------------------------------------------------
# Endless sessions


def test_an_endless_session_plans_what_a_long_one_does() -> None:
    """Before the end game of a finite session (its last 40 s), the plan and so the noise-free
    frames are the same, to rounding: a hold after a walk gets its closing keyframe only when
    the next walk is planned, which moves the held pose by an ulp. The noise comes from other
    streams."""
    _, truth = simulate_session_with_truth(duration_s=100.0, seed=2)
    endless = simulate_chunks(duration_s=None, seed=2, chunk_s=10.0)
    chunks = [next(endless) for _ in range(6)]
    frames = sum(c.times_s.size for c in chunks)
    objects = np.concatenate([c.truth.object_poses for c in chunks])
    joints = np.concatenate([c.truth.joint_poses for c in chunks])
    np.testing.assert_allclose(objects, truth.object_poses[:frames], rtol=0, atol=1e-9)
    np.testing.assert_allclose(joints, truth.joint_poses[:frames], rtol=0, atol=1e-9)
    labels = chunks[-1].truth.labels
    assert labels is not None and 40.0 < labels.boundaries_s[-1] <= 60.0
    np.testing.assert_array_equal(labels.boundaries_s, truth.labels.boundaries_s[: labels.boundaries_s.size])


def test_an_endless_session_keeps_only_recent_history() -> None:
    session = SimulatedSession(duration_s=None, seed=1, chunk_s=4.0)
    stream = session.chunks()

    def held() -> int:
        plan = session.plan
        return (
            len(plan.base.key_times_s)
            + sum(len(track.pieces) for track in plan.objects)
            + sum(len(lid.key_times_s) for lid in plan.lids.values())
            + sum(len(hand.pieces) for hand in plan.hands.values())
            + len(plan.fixations.start_s)
            + len(plan.segments)
            + len(plan.events)
        )

    sizes, gaze_samples, tracked = [], 0, []
    for index in range(45):  # 3 minutes
        chunk = next(stream)
        gaze_samples += len(chunk.gaze)
        tracked.append(np.isfinite(chunk.object_poses).all(axis=2).mean())
        if index % 15 == 14:
            sizes.append(held())
    assert max(sizes) < 120, sizes
    assert chunk.end_s == pytest.approx(180.0)
    assert gaze_samples / 180.0 == pytest.approx(200.0, rel=0.05)
    assert 0.97 < np.mean(tracked) < 1.0  # dropouts happen, as in a session of known length
    assert chunk.labels is not None and chunk.labels.boundaries_s[-1] > 150.0
    assert session.metadata["duration"] == "endless" and "grasps" not in session.metadata


def test_an_endless_session_is_reproducible() -> None:
    first = simulate_chunks(duration_s=None, seed=4, chunk_s=3.0)
    second = simulate_chunks(duration_s=None, seed=4, chunk_s=3.0)
    for _ in range(5):
        a, b = next(first), next(second)
        np.testing.assert_array_equal(a.object_poses, b.object_poses)
        np.testing.assert_array_equal(a.gaze.far_points, b.gaze.far_points)


# --------------------------------------------------------------------------------------
# Boundaries


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"duration_s": 9.0}, r"must last at least 10 s\. Got 9\.0 s instead"),
        ({"duration_s": 20.0, "chunk_s": 0.001}, r"chunk_s must be at least one frame \(0\.008333 s\)\. Got 0\.001"),
    ],
)
def test_bad_sizes_are_refused(kwargs, message) -> None:
    with pytest.raises(HaraInputError, match=message):
        simulate_chunks(seed=1, **kwargs)


def test_a_session_gives_its_chunks_once() -> None:
    session = SimulatedSession(duration_s=10.0, seed=1)
    assert len(list(session.chunks())) == 1
    with pytest.raises(HaraInputError, match=r"gives its chunks once"):
        session.chunks()


def test_a_session_written_in_chunks_is_the_file_of_the_whole_session(tmp_path) -> None:
    write_recording(tmp_path / "whole.h5", simulate_session(duration_s=25.0, seed=7, session_index=1))
    seen = []
    frames = write_simulated_session(tmp_path / "chunked.h5", duration_s=25.0, seed=7, session_index=1, on_chunk=seen.append)
    whole, chunked = read_recording(tmp_path / "whole.h5"), read_recording(tmp_path / "chunked.h5")
    assert frames == len(whole) == 3000 and len(seen) == 3
    for name in ("times_s", "object_poses", "joint_poses"):
        _assert_identical(getattr(chunked, name), getattr(whole, name), name)
    for name in ("times_s", "origins", "far_points", "confidence"):
        _assert_identical(getattr(chunked.gaze, name), getattr(whole.gaze, name), name)
    assert _same_labels(chunked.labels, whole.labels) and chunked.metadata == whole.metadata
    assert (chunked.source, chunked.start_time_unix) == (whole.source, whole.start_time_unix)


def test_a_session_that_fails_half_way_leaves_no_file(tmp_path) -> None:
    def stop(chunk: SimChunk) -> None:
        if chunk.index == 1:
            raise HaraInputError("stopped")

    with pytest.raises(HaraInputError, match="stopped"):
        write_simulated_session(tmp_path / "s.h5", duration_s=30.0, seed=1, on_chunk=stop)
    assert not (tmp_path / "s.h5").exists()
    with pytest.raises(HaraInputError, match=r"already exists; pass --force"):
        (tmp_path / "t.h5").write_bytes(b"")
        write_simulated_session(tmp_path / "t.h5", duration_s=30.0, seed=1)


# --------------------------------------------------------------------------------------
# The pieces: each continued over runs gives what it gives over the whole


def _pieces(values: np.ndarray, cuts: list[int]) -> list[np.ndarray]:
    return np.split(values, cuts)


def test_streams_drawn_in_pieces_and_skipped_are_the_stream_drawn_at_once() -> None:
    rng = np.random.default_rng(1)
    at_once = rng.standard_normal(3_000_003)
    after = rng.random()
    other = np.random.default_rng(1)
    start = forked(other)
    skip(other, normals, 3_000_003)
    assert other.random() == after
    np.testing.assert_array_equal(np.concatenate([start.standard_normal(n) for n in (1, 999_999, 2_000_003)]), at_once)


def test_accumulated_and_differences_continue_over_pieces() -> None:
    values = np.random.default_rng(2).standard_normal(10_001) * 6.3
    cuts = [1, 2, 500, 501, 9_999]
    sums, carry = [], None
    for piece in _pieces(values, cuts):
        sums.append(accumulated(piece, carry))
        carry = float(sums[-1][-1])
    np.testing.assert_array_equal(np.concatenate(sums), np.cumsum(values))
    np.testing.assert_array_equal(np.concatenate(list(differences(_pieces(values, cuts)))), np.diff(values))


@pytest.mark.parametrize("count", [1, 2, 7, 1000, 100_001])
def test_exact_median_is_numpys_median(count) -> None:
    rng = np.random.default_rng(count)
    values = rng.gamma(2.0, 1.0, count)
    assert exact_median(lambda: _pieces(values, [count // 3, count // 2])) == np.median(values)
    ties = np.round(values, 1)
    assert exact_median(lambda: _pieces(ties, [count // 2])) == np.median(ties)
    frames = np.diff(np.arange(count + 1) / 120.0)
    assert exact_median(lambda: _pieces(frames, [count // 4])) == np.median(frames)
    assert np.isnan(exact_median(lambda: [np.zeros(0)]))


def test_unwrap_and_low_pass_continue_over_pieces() -> None:
    angles = np.cumsum(np.random.default_rng(3).normal(0.0, 1.5, 5_000))
    cuts = [1, 2, 1_200, 1_201, 4_999]
    unwrapped, state = [], None
    for piece in _pieces(angles, cuts):
        out, state = _unwrapped(piece, state)
        unwrapped.append(out)
    np.testing.assert_array_equal(np.concatenate(unwrapped), np.unwrap(angles))
    values = np.stack([angles, np.sin(angles)], axis=-1)
    filtered, previous = [], None
    for piece in _pieces(values, cuts):
        out, previous = _low_pass(piece, 0.12, 120.0, previous)
        filtered.append(out)
    whole, _ = _low_pass(values, 0.12, 120.0)
    np.testing.assert_array_equal(np.concatenate(filtered), whole)


def test_labels_taken_piece_by_piece_are_the_labels_made_at_once() -> None:
    rng = np.random.default_rng(4)
    names = ["null", "reaching", "placing", "null"]
    ends = np.cumsum(rng.choice([1e-7, 0.5, 1.3, 2.0], 60))
    starts = np.concatenate([[0.0], ends[:-1]])
    segments = [(float(s), float(e), names[int(k)]) for s, e, k in zip(starts, ends, rng.integers(0, 4, 60), strict=True)]
    for jitter in (0.0, 0.2):
        tracker = LabelTracker(jitter, np.random.default_rng(5))
        for piece in np.split(np.arange(60), [1, 2, 17, 40]):
            tracker.add([segments[int(i)] for i in piece])
            so_far = tracker.labels()
            assert so_far is None or so_far.boundaries_s[-1] <= segments[int(piece[-1])][1]
        tracker.finish(float(ends[-1]) + 0.25)
        exact, moved = _labels_at_once(segments, float(ends[-1]) + 0.25, jitter, np.random.default_rng(5))
        assert _same_labels(tracker.labels(), moved) and _same_labels(tracker.exact_labels(), exact)


@pytest.mark.parametrize("duration_s", [60.0, None])
def test_a_head_glitch_keeps_its_rotation_across_chunks(duration_s) -> None:
    from hara.geometry import compose_quaternions, invert_quaternions
    from hara.sim import TrackingNoise

    noise = TrackingNoise(marker_jitter_m=0.0, dropouts_per_min=20.0, head_glitches_per_min=30.0)
    scenario = dataclasses.replace(Scenario(), tracking=noise)
    chunks = simulate_chunks(duration_s=duration_s, seed=3, scenario=scenario, chunk_s=3.0)
    chunks = [next(chunks) for _ in range(20)]
    head = scenario.scene.skeleton.joints.index("Head")
    measured = np.concatenate([c.joint_poses[:, head, 3:] for c in chunks])
    exact = np.concatenate([c.truth.joint_poses[:, head, 3:] for c in chunks])
    wrong = compose_quaternions(invert_quaternions(exact), measured)  # the glitch, in the head's frame
    wrong *= np.sign(wrong[:, 3:])
    glitched = np.abs(wrong[:, 3]) < 1.0 - 1e-9
    assert 0.08 < glitched.mean() < 0.35  # 30 a minute, 0.4 s each: 18 % of the time
    inside = glitched[1:] & glitched[:-1]
    change = np.linalg.norm(wrong[1:] - wrong[:-1], axis=1)
    assert change[inside].max() < 1e-9  # one rotation per glitch, whichever chunks it spans
    assert (change[glitched[1:] & ~glitched[:-1]].size) > 10
    lost = np.concatenate([np.isnan(c.object_poses[:, :, 0]) for c in chunks])
    assert 0.05 < lost.mean() < 0.12  # 20 dropouts a minute, 0.25 s each
