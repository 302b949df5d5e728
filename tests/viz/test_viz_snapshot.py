"""Snapshots: PNGs of the asked size that show something, the label colours, and refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from matplotlib.image import imread
from viz_fixtures import make_predictions

from hara.errors import HaraInputError
from hara.labels import Segments
from hara.viz.snapshot import (
    frame_index_at,
    parse_size_px,
    prediction_runs,
    render_snapshot,
    save_snapshot,
    segment_runs,
)
from hara_testing import make_recording


@pytest.fixture(scope="module")
def recording():
    return make_recording(240)


def _pixels(path):
    image = imread(path)
    return image[..., :3]


def _has_color(image, color, tolerance=0.02, minimum=30):
    close = np.all(np.abs(image - np.asarray(color)) <= tolerance, axis=-1)
    return int(close.sum()) >= minimum


def test_snapshot_is_a_non_uniform_png_of_the_asked_size(tmp_path, recording):
    path = save_snapshot(tmp_path / "a.png", recording, 1.0, size_px=(640, 480))
    image = _pixels(path)
    assert image.shape == (480, 640, 3)
    assert image.std() > 0.05
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 100
    # the title badge wears the colour of the true label at 1.0 s (reaching)
    assert _has_color(image, recording.labels.vocabulary.color("reaching"))
    assert not _has_color(image, recording.labels.vocabulary.color("drinking"))


def test_default_size_is_1200_by_900(tmp_path, recording):
    image = _pixels(save_snapshot(tmp_path / "d.png", recording, 0.5))
    assert image.shape == (900, 1200, 3)


@pytest.mark.parametrize("size", [(333, 251), (1001, 777)])
def test_odd_sizes_are_exact(recording, size):
    figure = render_snapshot(recording, 0.2, size_px=size, window_s=0.5)
    figure.canvas.draw()
    assert figure.canvas.get_width_height() == size


def test_predictions_add_trajectories_in_their_label_colours_and_a_strip(tmp_path, recording):
    vocabulary = recording.labels.vocabulary
    predictions = make_predictions(recording, anticipated=("drinking", "drinking", "null"), predicted="opening")
    path = save_snapshot(tmp_path / "p.png", recording, 1.5, predictions=predictions, window_s=1.0,
                         size_px=(800, 600))
    image = _pixels(path)
    assert image.shape == (600, 800, 3)
    assert _has_color(image, vocabulary.color("drinking"))  # anticipated trajectories
    assert _has_color(image, vocabulary.color("opening"), minimum=200)  # predicted badge and strip row
    assert _has_color(image, vocabulary.color("placing"), minimum=200)  # true label badge and strip


def test_strip_runs(recording):
    runs = segment_runs(recording.labels, 0.5, 1.5)
    np.testing.assert_allclose(runs.starts_s, [0.5, 2 / 3, 4 / 3])
    assert runs.label_ids.tolist() == [0, 1, 2]
    assert segment_runs(recording.labels, 5.0, 6.0).label_ids.size == 0
    times = np.array([0.0, 0.1, 0.2, 0.3, 1.0])
    ids = np.array([1, 1, 2, 2, 2])
    runs = prediction_runs(times, ids, 0.05, 2.0, hold_s=0.2)
    assert runs.label_ids.tolist() == [1, 2, 2]  # a gap longer than the hold splits the run
    np.testing.assert_allclose(runs.starts_s, [0.05, 0.2, 1.0])
    np.testing.assert_allclose(runs.ends_s, [0.2, 0.5, 1.2])


def test_times_outside_the_recording_name_the_valid_range(recording):
    with pytest.raises(HaraInputError, match=r"The time 3 s lies outside s\.h5: its frames span 0\.000 s to 1\.992 s"):
        render_snapshot(recording, 3.0, source="s.h5")
    with pytest.raises(HaraInputError, match="lies outside"):
        frame_index_at(recording, -0.01)
    assert frame_index_at(recording, 1.0 / 120 * 10.4) == 10
    empty = recording.window(10.0, 11.0)
    with pytest.raises(HaraInputError, match="has no frames"):
        frame_index_at(empty, 0.0)


def test_refusals(tmp_path, recording):
    existing = tmp_path / "x.png"
    existing.write_bytes(b"old")
    with pytest.raises(HaraInputError, match="already exists; pass --force"):
        save_snapshot(existing, recording, 1.0)
    assert existing.read_bytes() == b"old"
    save_snapshot(existing, recording, 1.0, force=True, size_px=(300, 200))
    assert _pixels(existing).shape == (200, 300, 3)
    with pytest.raises(HaraInputError, match=r"the name must end in \.png"):
        save_snapshot(tmp_path / "x.jpg", recording, 1.0)
    with pytest.raises(HaraInputError, match="window must be a positive"):
        render_snapshot(recording, 1.0, window_s=0.0)
    with pytest.raises(HaraInputError, match="WIDTHxHEIGHT"):
        parse_size_px("big")
    with pytest.raises(HaraInputError, match="between 200 and 8000"):
        parse_size_px("12x9")
    assert parse_size_px("1200x900") == (1200, 900)
    other = dataclasses.replace(make_predictions(recording), object_names=("a",) * 9)
    with pytest.raises(HaraInputError, match="were made for the objects"):
        render_snapshot(recording, 1.0, predictions=other)


def test_untracked_things_and_no_labels_still_draw(tmp_path, recording):
    poses = recording.object_poses.copy()
    poses[:, :4] = np.nan
    joints = recording.joint_poses.copy()
    joints[:, 8] = np.nan  # left hand lost
    bare = dataclasses.replace(recording, object_poses=poses, joint_poses=joints, labels=None)
    image = _pixels(save_snapshot(tmp_path / "n.png", bare, 1.0, size_px=(400, 300), window_s=0.5))
    assert image.shape == (300, 400, 3) and image.std() > 0.05
    relabeled = bare.with_labels(Segments.single(0.0, 2.0))
    render_snapshot(relabeled, 1.0, trail_s=0.0)
