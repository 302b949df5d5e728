"""What `SessionLogger` logs, checked in the saved .rrd through the rerun CLI and RrdReader."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import rerun as rr
from viz_fixtures import make_predictions, rrd_column, rrd_row_counts

from hara.errors import HaraInputError
from hara.labels import LabelVocabulary, Segments
from hara.recording import GazeStream
from hara.viz.colors import GAZE_COLOR, SKELETON_COLOR, packed_rgba
from hara.viz.heatmaps import hand_heatmaps
from hara.viz.rerun_log import SessionLogger
from hara.viz.rerun_session import (
    choose_view_target,
    default_rrd_path,
    display_available,
    log_session,
    new_stream,
    save_session_rrd,
)
from hara_testing import make_recording


@pytest.fixture(scope="module")
def session():
    recording = make_recording(240)  # 2 s at 120 Hz, three label segments
    poses = recording.object_poses.copy()
    poses[100:150, recording.scene.index("cup")] = np.nan  # the cup is lost for 50 frames
    return dataclasses.replace(recording, object_poses=poses)


@pytest.fixture(scope="module")
def saved(session, tmp_path_factory):
    path = tmp_path_factory.mktemp("rrd") / "session.rrd"
    predictions = make_predictions(session)
    save_session_rrd(path, session, predictions=predictions, heatmaps=True, strict=True)
    return path, predictions, rrd_row_counts(path)


def test_every_object_has_a_transform_per_tracked_frame_and_its_shape(saved, session):
    path, _, counts = saved
    for index, obj in enumerate(session.scene.objects):
        entity = f"/world/objects/{obj.name}"
        tracked = int(np.isfinite(session.object_poses[:, index]).all(axis=1).sum())
        assert counts[(entity, "Transform3D:translation")] == tracked
        assert counts[(entity, "Transform3D:quaternion")] == tracked
        archetype = "Cylinders3D" if obj.shape == "cylinder" else "Boxes3D"
        colors = rrd_column(path, entity, f"{archetype}:colors")
        assert colors[0] == [int(packed_rgba(obj.color))], obj.name
        assert rrd_column(path, entity, f"{archetype}:labels")[0] == [obj.name]
    assert len(rrd_column(path, "/world/objects/table", "Boxes3D:colors")) == 1


def test_box_sizes_and_orientations_are_the_scene_sizes_and_the_poses(saved, session):
    path, _, _ = saved
    half = rrd_column(path, "/world/objects/bowl", "Boxes3D:half_sizes")[0][0]
    np.testing.assert_allclose(half, np.asarray(session.scene.object("bowl").size) / 2, rtol=1e-6)
    quaternions = np.array(rrd_column(path, "/world/objects/bowl", "Transform3D:quaternion"))
    np.testing.assert_allclose(quaternions.reshape(-1, 4), session.object_poses[:, 3, 3:], atol=1e-6)
    radii = rrd_column(path, "/world/objects/scrubber", "Cylinders3D:radii")[0]
    lengths = rrd_column(path, "/world/objects/scrubber", "Cylinders3D:lengths")[0]
    assert radii == pytest.approx([0.015]) and lengths == pytest.approx([0.37])


def test_a_lost_object_disappears_and_comes_back(saved):
    path, _, counts = saved
    # shape at the start, an empty shape when tracking is lost, the shape again when it is back
    assert counts[("/world/objects/cup", "Cylinders3D:lengths")] == 3
    lengths = rrd_column(path, "/world/objects/cup", "Cylinders3D:lengths")
    assert [len(v) for v in lengths] == [1, 0, 1]


def test_skeleton_gaze_and_labels(saved, session):
    path, _, counts = saved
    assert counts[("/world/skeleton", "LineStrips3D:strips")] == len(session)
    strips = rrd_column(path, "/world/skeleton", "LineStrips3D:strips")
    assert {len(frame) for frame in strips} == {12}  # Motive's 12 upper-body bones
    first_bone = np.array(strips[0][0])
    np.testing.assert_allclose(first_bone, session.joint_poses[0, [0, 1], :3], atol=1e-6)  # Hip -> Ab
    # the skeleton wears the true label's colour, logged when the label changes
    vocabulary = session.labels.vocabulary
    assert counts[("/world/skeleton", "LineStrips3D:colors")] == 3
    colors = rrd_column(path, "/world/skeleton", "LineStrips3D:colors")
    assert colors == [[int(packed_rgba(vocabulary.color(label)))] for label in ("null", "reaching", "placing")]
    assert rrd_column(path, "/world/skeleton/joints", "Points3D:colors") == colors
    assert counts[("/world/skeleton/joints", "Points3D:positions")] == len(session)
    assert counts[("/world/gaze", "LineStrips3D:strips")] == len(session.gaze)
    assert rrd_column(path, "/world/gaze", "LineStrips3D:colors", static=True) == [[int(packed_rgba(GAZE_COLOR))]]
    rays = [np.array(r[0]) for r in rrd_column(path, "/world/gaze", "LineStrips3D:strips") if r]
    assert max(np.linalg.norm(r[1] - r[0]) for r in rays) <= 2.0 + 1e-5
    assert rrd_column(path, "/labels/true", "StateChange:state") == [["null"], ["reaching"], ["placing"]]
    configured = rrd_column(path, "/labels/true", "StateConfiguration:colors")[0]
    assert configured == [int(c) for c in packed_rgba(vocabulary.colors)]


def test_predictions_scores_and_anticipation(saved, session):
    path, predictions, counts = saved
    vocabulary = predictions.vocabulary
    recognition, anticipation = predictions.recognition, predictions.anticipation
    for label_id, label in enumerate(vocabulary.names):
        assert counts[(f"/scores/{label}", "Scalars:scalars")] == len(recognition)
        assert rrd_column(path, f"/scores/{label}", "SeriesLines:colors") == [[int(packed_rgba(vocabulary.color(label)))]]
        values = np.concatenate(rrd_column(path, f"/scores/{label}", "Scalars:scalars"))
        np.testing.assert_allclose(values, recognition.scores[:, label_id])
    changes = 1 + int(np.count_nonzero(np.diff(recognition.label_ids)))
    assert counts[("/labels/predicted", "StateChange:state")] == changes
    for rank, label in enumerate(("pouring", "placing")):
        entity = f"/world/anticipation/{rank}"
        assert counts[(entity, "LineStrips3D:strips")] == len(anticipation)
        assert rrd_column(path, entity, "LineStrips3D:colors")[0] == [int(packed_rgba(vocabulary.color(label)))]
        assert rrd_column(path, entity, "LineStrips3D:labels")[0] == [f"{label} {anticipation.scores[0, rank]:.2f}"]
        strip = np.array(rrd_column(path, entity, "LineStrips3D:strips")[0][0])
        np.testing.assert_allclose(strip, anticipation.positions[0, rank], atol=1e-6)
    # the null trajectory does not move: one point repeated, still drawn as a strip
    assert counts[("/world/anticipation/2", "LineStrips3D:strips")] == len(anticipation)


def test_heatmaps_are_cells_on_their_objects_with_colours_over_time(saved, session):
    path, _, counts = saved
    heatmaps = hand_heatmaps(session)
    assert len(heatmaps.times_s) == 20  # 2 s at 10 Hz
    table = "/world/objects/table/heatmap"
    assert counts[(table, "Boxes3D:colors")] == 20
    cells = rrd_column(path, table, "Boxes3D:half_sizes")[0]
    assert len(cells) == 256  # 80 x 80 cm in 5 cm cells
    assert all(len(row) == 256 for row in rrd_column(path, table, "Boxes3D:colors"))
    assert ("/world/objects/openable_lid/heatmap", "Boxes3D:colors") not in counts  # not a plane, not movable


def test_chunks_of_a_live_source_log_what_the_whole_file_logs(session, tmp_path):
    whole, chunked = tmp_path / "whole.rrd", tmp_path / "chunked.rrd"
    predictions = make_predictions(session)
    save_session_rrd(whole, session, predictions=predictions, strict=True)
    stream = new_stream("chunked")
    stream.save(chunked)
    logger = SessionLogger(stream, session.scene, vocabulary=session.labels.vocabulary, strict=True)
    edges = [0.0, 0.4, 0.41, 1.3, 2.0 + 1e-9]
    for start, end in zip(edges[:-1], edges[1:], strict=True):
        logger.log_recording(session.window(start, end))
        logger.log_predictions(predictions.window(start, end))
    stream.flush()
    stream.disconnect()
    expected, got = rrd_row_counts(whole), rrd_row_counts(chunked)
    data = {k: v for k, v in expected.items() if not k[0].startswith("/__properties")}
    assert {k: got.get(k) for k in data} == data


def test_memory_recording_and_an_empty_live_window(session):
    stream = new_stream("memory")
    memory = stream.memory_recording()
    logger = log_session(stream, session, strict=True)
    logger.log_recording(session.window(5.0, 6.0))  # nothing there yet: logs nothing, raises nothing
    assert len(memory.drain_as_bytes()) > 10_000


def test_a_live_source_without_labels_draws_a_neutral_skeleton(session, tmp_path):
    path = tmp_path / "live.rrd"
    stream = new_stream("live")
    stream.save(path)
    logger = SessionLogger(stream, session.scene, strict=True)
    logger.log_frames(dataclasses.replace(session, labels=None))
    stream.flush()
    stream.disconnect()
    colors = rrd_column(path, "/world/skeleton", "LineStrips3D:colors")
    assert colors == [[int(packed_rgba(SKELETON_COLOR))]]
    assert ("/labels/true", "StateChange:state") not in rrd_row_counts(path)


def test_blinks_log_an_empty_gaze_ray(session, tmp_path):
    gaze = session.gaze
    confidence = gaze.confidence.copy()
    confidence[:10] = 0.0
    recording = dataclasses.replace(session, gaze=GazeStream(gaze.times_s, gaze.origins, gaze.far_points, confidence))
    path = save_session_rrd(tmp_path / "blink.rrd", recording, strict=True)
    rays = rrd_column(path, "/world/gaze", "LineStrips3D:strips")
    assert [len(r) for r in rays[:12]] == [0] * 10 + [1, 1]


def test_logger_refuses_other_labels_and_other_scenes(session):
    stream = new_stream("refuse")
    stream.memory_recording()
    logger = SessionLogger(stream, session.scene, strict=True)
    other = LabelVocabulary(("idle", "work"), "idle")
    with pytest.raises(HaraInputError, match=r"use the labels \['idle', 'work'\]"):
        logger.log_labels(Segments.from_labels([0.0, 1.0], ["work"], other))
    fewer = session.scene.replace_objects(session.scene.objects[:3])
    small = dataclasses.replace(session, scene=fewer, object_poses=session.object_poses[:, :3])
    with pytest.raises(HaraInputError, match="this logger draws"):
        logger.log_frames(small)
    predictions = dataclasses.replace(make_predictions(session), object_names=("a",) * 9)
    with pytest.raises(HaraInputError, match="were made for the objects"):
        logger.log_predictions(predictions)


def test_view_target_opens_a_viewer_only_with_a_display(tmp_path):
    session = tmp_path / "s.h5"
    assert display_available({"DISPLAY": ":0"}) and display_available({"WAYLAND_DISPLAY": "wayland-0"})
    assert not display_available({})
    assert choose_view_target(session, None, environ={"DISPLAY": ":0"}).save_path is None
    target = choose_view_target(session, None, environ={})
    assert target.save_path == default_rrd_path(session) == tmp_path / "s.rrd"
    assert "no display" in target.reason
    assert choose_view_target(session, tmp_path / "o.rrd", environ={"DISPLAY": ":0"}).save_path == tmp_path / "o.rrd"
    (tmp_path / "s.rrd").write_bytes(b"")
    with pytest.raises(HaraInputError, match="already exists; pass --force"):
        choose_view_target(session, None, environ={})
    assert choose_view_target(session, None, environ={}, force=True).save_path == tmp_path / "s.rrd"
    with pytest.raises(HaraInputError, match=r"must end in \.rrd"):
        choose_view_target(session, tmp_path / "o.png", environ={})
    with pytest.raises(HaraInputError, match="does not exist"):
        choose_view_target(session, tmp_path / "missing" / "o.rrd", environ={})


def test_save_refuses_to_overwrite(session, tmp_path):
    path = tmp_path / "once.rrd"
    path.write_bytes(b"keep")
    with pytest.raises(HaraInputError, match="already exists"):
        save_session_rrd(path, session)
    assert path.read_bytes() == b"keep"


def test_a_30_minute_session_logs_in_seconds():
    import time

    recording = make_recording(120 * 60 * 5)  # 5 minutes; a 30-minute session takes 6 times as long
    stream = new_stream("speed")
    stream.memory_recording()
    start = time.perf_counter()
    log_session(stream, recording, strict=True)
    stream.flush()
    assert time.perf_counter() - start < 10.0
    assert isinstance(stream, rr.RecordingStream)


def test_subsampling_keeps_one_frame_per_interval_and_every_gaze_sample(session):
    from hara.viz.rerun_session import subsample_frames

    fewer = subsample_frames(session, 30.0)
    assert len(fewer) == 60 and len(fewer.gaze) == len(session.gaze)
    np.testing.assert_allclose(np.diff(fewer.times_s), 1 / 30, atol=1e-9)
    assert subsample_frames(session, 500.0) is session
    with pytest.raises(HaraInputError, match="must be positive"):
        subsample_frames(session, 0.0)
