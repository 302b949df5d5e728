"""The live ring buffer: fixed in size, and its windows give the inputs the whole stream gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from live_testing import live_session, quick_model

from hara.data.inputs import WINDOW_MARGIN_S
from hara.errors import HaraInputError
from hara.live.buffer import WINDOW_AFTER_S, LiveBuffer, window_span
from hara.recognition import live_window
from hara.recording import GAZE_MAX_GAP_S, GazeStream, Recording


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_buffer")


@pytest.fixture(scope="module")
def session(folder: Path) -> Recording:
    return live_session(folder, duration_s=20.0, seed=1)[0]


@pytest.fixture(scope="module")
def model(folder: Path):  # noqa: ANN201
    return quick_model(folder)[0]


def reference_window(whole: Recording, time_s: float, reach_s: float) -> Recording:
    """The slow reference: masks over the whole recording, and the samples up to the first valid one after the time."""
    start, end = time_s - reach_s - WINDOW_MARGIN_S, time_s + 2 * GAZE_MAX_GAP_S
    frames = np.array([start <= t < end for t in whole.times_s])
    valid = whole.gaze.valid()
    partner = next(t for t, ok in zip(whole.gaze.times_s, valid, strict=True) if ok and t > time_s + 1e-6)
    samples = np.array([start <= t < end or start <= t <= partner for t in whole.gaze.times_s])
    gaze = GazeStream(whole.gaze.times_s[samples], whole.gaze.origins[samples], whole.gaze.far_points[samples],
                      whole.gaze.confidence[samples])
    return Recording(whole.scene, whole.times_s[frames], whole.object_poses[frames], whole.joint_poses[frames], gaze)


def fill(buffer: LiveBuffer, whole: Recording, until_s: float, *, state: dict[str, int],
         rng: np.random.Generator) -> None:
    """Feed the whole stream up to ``until_s`` in chunks of random sizes, gaze before the frames after it."""
    frames_due = int(np.searchsorted(whole.times_s, until_s, side="right"))
    while state["frame"] < frames_due:
        end = min(frames_due, state["frame"] + int(rng.integers(1, 9)))
        gaze_end = int(np.searchsorted(whole.gaze.times_s, whole.times_s[end - 1], side="right"))
        g = slice(state["sample"], gaze_end)
        buffer.add_gaze(whole.gaze.times_s[g], whole.gaze.origins[g], whole.gaze.far_points[g],
                        whole.gaze.confidence[g])
        f = slice(state["frame"], end)
        buffer.add_frames(whole.times_s[f], whole.object_poses[f], whole.joint_poses[f])
        state["frame"], state["sample"] = end, gaze_end


def test_windows_hold_what_the_whole_stream_holds_and_give_its_inputs(session, model):
    buffer = LiveBuffer(session.scene, capacity_s=3.0)
    kind, reach = model.input_kind, model.input_kind.reach_s
    rng = np.random.default_rng(0)
    state = {"frame": 0, "sample": 0}
    times = np.round(np.arange(0.5, float(session.times_s[-1]) - 0.5, 0.1), 9)
    whole_inputs = kind.compute(session, times)
    same_as_live_window = 0
    for i, t in enumerate(times):
        fill(buffer, session, t + 0.4, state=state, rng=rng)  # the first valid sample after t has arrived
        window = buffer.window(float(t), reach)
        expected = reference_window(session, float(t), reach)
        np.testing.assert_array_equal(window.times_s, expected.times_s)
        np.testing.assert_array_equal(window.object_poses, expected.object_poses)
        np.testing.assert_array_equal(window.joint_poses, expected.joint_poses)
        np.testing.assert_array_equal(window.gaze.times_s, expected.gaze.times_s)
        np.testing.assert_array_equal(window.gaze.far_points, expected.gaze.far_points)
        inputs = kind.compute(window, [t])
        np.testing.assert_array_equal(inputs.values[0], whole_inputs.values[i])
        np.testing.assert_array_equal(inputs.valid[0], whole_inputs.valid[i])
        cut = live_window(session, float(t), model)
        if cut.gaze.times_s.size == window.gaze.times_s.size:
            same_as_live_window += 1
            np.testing.assert_array_equal(window.gaze.origins, cut.gaze.origins)
            np.testing.assert_array_equal(window.object_poses, cut.object_poses)
    assert same_as_live_window > 0.8 * times.size  # the extra sample matters only across blinks


def test_a_stream_that_went_on_without_gaze_does_not_hold_the_last_sample(session, model):
    # Steps just before a blink: the whole stream marks their gaze missing (the next valid sample
    # is more than GAZE_MAX_GAP_S away); a window that has not seen the next sample holds the
    # last one, unless it knows that the stream went on without one.
    valid_times = session.gaze.times_s[session.gaze.valid()]
    starts = valid_times[:-1][np.diff(valid_times) > 0.1]
    assert starts.size >= 2
    checked = 0
    for blink in starts:
        frame = int(np.searchsorted(session.times_s, blink, side="right"))
        t = float(session.times_s[frame])  # a frame within 8.3 ms after the last sample before the blink
        whole_valid = session.aligned_gaze.valid[frame]
        buffer = LiveBuffer(session.scene)
        state = {"frame": 0, "sample": 0}
        fill(buffer, session, t + 0.08, state=state, rng=np.random.default_rng(1))
        held = buffer.window(t, 1.0)
        marked = buffer.window(t, 1.0, gaze_went_on=True)
        at = int(np.searchsorted(held.times_s, t))
        assert not whole_valid
        assert held.aligned_gaze.valid[at]  # held, as the newest frames of a stream are
        assert not marked.aligned_gaze.valid[at]
        read = int(np.searchsorted(held.times_s, t - 1.0))  # the frames the inputs read (not the margin)
        np.testing.assert_array_equal(marked.aligned_gaze.valid[read:at], session.aligned_gaze.valid[frame - at + read:frame])
        checked += 1
    assert checked == starts.size


def test_the_rings_never_grow_and_keep_the_newest_seconds(session):
    buffer = LiveBuffer(session.scene, capacity_s=1.0, frame_rate_hz=120.0, gaze_rate_hz=250.0)
    size = buffer.nbytes
    rng = np.random.default_rng(2)
    fill(buffer, session, float(session.times_s[-1]), state={"frame": 0, "sample": 0}, rng=rng)
    assert buffer.nbytes == size
    assert buffer.frames_received == len(session)
    assert buffer.gaze_received == np.searchsorted(session.gaze.times_s, session.times_s[-1], side="right")
    assert buffer.kept_s == pytest.approx(1.0, abs=0.01)
    t = float(session.times_s[-1]) - 0.3
    window = buffer.window(t, 0.3)
    np.testing.assert_array_equal(window.times_s, session.window(*window_span(t, 0.3)).times_s)
    assert buffer.covers(t - 0.5) and not buffer.covers(t - 2.0)
    # A chunk larger than the ring keeps its newest rows.
    big = LiveBuffer(session.scene, capacity_s=0.1, frame_rate_hz=100.0)
    big.add_frames(session.times_s[:50], session.object_poses[:50], session.joint_poses[:50])
    np.testing.assert_array_equal(big.window(float(session.times_s[45]), 0.0).times_s[:1], session.times_s[40:41])
    assert big.oldest_frame_s == session.times_s[40] and big.newest_frame_s == session.times_s[49]


def test_frames_and_gaze_out_of_order_are_refused_and_counted(session):
    buffer = LiveBuffer(session.scene)
    order = np.array([0, 1, 3, 2, 4, 4, 5])
    kept = buffer.add_frames(session.times_s[order], session.object_poses[order], session.joint_poses[order],
                             arrival_s=np.arange(7.0))
    assert kept == 5 and buffer.frames_out_of_order == 2
    np.testing.assert_array_equal(buffer.window(0.02, 0.1).times_s, session.times_s[[0, 1, 3, 4, 5]])
    assert buffer.frame_arrival_from(float(session.times_s[4])) == 4.0  # the frame at index 4 of the input
    g = session.gaze
    assert buffer.add_gaze(g.times_s[[0, 2, 1, 2]], g.origins[[0, 2, 1, 2]], g.far_points[[0, 2, 1, 2]],
                           g.confidence[[0, 2, 1, 2]]) == 3
    assert buffer.gaze_out_of_order == 1  # the same time twice is kept, an older one is not
    assert buffer.add_frames([np.nan], session.object_poses[:1], session.joint_poses[:1]) == 0


def test_newest_valid_gaze_and_arrivals(session):
    buffer = LiveBuffer(session.scene)
    g = session.gaze
    confidence = g.confidence[:4].copy()
    confidence[3] = 0.0  # a blink sample is not valid
    buffer.add_gaze(g.times_s[:4], g.origins[:4], g.far_points[:4], confidence, arrival_s=[1.0, 2.0, 3.0, 4.0])
    assert buffer.newest_gaze_s == g.times_s[3] and buffer.newest_valid_gaze_s == g.times_s[2]
    assert buffer.valid_gaze_arrival_after(float(g.times_s[0])) == 2.0
    assert np.isnan(buffer.valid_gaze_arrival_after(float(g.times_s[2])))
    assert buffer.newest_gaze_arrival_s == 4.0 and np.isnan(buffer.frame_arrival_from(0.0))


@pytest.mark.parametrize("option", ["capacity_s", "frame_rate_hz", "gaze_rate_hz"])
def test_bad_sizes_are_refused(session, option):
    with pytest.raises(HaraInputError, match=f"The live buffer's {option} must be a positive number. Got 0"):
        LiveBuffer(session.scene, **{option: 0})


def test_the_window_reaches_as_far_as_the_recording_module_says():
    start, end = window_span(10.0, 1.0)
    assert start == pytest.approx(10.0 - 1.0 - WINDOW_MARGIN_S) and end == pytest.approx(10.0 + WINDOW_AFTER_S)
