"""Object frames (issue 18, item 6): a scene's frame offsets, applied on import and live, and `hara scene fit`."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hara.capture.natnet.scene_frames import FrameMaker, SceneMapping, body_poses
from hara.errors import HaraInputError
from hara.geometry import (
    axis_angle_quaternions,
    compose_poses,
    invert_poses,
    tilt_angles,
    yaw_quaternions,
)
from hara.importers.bodies import PoseTracks, SourceBody, map_bodies
from hara.recording import Recording
from hara.recording_file import write_recording
from hara.scene import MOTIVE_UPPER_BODY_JOINTS, Lid, Scene, SceneObject, Skeleton, load_scene, scene_from_yaml
from hara.scene_fit import fit_frame_offsets, fitted_scene
from hara_testing import run_cli

RATE_HZ = 60.0
TABLE_TOP_M = 0.75
BOTTLE_SIZE_M = (0.07, 0.07, 0.25)
#: The bottle's tracked frame in its box frame: turned -90 deg about x (local y up ... see below),
#: its pivot 8 cm above the box centre and 1 cm aside.
TRACKED_IN_BOX = np.concatenate([[0.01, 0.0, 0.08], axis_angle_quaternions(np.array([1.0, 0, 0]), np.radians(-90.0))])


def _scene() -> Scene:
    table = SceneObject(1, "table", "table", "cube", (0.8, 0.8, 0.02), (0.5, 0.4, 0.3, 1.0), ("plane", "scrubbable"))
    bottle = SceneObject(2, "bottle", "bottle", "cylinder", BOTTLE_SIZE_M, (0.2, 0.5, 0.8, 1.0), ("movable",))
    return Scene(objects=(table, bottle), skeleton=Skeleton(joints=MOTIVE_UPPER_BODY_JOINTS), name="lab")


def _true_box_poses(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Times and box-frame poses (T, 2, 7): 2 s resting upright, 1 s lifted and tilted, 1 s resting again."""
    times = np.arange(int(4 * RATE_HZ)) / RATE_HZ
    table = np.array([0.0, 0.0, TABLE_TOP_M - 0.01, 0.0, 0.0, 0.0, 1.0])
    rest = np.concatenate([[0.1, -0.05, TABLE_TOP_M + 0.125], yaw_quaternions(np.radians(30.0))])
    bottle = np.tile(rest, (times.size, 1))
    moving = (times >= 2.0) & (times < 3.0)
    phase = np.sin(np.pi * (times[moving] - 2.0))
    bottle[moving, 2] += 0.2 * phase
    bottle[moving, 0] += 0.1 * phase
    bottle[moving, 3:] = compose_poses(
        np.concatenate([np.zeros((phase.size, 3)), np.tile(rest[3:], (phase.size, 1))], axis=1),
        np.concatenate([np.zeros((phase.size, 3)), axis_angle_quaternions(np.array([0.0, 1, 0]), phase)], axis=1),
    )[:, 3:]
    bottle[:, :3] += rng.normal(scale=3e-4, size=(times.size, 3))
    return times, np.stack([np.tile(table, (times.size, 1)), bottle], axis=1)


def _tracks(rng: np.random.Generator, *, table_in_box: np.ndarray | None = None) -> tuple[PoseTracks, np.ndarray]:
    times, box = _true_box_poses(rng)
    tracked = box.copy()
    if table_in_box is not None:
        tracked[:, 0] = compose_poses(box[:, 0], np.broadcast_to(table_in_box, box[:, 0].shape))
    tracked[:, 1] = compose_poses(box[:, 1], np.broadcast_to(TRACKED_IN_BOX, box[:, 1].shape))
    bodies = (SourceBody("table", "1", "rigid body"), SourceBody("bottle", "2", "rigid body"))
    return PoseTracks(times, bodies, tracked), box


def _recording(tracks: PoseTracks, scene: Scene) -> Recording:
    mapped = map_bodies(tracks, scene)
    return Recording(scene=scene, times_s=tracks.times_s, object_poses=mapped.object_poses,
                     joint_poses=mapped.joint_poses, source="import")


def _same_rotation(q_a: np.ndarray, q_b: np.ndarray) -> float:
    return float(abs(np.dot(q_a, q_b)))


def test_fit_proposes_the_inverse_of_the_tracked_frame_and_reimport_is_upright() -> None:
    tracks, box = _tracks(np.random.default_rng(0))
    proposals = fit_frame_offsets(_recording(tracks, _scene()))
    table, bottle = proposals
    assert not table.changed
    assert table.describe().startswith("table: local +z is up (unchanged")
    assert table.centre_shift_m is None  # a table rests on no plane object
    assert bottle.up_axis == "-y" and bottle.up_fraction == 1.0
    assert bottle.plane == "table"
    expected = invert_poses(TRACKED_IN_BOX)
    fitted = fitted_scene(_scene(), proposals).objects[1].frame_offset
    assert _same_rotation(np.asarray(fitted[3:]), expected[3:]) == pytest.approx(1.0, abs=1e-9)
    # the pivot's 8 cm along the up axis is found; a sideways 1 cm cannot be seen from resting
    assert np.asarray(fitted[:3]) @ np.array([0.0, 0.0, 1.0]) == pytest.approx(expected[2], abs=1e-3)
    assert bottle.centre_shift_m == pytest.approx(0.08, abs=1e-3)
    assert re.fullmatch(
        r"bottle: local -y is up \(rotate 90 deg about x; 100 % of 1\d\d still frames\); "
        r"centre 8\.0 cm below the pivot \(resting on table\)\.", bottle.describe()
    ), bottle.describe()

    reimported = map_bodies(tracks, fitted_scene(_scene(), proposals)).object_poses
    tilt_before = tilt_angles(tracks.poses[:120, 1, 3:])
    tilt_after = tilt_angles(reimported[:120, 1, 3:])
    assert np.degrees(tilt_before) == pytest.approx(90.0, abs=0.1)
    assert np.degrees(tilt_after).max() < 0.1
    lowest = reimported[:120, 1, 2] - 0.5 * BOTTLE_SIZE_M[2]
    assert np.median(lowest) == pytest.approx(TABLE_TOP_M, abs=1e-3)
    horizontal = np.linalg.norm(reimported[:120, 1, :2] - box[:120, 1, :2], axis=1)
    assert np.median(horizontal) == pytest.approx(0.01, abs=1e-3)  # the unseen sideways centimetre


def test_a_plane_in_a_turned_frame_is_turned_before_objects_rest_on_it() -> None:
    table_in_box = np.concatenate([[0.0, 0.0, 0.0], axis_angle_quaternions(np.array([1.0, 0, 0]), np.radians(-90.0))])
    tracks, _ = _tracks(np.random.default_rng(7), table_in_box=table_in_box)
    table, bottle = fit_frame_offsets(_recording(tracks, _scene()))
    assert table.up_axis == "-y" and table.centre_shift_m is None
    assert bottle.up_axis == "-y" and bottle.plane == "table"
    assert bottle.centre_shift_m == pytest.approx(0.08, abs=1e-3)


def test_an_object_lying_on_its_side_as_its_box_says_and_a_lid_are_left_unchanged() -> None:
    tracks, _ = _tracks(np.random.default_rng(8))
    poses = tracks.poses.copy()
    on_side = axis_angle_quaternions(np.array([1.0, 0, 0]), np.radians(90.0))  # local z horizontal, local y up
    poses[:, 1] = np.concatenate([[0.1, -0.05, TABLE_TOP_M + 0.035], on_side])  # resting on its 7 cm side
    scene = _scene()
    lid = SceneObject(3, "cap", "cap", "cylinder", (0.03, 0.03, 0.01), (0.9, 0.1, 0.1, 1.0), ("openable",),
                      lid=Lid("bottle"))
    scene = scene.replace_objects((*scene.objects, lid))
    bodies = (*tracks.bodies, SourceBody("cap", "3", "rigid body"))
    cap = np.tile(np.concatenate([[0.3, 0.0, TABLE_TOP_M + 0.2], on_side]), (poses.shape[0], 1, 1))
    table, bottle, cap_proposal = fit_frame_offsets(
        _recording(PoseTracks(tracks.times_s, bodies, np.concatenate([poses, cap], axis=1)), scene))
    assert not bottle.changed and bottle.kept and bottle.up_axis == "+y"
    assert bottle.describe() == (
        "bottle: local +y is up, but its box as given rests on table (within 1 cm): lying on its side, unchanged.")
    assert not cap_proposal.changed
    assert cap_proposal.describe() == (
        "cap: a lid (resting closed or hinged open says nothing of its frame): not fitted, unchanged.")


@pytest.mark.parametrize(("lift_m", "changed"), [(0.006, False), (-0.004, False), (0.03, True)])
def test_an_upright_object_within_a_centimetre_of_its_plane_is_left_unchanged(lift_m: float, changed: bool) -> None:
    _, box = _true_box_poses(np.random.default_rng(3))
    box[:, 1, 2] += lift_m  # the box frames are right; tracking puts the bottle this far above the table
    bodies = (SourceBody("table", "1", "rigid body"), SourceBody("bottle", "2", "rigid body"))
    tracks = PoseTracks(np.arange(box.shape[0]) / RATE_HZ, bodies, box)
    _, bottle = fit_frame_offsets(_recording(tracks, _scene()))
    assert bottle.up_axis == "+z" and bottle.changed == changed
    assert bottle.centre_shift_m == pytest.approx(lift_m, abs=1e-3)
    if not changed:
        assert bottle.describe() == (f"bottle: local +z is up and its box as given rests on table "
                                     f"({100 * lift_m:+.1f} cm, within 1 cm): unchanged.")


def test_the_plane_an_object_rests_on_is_the_one_under_it_in_most_frames() -> None:
    _, box = _true_box_poses(np.random.default_rng(4))
    shelf = np.tile([2.0, 2.0, TABLE_TOP_M + 0.04, 0.0, 0.0, 0.0, 1.0], (box.shape[0], 1))
    shelf[10:16, :2] = box[10:16, 1, :2]  # a tray passes under the bottle's centre for 6 still frames
    scene = _scene()
    tray = SceneObject(3, "tray", "tray", "cube", (0.3, 0.3, 0.02), (0.5, 0.5, 0.5, 1.0), ("plane",))
    scene = scene.replace_objects((*scene.objects, tray))
    bodies = (SourceBody("table", "1", "rigid body"), SourceBody("bottle", "2", "rigid body"),
              SourceBody("tray", "3", "rigid body"))
    poses = np.concatenate([box, shelf[:, None]], axis=1)
    _, bottle, _ = fit_frame_offsets(_recording(PoseTracks(np.arange(box.shape[0]) / RATE_HZ, bodies, poses), scene))
    assert bottle.plane == "table" and not bottle.changed
    assert bottle.centre_shift_m == pytest.approx(0.0, abs=1e-3)


def test_an_object_never_still_is_left_unchanged_and_says_so() -> None:
    tracks, _ = _tracks(np.random.default_rng(1))
    poses = tracks.poses.copy()
    poses[:, 1, 0] += 0.2 * tracks.times_s  # the bottle slides at 20 cm/s throughout
    proposals = fit_frame_offsets(_recording(PoseTracks(tracks.times_s, tracks.bodies, poses), _scene()))
    assert not proposals[1].changed and proposals[1].still_frames == 0
    assert proposals[1].describe() == "bottle: unchanged; tracked and still (< 3 cm/s) in 0 frames, fewer than 5."


def test_natnet_sends_tracked_frames_and_reads_back_box_frames() -> None:
    tracks, box = _tracks(np.random.default_rng(2))
    scene = fitted_scene(_scene(), fit_frame_offsets(_recording(tracks, _scene())))
    joints = np.full((len(scene.skeleton.joints), 7), np.nan)
    frame = FrameMaker(scene).frame(1, 0.0, box[0], joints)
    sent = body_poses(frame.rigid_bodies, [2])[0]
    # what Motive would send is the tracked frame, up to the sideways centimetre the fit cannot see
    assert abs(sent[3:] @ tracks.poses[0, 1, 3:]) == pytest.approx(1.0, abs=1e-5)
    objects, _ = SceneMapping.from_definitions(scene, None).poses(frame)
    np.testing.assert_allclose(objects, box[0], atol=1e-5)


def test_offset_yaml_round_trip() -> None:
    scene = fitted_scene(_scene(), fit_frame_offsets(_recording(_tracks(np.random.default_rng(3))[0], _scene())))
    text = scene.to_yaml()
    assert text.count("offset:") == 1  # an identity offset is not written
    assert "-0.0," not in text
    again = scene_from_yaml(text)
    np.testing.assert_allclose(again.frame_offsets, scene.frame_offsets, atol=2e-6)
    assert not again.objects[0].has_frame_offset


_BASE = """name: lab
objects:
  1:
    name: bottle
    size: [0.07, 0.07, 0.25]
    properties: [movable]
"""


def test_offset_quaternion_is_normalized() -> None:
    scene = scene_from_yaml(_BASE + "    offset: {position: [0, 0, -0.03], orientation: [0.7072, 0, 0, 0.7072]}\n")
    np.testing.assert_allclose(scene.objects[0].frame_offset, [0, 0, -0.03, np.sqrt(0.5), 0, 0, np.sqrt(0.5)])


@pytest.mark.parametrize(
    ("offset", "message"),
    [
        ("[0, 0, 0]", r"scene.yaml, line 7: the 'offset' of object 'bottle' must be a mapping"),
        ("{position: [0, 0]}", r"line 7: the offset 'position' of object 'bottle' must be 3 finite numbers"),
        ("{position: [0, 0, .nan]}", r"line 7: the offset 'position' of object 'bottle' must be 3 finite"),
        ("{orientation: [0, 0, 0, 2]}", r"line 7: the offset 'orientation' of object 'bottle' must be a unit"),
        ("{orientation: [0, 0, 0]}", r"line 7: the offset 'orientation' of object 'bottle' must be a unit"),
        ("{orientation: [1e200, 0, 0, 1e200]}", r"line 7: the offset 'orientation' of object 'bottle' must be a unit"),
        ("{turn: [0, 0, 0, 1]}", r"line 7: unknown key 'turn' in the offset of object 'bottle'; allowed keys"),
    ],
)
def test_bad_offsets_are_refused_with_their_line(offset: str, message: str) -> None:
    with pytest.raises(HaraInputError, match=message):
        scene_from_yaml(_BASE + f"    offset: {offset}\n", source="scene.yaml")


def _session(tmp_path: Path) -> Path:
    path = tmp_path / "take.h5"
    write_recording(path, _recording(_tracks(np.random.default_rng(4))[0], _scene()))
    return path


def test_cli_scene_fit_writes_the_scene_and_a_before_after_snapshot(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    session = _session(tmp_path)
    out, picture = tmp_path / "fitted.yaml", tmp_path / "before_after.png"
    code, stdout, stderr = run_cli(capsys, "scene", "fit", session, "--out", out, "--snapshot", picture)
    assert code == 0, stderr
    assert "bottle: local -y is up (rotate 90 deg about x;" in stdout
    assert "1 of 2 objects changed" in stdout
    fitted = load_scene(out)
    assert _same_rotation(np.asarray(fitted.objects[1].frame_offset[3:]),
                          invert_poses(TRACKED_IN_BOX)[3:]) == pytest.approx(1.0, abs=1e-6)
    from matplotlib.image import imread

    image = imread(picture)
    assert image.shape == (700, 1600, 4)  # two 800 x 700 snapshots side by side
    # refused without --force, and the file is kept
    before = out.read_text()
    code, _, stderr = run_cli(capsys, "scene", "fit", session, "--out", out)
    assert code == 2 and stderr.strip().endswith("already exists; pass --force to overwrite it.")
    assert out.read_text() == before
    code, _, stderr = run_cli(capsys, "scene", "fit", session, "--out", out, "--force")
    assert code == 0, stderr
    code, stdout, _ = run_cli(capsys, "scene", "check", out)
    assert code == 0
    assert "        box frame offset: (0.0, 8.0, 0.0) cm, turned 90 deg from the tracked frame" in stdout.splitlines()


def test_cli_scene_fit_refuses_a_scene_of_other_objects(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    session = _session(tmp_path)
    other = tmp_path / "other.yaml"
    other.write_text(_BASE)
    code, _, stderr = run_cli(capsys, "scene", "fit", session, "--scene", other, "--out", tmp_path / "x.yaml")
    assert code == 2
    assert stderr.strip().splitlines() == [
        f"hara: error: {other}: its objects (bottle) are not those of {session} (table, bottle); "
        "give the scene the session was imported with."
    ]
    assert not (tmp_path / "x.yaml").exists()


def test_csv_export_of_a_scene_with_offsets_reimports_to_the_same_box_poses(tmp_path: Path) -> None:
    from hara.exporters import write_csv_folder
    from hara.importers import import_pose_table

    tracks, _ = _tracks(np.random.default_rng(5))
    scene = fitted_scene(_scene(), fit_frame_offsets(_recording(tracks, _scene())))
    recording = _recording(tracks, scene)
    folder = write_csv_folder(recording, tmp_path / "out")
    # the file holds what the tracker sent (the bottle's frame turned), not the box
    bottle_rows = [line for line in (folder / "poses.csv").read_text().splitlines() if ",bottle," in line]
    first = np.array(bottle_rows[0].split(",")[3:10], dtype=float)
    assert abs(first[3:] @ tracks.poses[0, 1, 3:]) == pytest.approx(1.0, abs=1e-6)
    back = import_pose_table(folder / "poses.csv", scene=load_scene(folder / "scene.yaml"), units="m").recording
    np.testing.assert_allclose(back.object_poses, recording.object_poses, atol=1e-6)


def test_lsl_outlet_sends_tracked_frames_and_the_source_reads_box_frames() -> None:
    """The LSL layout's two ends, without a network: what the outlet pushes and what the source makes of it."""
    from typing import Any

    from hara.capture.lsl.streams import LslMocapSource, MocapOutlet
    from hara.importers.lsl_channels import mocap_channel_labels, mocap_channel_map

    tracks, box = _tracks(np.random.default_rng(6))
    scene = fitted_scene(_scene(), fit_frame_offsets(_recording(tracks, _scene())))
    joints = np.full((3, len(scene.skeleton.joints), 7), np.nan)
    pushed: list[Any] = []
    outlet = object.__new__(MocapOutlet)
    outlet.scene = scene
    outlet._push = lambda times, samples: pushed.append(samples)  # type: ignore[method-assign]
    outlet.push(np.arange(3.0), box[:3], joints)
    samples = pushed[0].astype(np.float64)
    sent = samples[:, 7:14]  # the bottle's channels follow the table's
    assert np.all(np.abs(np.sum(sent[:, 3:] * tracks.poses[:3, 1, 3:], axis=1)) == pytest.approx(1.0, abs=1e-6))

    source = object.__new__(LslMocapSource)
    source.scene = scene
    source.channels = mocap_channel_map(scene, mocap_channel_labels(scene))
    source.nominal_rate_hz, source._last_frame, source._previous_stamp = 0.0, -1, np.nan
    source._pull = lambda strictly_increasing: (samples, np.arange(3.0), np.arange(3.0))  # type: ignore[method-assign]
    frames = source.poll()
    np.testing.assert_allclose(frames.object_poses, box[:3], atol=1e-5)
