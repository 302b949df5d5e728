"""The live loop: a replay gives what recognize and the anticipator give offline; it never lags; it reports sources."""

from __future__ import annotations

import copy
import dataclasses
import threading
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from live_testing import live_session, quick_model

from hara.anticipation import Anticipator, seed_for_time
from hara.data.inputs import SEQUENCE, InputKind, ModelInputs
from hara.errors import HaraInputError
from hara.features import SequenceInputs, uniform_sample_times
from hara.labels import LabelVocabulary
from hara.live import LiveLoop, check_model_fits, replay
from hara.live.messages import AnticipationMessage, RecognitionMessage, StatusMessage
from hara.live.worker import NewestOnlyWorker
from hara.models import ModelState, Recognizer, create, register
from hara.recognition import recognize, smoother_for_model
from hara.recording import GazeStream, Recording
from hara.scene import Scene


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("live_loop")


@pytest.fixture(scope="module")
def session(folder: Path) -> Recording:
    return live_session(folder, duration_s=30.0, seed=1)[0]


@pytest.fixture(scope="module")
def model(folder: Path) -> Recognizer:
    return quick_model(folder)[0]


class FakeClock:
    """A clock the test moves; ``tick_s`` is added at every reading (time passing as the loop works)."""

    def __init__(self, start_s: float = 100.0, tick_s: float = 0.0) -> None:
        self.now, self.tick_s = start_s, tick_s

    def __call__(self) -> float:
        self.now += self.tick_s
        return self.now


def online(model: Recognizer) -> Any:
    return smoother_for_model(model).online(score_kind=model.score_kind)


def of_topic(messages: list[Any], kind: type) -> list[Any]:
    return [m for m in messages if isinstance(m, kind)]


def test_a_replay_as_fast_as_possible_gives_what_recognize_and_the_anticipator_give(session, model):
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, smoother=online(model), anticipator=Anticipator(model),
                    anticipation_rate_hz=1.0, publish=messages.append, catch_up=True)
    final = replay(loop, session, speed=0)
    times = uniform_sample_times(session, 10.0)
    batch = recognize(model, session, times, smoother=online(model))
    recognized = of_topic(messages, RecognitionMessage)
    np.testing.assert_array_equal([m.session_time_s for m in recognized], times)
    np.testing.assert_allclose([m.scores for m in recognized], batch.scores, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose([m.posteriors for m in recognized], batch.posteriors, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal([m.label_id for m in recognized], batch.label_ids)
    np.testing.assert_allclose([m.confidence for m in recognized], batch.confidence, rtol=1e-9)
    assert [m.step for m in recognized] == list(range(times.size)) and not any(m.skipped for m in recognized)
    frames = np.searchsorted(session.times_s, times + 1e-6, side="right") - 1
    assert [m.inputs.gaze for m in recognized] == list(session.aligned_gaze.valid[frames])
    assert all(m.inputs.mocap for m in recognized)
    # Anticipation: the same futures as the anticipator on the whole session, with the evaluation's seeds.
    anticipator = Anticipator(model)
    anticipated = of_topic(messages, AnticipationMessage)
    assert [m.session_time_s for m in anticipated] == pytest.approx(uniform_sample_times(session, 1.0))
    for message in anticipated:
        offline = anticipator.anticipate(session, message.session_time_s, seed=seed_for_time(message.session_time_s))
        assert [f.label for f in message.futures] == list(offline.labels)
        np.testing.assert_allclose([f.score for f in message.futures], [a.score for a in offline.ranked], rtol=1e-9)
        for future, best in zip(message.futures, offline.ranked, strict=True):
            np.testing.assert_allclose(future.times_s, message.session_time_s + best.times_s)
            if best.hand_poses is not None:
                np.testing.assert_allclose(future.hand_positions, best.hand_poses[:, :3])
    assert isinstance(messages[-1], StatusMessage) and final is messages[-1]
    assert final.recognition.published == times.size and final.recognition.skipped == 0
    summary = loop.summary()
    assert summary["frames"] == len(session) and summary["gaze_samples"] == len(session.gaze)
    # Where the time goes, stage by stage (the status and --stats).
    assert list(final.recognition.stages_ms) == ["window", "recognize", "publish"]
    assert list(final.anticipation.stages_ms) == ["window", "sample", "rollout", "features", "score", "prior",
                                                  "publish"]
    assert final.anticipation.stages_ms["prior"]["max"] == 0.0  # no prior
    for stage in ("sample", "rollout", "features", "score"):
        assert 0 < summary["anticipation"]["stages_ms"][stage]["p50"] < final.anticipation.latency_ms["max"]
    assert set(final.payload()["anticipation"]["stages_ms"]["features"]) == {"p50", "p90", "p99", "max"}


def test_a_burst_is_worked_off_with_the_newest_step_and_the_others_counted(session, model):
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, smoother=online(model), publish=messages.append)
    loop.add_gaze(session.gaze.times_s, session.gaze.origins, session.gaze.far_points, session.gaze.confidence)
    first = slice(0, 121)  # one second of frames at once (a stall, then a burst)
    loop.add_frames(session.times_s[first], session.object_poses[first], session.joint_poses[first])
    assert loop.step() == 1
    (message,) = messages
    assert message.step == 10 and message.skipped == 10 and loop.recognition.skipped == 10
    assert message.session_time_s == pytest.approx(1.0)
    rest = slice(121, 133)  # the next 0.1 s: one step, none skipped
    loop.add_frames(session.times_s[rest], session.object_poses[rest], session.joint_poses[rest])
    loop.step()
    assert [m.step for m in messages] == [10, 11] and messages[-1].skipped == 0
    assert loop.step() == 0  # nothing new, nothing computed


def test_a_step_waits_for_the_gaze_after_it_and_latency_runs_from_that_arrival(session, model):
    clock = FakeClock()
    messages: list[Any] = []

    def publish(message: Any) -> bool:
        clock.now += 0.002  # sending takes 2 ms
        messages.append(message)
        return True

    loop = LiveLoop(model, session.scene, publish=publish, clock=clock, gaze_wait_s=0.1, catch_up=True)
    frames = int(np.searchsorted(session.times_s, 0.2 + 1e-9, side="right"))  # up to the frame at 0.2 s
    gaze = session.gaze
    before = int(np.flatnonzero(gaze.valid() & (gaze.times_s > 0.2 + 1e-6))[0])  # the valid sample after 0.2 s
    loop.add_gaze(gaze.times_s[:before], gaze.origins[:before], gaze.far_points[:before], gaze.confidence[:before],
                  arrival_s=100.0)
    loop.add_frames(session.times_s[:frames], session.object_poses[:frames], session.joint_poses[:frames],
                    arrival_s=100.001)
    loop.step()
    assert [m.step for m in messages] == [0, 1]  # step 2 (0.2 s) waits for the gaze sample after it
    assert loop.ready_until_s() < 0.2
    clock.now = 100.010
    loop.add_gaze(gaze.times_s[before:before + 1], gaze.origins[before:before + 1],
                  gaze.far_points[before:before + 1], gaze.confidence[before:before + 1], arrival_s=100.006)
    loop.step()
    assert [m.step for m in messages] == [0, 1, 2]
    assert loop.recognition.latency.values()[-1] == pytest.approx((100.012 - 100.006) * 1000)  # ms
    assert loop.recognition.delay.values()[-1] == pytest.approx((100.012 - 100.001) * 1000)
    assert messages[-1].latency_ms == pytest.approx(4.0)  # made before the 2 ms of sending
    # Without gaze the wait ends after gaze_wait_s of motion capture.
    no_gaze = LiveLoop(model, session.scene, gaze_wait_s=0.1, gaze_timeout_s=5.0)
    no_gaze.add_frames(session.times_s[:frames], session.object_poses[:frames], session.joint_poses[:frames])
    assert no_gaze.ready_until_s() == pytest.approx(session.times_s[frames - 1] - 0.1)
    assert LiveLoop(model, session.scene, expects_gaze=False).ready_until_s() == -np.inf


def test_a_source_that_stops_is_reported_and_its_return_too(session, model):
    clock = FakeClock()
    loop = LiveLoop(model, session.scene, clock=clock, silence_s=1.0, expects_gaze=False)
    loop.add_frames(session.times_s[:120], session.object_poses[:120], session.joint_poses[:120])
    clock.now += 0.5
    status = loop.status(mocap_counters={"received": 120, "dropped": 0})
    assert status.mocap.alive and status.mocap.rate_hz == pytest.approx(240.0) and status.gaze is None
    assert status.mocap.counters == {"received": 120, "dropped": 0}
    clock.now += 1.0
    silent = loop.status()
    assert not silent.mocap.alive and silent.mocap.silent_s == pytest.approx(1.5)
    assert silent.mocap.rate_hz == 0.0 and any("mocap silent" in e for e in silent.events)
    loop.add_frames(session.times_s[120:240], session.object_poses[120:240], session.joint_poses[120:240])
    back = loop.status()
    assert back.mocap.alive and back.events == ("mocap back",)
    assert not loop.status(mocap_alive=False).mocap.alive  # the source's own word counts too
    payload = back.payload()
    assert payload["schema"] == 1 and payload["sources"]["mocap"]["alive"] is True


def test_an_anticipation_step_after_a_gap_in_motion_capture_with_no_frame_yet_is_skipped(session, model):
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, anticipator=Anticipator(model), anticipation_rate_hz=10.0,
                    publish=messages.append, expects_gaze=False)
    before = session.times_s < 2.0
    loop.add_frames(session.times_s[before], session.object_poses[before], session.joint_poses[before])
    loop.step()
    # Motive away from 2 s to 5.04 s: the newest due step (5.0 s) has no frame at or before it.
    after = (session.times_s >= 5.04) & (session.times_s < 5.06)
    loop.add_frames(session.times_s[after], session.object_poses[after], session.joint_poses[after])
    loop.step()
    assert loop.anticipation.without_frame == 1 and loop.summary()["anticipation"]["without_frame"] == 1
    recognized = of_topic(messages, RecognitionMessage)[-1]
    assert recognized.session_time_s == pytest.approx(5.0) and not recognized.inputs.mocap  # said, not hidden
    assert of_topic(messages, AnticipationMessage)[-1].session_time_s < 2.0


def without_gaze_between(session: Recording, start_s: float, end_s: float) -> Recording:
    keep = (session.gaze.times_s < start_s) | (session.gaze.times_s >= end_s)
    g = session.gaze
    return dataclasses.replace(session, gaze=GazeStream(g.times_s[keep], g.origins[keep], g.far_points[keep],
                                                        g.confidence[keep]))


def test_the_fallback_model_stands_in_while_gaze_is_missing(session, model, folder):
    from hara.data import build_split

    fallback = create("hgb", max_iter=4, max_leaf_nodes=4).fit(build_split(folder / "data").train)
    fallback.name = "fallback"  # only to tell the two apart in the messages
    gappy = without_gaze_between(session, 10.0, 20.0)
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, smoother=online(model), fallback=fallback, fallback_smoother=online(fallback),
                    gaze_timeout_s=1.0, publish=messages.append, catch_up=True)
    replay(loop, gappy, speed=0)
    by_time = {round(m.session_time_s, 3): m for m in of_topic(messages, RecognitionMessage)}
    assert by_time[9.5].model == "hgb" and by_time[12.0].model == "fallback" and by_time[22.0].model == "hgb"
    assert not by_time[12.0].inputs.gaze and by_time[22.0].inputs.gaze
    switched = [t for t in sorted(by_time) if by_time[t].model == "fallback"]
    assert switched[0] == pytest.approx(11.0, abs=0.15) and switched[-1] == pytest.approx(20.0, abs=0.15)
    assert loop.fallback_switches == 2
    events = [e for m in of_topic(messages, StatusMessage) for e in m.events]
    assert any("gaze missing" in e for e in events) and any("gaze back" in e for e in events)


def test_anticipation_on_its_own_thread_publishes_the_newest_and_counts_the_rest(session, model):
    messages: list[Any] = []
    loop = LiveLoop(model, session.scene, anticipator=Anticipator(model), anticipation_rate_hz=10.0,
                    publish=messages.append, anticipate_in_thread=True)
    try:
        replay(loop, session.window(0.0, 10.0), speed=0)  # far faster than anticipation keeps up with
    finally:
        loop.close()
    anticipated = of_topic(messages, AnticipationMessage)
    steps = [m.step for m in anticipated]
    assert steps == sorted(steps) and len(steps) >= 3
    assert loop.anticipation.published == len(steps)
    assert loop.anticipation.published + loop.anticipation.skipped == 100  # every step of 10 s: done or skipped
    assert sum(m.skipped for m in anticipated[1:]) == steps[-1] - steps[0] - len(steps) + 1
    offline = Anticipator(model)
    for message in anticipated[:3]:
        expected = offline.anticipate(session, message.session_time_s, seed=seed_for_time(message.session_time_s))
        assert [f.label for f in message.futures] == list(expected.labels)


def test_the_worker_keeps_only_the_newest_waiting_job_and_raises_what_failed():
    release = threading.Event()

    def work(job: int) -> int:
        release.wait(5.0)
        if job < 0:
            raise ValueError("a failing job")
        return job * 10

    worker: NewestOnlyWorker[int, int] = NewestOnlyWorker(work)
    try:
        assert worker.submit(1) is None
        time.sleep(0.05)  # job 1 runs (waiting for the release)
        assert worker.submit(2) is None and worker.submit(3) == 2 and worker.dropped == 1
        release.set()
        assert worker.wait_idle(5.0) and worker.results() == [10, 30]
        worker.submit(-1)
        assert worker.wait_idle(5.0)
        with pytest.raises(ValueError, match="a failing job"):
            worker.results()
        assert worker.results() == []
    finally:
        worker.close()


@register("test_live_sequence_mean")
class SequenceMean(Recognizer):
    """Decision values from the mean object position of a sequence: a model that reads the scene's objects."""

    input_kind: ClassVar[InputKind] = SEQUENCE
    score_kind = "decision"

    def _fit(self, inputs: ModelInputs, label_ids: Any, *, validation: Any, progress: Any) -> None:
        self.weights_ = np.ones((1, self.classes_.size))

    def _scores(self, inputs: ModelInputs) -> Any:
        assert isinstance(inputs, SequenceInputs)
        return np.nan_to_num(inputs.objects.mean(axis=(1, 2, 3)))[:, None] * self.weights_

    def _get_state(self) -> ModelState:
        return ModelState(arrays={"weights": self.weights_})

    def _set_state(self, state: ModelState, *, source: str) -> None:
        self.weights_ = state.arrays["weights"]


def test_models_that_do_not_fit_are_refused(session, model, folder):
    from hara.data import build_split

    sequence = create("test_live_sequence_mean").fit(build_split(folder / "data").train)
    check_model_fits(sequence, session.scene)
    fewer = Scene(objects=session.scene.objects[:-1], skeleton=session.scene.skeleton, name="fewer")
    with pytest.raises(HaraInputError, match="was trained on a scene with the objects"):
        check_model_fits(sequence, fewer)
    other = copy.copy(model)
    other.vocabulary_ = LabelVocabulary(names=("null", "walking"), background="null")
    with pytest.raises(HaraInputError, match="The fallback model 'hgb' knows the labels"):
        LiveLoop(model, session.scene, fallback=other)


@pytest.mark.parametrize(("option", "value", "message"), [
    ("rate_hz", 0.0, "The live loop's rate_hz must be a positive number. Got 0.0"),
    ("anticipation_rate_hz", -1.0, "The live loop's anticipation_rate_hz must be a positive number"),
    ("gaze_timeout_s", float("nan"), "The live loop's gaze_timeout_s must be a positive number"),
    ("silence_s", 0.0, "The live loop's silence_s must be a positive number"),
    ("gaze_wait_s", -0.1, "The live loop's gaze_wait_s must be 0 or more seconds. Got -0.1"),
])
def test_bad_loop_settings_are_refused(session, model, option, value, message):
    with pytest.raises(HaraInputError, match=message):
        LiveLoop(model, session.scene, **{option: value})


def test_an_unfitted_model_is_refused(session):
    with pytest.raises(HaraInputError, match="is not fitted yet"):
        LiveLoop(create("hgb"), session.scene)


def test_warming_up_compiles_the_kernels_and_leaves_the_loop_as_it_was(session, model):
    messages: list[Any] = []
    smoother = online(model)
    loop = LiveLoop(model, session.scene, smoother=smoother, anticipator=Anticipator(model), publish=messages.append)
    assert loop.warm_up() > 0
    assert not messages and smoother.posterior is None
    assert loop.recognition.published == 0 and loop.anticipation.published == 0 and loop.buffer.frames_received == 0
    replay(loop, session.window(0.0, 3.0), speed=0)  # and it runs as a fresh loop does
    assert loop.recognition.published > 0
