"""`hara import ...` and `hara export`: recordings from and to other tools' files.

Every import prints what it assumed (units, frame rate, axes, clock, which body became which
object, what it dropped) before it writes anything; the options named there change it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from hara.cli.app import app
from hara.errors import HaraInputError

if TYPE_CHECKING:
    from hara.importers.bodies import BodyMapping
    from hara.importers.report import ImportResult
    from hara.importers.rosbag import BagMap
    from hara.scene import Scene

_PATH = click.Path(path_type=Path)


def _session_target(into: Path, out: Path | None, force: bool) -> tuple[Path, bool]:
    """Where an --into import writes: a new file (--out), or SESSION replaced (--force)."""
    if out is not None:
        return out, force
    if not force:
        raise HaraInputError(
            f"{into}: give --out NEW_SESSION to write a new file, or --force to replace {into.name} "
            "(written to a temporary file first, then renamed over it)."
        )
    return into, True


def _scene_and_mapping(scene_file: Path | None, map_file: Path | None) -> tuple[Scene | None, BodyMapping | None]:
    from hara.importers.bodies import load_body_mapping
    from hara.scene import load_scene

    scene = load_scene(scene_file) if scene_file is not None else None
    mapping = load_body_mapping(map_file) if map_file is not None else None
    return scene, mapping


def _finish(result: ImportResult, out: Path, force: bool, save_scene: Path | None = None) -> None:
    from hara.importers.session import save_session
    from hara.quality import quality_summary

    click.echo(result.report.format())
    click.echo(quality_summary(result.recording))
    if save_scene is not None:
        if save_scene.exists() and not force:
            raise HaraInputError(f"{save_scene}: already exists; pass --force to replace it.")
        save_scene.write_text(result.recording.scene.to_yaml(), encoding="utf-8")
        click.echo(f"wrote the scene to {save_scene}")
    save_session(result.recording, out, force=force)
    click.echo(f"wrote {out}")


@app.group("import")
def import_group() -> None:
    """Make or extend sessions from Motive, Pupil, tables, ROS bags and XDF files (see docs/importers.md)."""


_scene_option = click.option("--scene", "scene_file", type=_PATH, default=None,
                             help="Scene file; without it a scene of the file's bodies is made (and said so).")
_map_option = click.option("--map", "map_file", type=_PATH, default=None,
                           help="Mapping file (YAML): body name or id -> scene object or joint.")
_drop_option = click.option("--drop-unmapped", is_flag=True,
                            help="Leave out bodies that match no object or joint instead of refusing the file.")
_save_scene_option = click.option("--save-scene", type=_PATH, default=None,
                                  help="Also write the session's scene as YAML (to edit and pass as --scene).")
_units_option = click.option("--units", type=click.Choice(["mm", "cm", "m"]), default=None,
                             help="Length unit of the file (default: from the header, else guessed and said so).")


@import_group.command("motive-csv")
@click.argument("csv_file", type=_PATH)
@click.option("--out", required=True, type=_PATH, help="The session file to write.")
@_scene_option
@_map_option
@_units_option
@click.option("--up", type=click.Choice(["y", "z"]), default="y", show_default=True,
              help="The file's up axis; Motive's y-up is rotated to hara's z-up.")
@click.option("--euler", type=click.Choice(["intrinsic", "extrinsic"]), default="intrinsic", show_default=True,
              help="How an Euler rotation order (Rotation Type XYZ, ...) composes.")
@click.option("--rate", type=click.FloatRange(min=0, min_open=True), default=None,
              help="Frame rate of the export, Hz (default: the header's Export or Capture Frame Rate).")
@_drop_option
@_save_scene_option
@click.option("--force", is_flag=True, help="Replace OUT (and --save-scene) if they exist.")
def import_motive(csv_file: Path, out: Path, scene_file: Path | None, map_file: Path | None, units: str | None,
                  up: str, euler: str, rate: float | None, drop_unmapped: bool, save_scene: Path | None,
                  force: bool) -> None:
    """A session from an OptiTrack Motive CSV export (rigid bodies and skeleton bones)."""
    from hara.importers.motive_csv import import_motive_csv

    scene, mapping = _scene_and_mapping(scene_file, map_file)
    result = import_motive_csv(csv_file, scene=scene, mapping=mapping, units=units, up=up, euler=euler,
                               rate_hz=rate, drop_unmapped=drop_unmapped)
    _finish(result, out, force, save_scene)


@import_group.command("pupil")
@click.argument("export_dir", type=_PATH)
@click.option("--into", "into", required=True, type=_PATH, help="The session to add the gaze to.")
@click.option("--out", type=_PATH, default=None, help="Write the result to this new session file.")
@click.option("--force", is_flag=True, help="Without --out: replace the --into session (atomically).")
@click.option("--clock-offset", type=float, default=None, help="Seconds with pupil_time + offset = session time.")
@click.option("--sync", "sync_event", default=None,
              help="A sync event on both clocks: PUPIL_TIME=SESSION_TIME or annotation:LABEL=SESSION_TIME.")
@click.option("--clock", "clock", type=click.Choice(["wall"]), default=None,
              help="'wall': align through info.player.json and the session's start time.")
@click.option("--headset", default=None,
              help="Joint or object whose pose is the headset (default: the scene's headset stand-in joint).")
@click.option("--min-confidence", type=click.FloatRange(0, 1), default=0.6, show_default=True,
              help="Samples below it become dropouts (kept, with NaN rays).")
@click.option("--direction", type=click.Choice(["gaze_point", "normals"]), default="gaze_point", show_default=True,
              help="Aim the ray at gaze_point_3d or along the mean gaze normal.")
@click.option("--far-distance", type=click.FloatRange(min=0.01), default=10.0, show_default=True,
              help="Distance of the far point along the ray, metres.")
@click.option("--eye", type=click.IntRange(0, 1), default=0, show_default=True,
              help="Raw recordings without 3D gaze: the eye whose 3D pupil data is mapped.")
@click.option("--replace-gaze", is_flag=True, help="Replace gaze the session already has.")
def import_pupil_command(export_dir: Path, into: Path, out: Path | None, force: bool, clock_offset: float | None,
                         sync_event: str | None, clock: str | None, headset: str | None, min_confidence: float,
                         direction: str, far_distance: float, eye: int, replace_gaze: bool) -> None:
    """Add gaze from a Pupil Player export (or a raw Pupil Capture recording) to a session."""
    from hara.importers.pupil import import_pupil
    from hara.recording_file import read_recording
    from hara.timing import ClockSync

    target, replace = _session_target(into, out, force)
    if sync_event is not None:
        sync = ClockSync.parse(sync_event)
        if clock_offset is not None or clock is not None:
            sync = ClockSync(offset_s=clock_offset, pupil_time_s=sync.pupil_time_s, annotation=sync.annotation,
                             session_time_s=sync.session_time_s, wall_clock=clock == "wall")
    else:
        sync = ClockSync(offset_s=clock_offset, wall_clock=clock == "wall")
    recording = read_recording(into)
    result = import_pupil(export_dir, recording, sync=sync, headset=headset, min_confidence=min_confidence,
                          direction=direction, far_distance_m=far_distance, eye=eye, replace_gaze=replace_gaze)
    _finish(result, target, replace)


@import_group.command("table")
@click.argument("table_file", type=_PATH)
@click.option("--out", required=True, type=_PATH, help="The session file to write.")
@_scene_option
@_map_option
@click.option("--layout", type=click.Choice(["long", "wide"]), default=None,
              help="Default: long when there is a 'body' column, else wide.")
@_units_option
@click.option("--up", type=click.Choice(["z", "y"]), default="z", show_default=True, help="The table's up axis.")
@_drop_option
@_save_scene_option
@click.option("--force", is_flag=True, help="Replace OUT (and --save-scene) if they exist.")
def import_table(table_file: Path, out: Path, scene_file: Path | None, map_file: Path | None, layout: str | None,
                 units: str | None, up: str, drop_unmapped: bool, save_scene: Path | None, force: bool) -> None:
    """A session from a long or wide pose table, CSV or Parquet."""
    from hara.importers.tables import import_pose_table

    scene, mapping = _scene_and_mapping(scene_file, map_file)
    result = import_pose_table(table_file, scene=scene, mapping=mapping, layout=layout, units=units, up=up,
                               drop_unmapped=drop_unmapped)
    _finish(result, out, force, save_scene)


@import_group.command("labels")
@click.argument("table_file", type=_PATH)
@click.option("--into", "into", required=True, type=_PATH, help="The session to label.")
@click.option("--out", type=_PATH, default=None, help="Write the result to this new session file.")
@click.option("--force", is_flag=True, help="Without --out: replace the --into session (atomically).")
@click.option("--labels", "label_names", default=None,
              help="Comma-separated vocabulary in id order (default: the file's labels in order of appearance).")
@click.option("--background", default=None, help="The background label (the thesis's null).")
@click.option("--units", type=click.Choice(["s", "frames"]), default=None,
              help="Units of start and end (default: frames when the column names say so, else seconds).")
@click.option("--replace-labels", is_flag=True, help="Replace labels the session already has.")
def import_labels_command(table_file: Path, into: Path, out: Path | None, force: bool, label_names: str | None,
                          background: str | None, units: str | None, replace_labels: bool) -> None:
    """Label a session from a table of segments (start, end or duration, label), CSV or Parquet."""
    from hara.importers.labels_table import import_labels
    from hara.labels import LabelVocabulary
    from hara.recording_file import read_recording

    target, replace = _session_target(into, out, force)
    vocabulary = None
    if label_names:
        names = tuple(n.strip() for n in label_names.split(",") if n.strip())
        vocabulary = LabelVocabulary(names, background or names[0])
    recording = read_recording(into)
    result = import_labels(table_file, recording, vocabulary=vocabulary, background=background, units=units,
                           replace_labels=replace_labels)
    _finish(result, target, replace)


@import_group.command("rosbag")
@click.argument("bag", type=_PATH)
@click.option("--map", "map_file", type=_PATH, default=None,
              help="Bag map (YAML): topics and tf frames -> scene [default, for a bag hara exported: its pose topics].")
@click.option("--scene", "scene_file", type=_PATH, default=None, help="The scene the bag map names.")
@click.option("--out", type=_PATH, default=None, help="The session file to write.")
@click.option("--rate", type=click.FloatRange(min=0.1), default=None, help="Frame rate of the session, Hz.")
@click.option("--topics", "list_topics", is_flag=True, help="Only list the bag's topics, types and counts.")
@click.option("--force", is_flag=True, help="Replace OUT if it exists.")
def import_rosbag_command(bag: Path, map_file: Path | None, scene_file: Path | None, out: Path | None,
                          rate: float | None, list_topics: bool, force: bool) -> None:
    """A session from a ROS 1 or ROS 2 bag (.bag, folder, .db3, .mcap) through a bag map."""
    from hara.importers.rosbag import bag_topics, import_rosbag, load_bag_map
    from hara.scene import load_scene

    if list_topics:
        for topic, (msgtype, count) in sorted(bag_topics(bag).items()):
            click.echo(f"{topic:<40} {msgtype:<45} {count}")
        return
    if scene_file is None or out is None:
        raise HaraInputError(f"{bag}: give --scene and --out, and --map unless hara exported the bag (or --topics "
                             "to list the bag's topics).")
    scene = load_scene(scene_file)
    bag_map = load_bag_map(map_file) if map_file is not None else _own_export_map(bag, scene)
    result = import_rosbag(bag, bag_map, scene=scene, rate_hz=rate)
    _finish(result, out, force)


def _own_export_map(bag: Path, scene: Scene) -> BagMap:
    """The bag map of a bag that `hara export` wrote: its per-body pose topics, matched to the scene by name.

    Raises
    ------
    HaraInputError
        When the bag has none of the scene's bodies on hara's topics (then it needs a bag map).
    """
    from hara.exporters.ros_messages import ros_name
    from hara.importers.bodies import Target
    from hara.importers.rosbag import BagMap, TopicSpec, bag_topics

    topics = bag_topics(bag)
    specs = [TopicSpec(topic, Target("object", name)) for name in scene.object_names
             if (topic := f"/hara/objects/{ros_name(name)}/pose") in topics]
    specs += [TopicSpec(topic, Target("joint", name)) for name in scene.skeleton.joints
              if (topic := f"/hara/joints/{ros_name(name)}/pose") in topics]
    if not specs:
        raise HaraInputError(f"{bag}: not a bag hara exported (no /hara/objects/NAME/pose topics of the scene's "
                             "bodies); give a bag map with --map (see docs/importers.md).")
    return BagMap(tuple(specs), source=f"{bag} (hara's own export: {len(specs)} pose topics matched by name)")


@import_group.command("xdf")
@click.argument("xdf_file", type=_PATH)
@click.option("--scene", "scene_file", required=True, type=_PATH, help="The session's scene (YAML).")
@_map_option
@click.option("--mocap", default=None, help="The motion-capture stream's name (default: the one MoCap stream).")
@click.option("--gaze", default=None,
              help="The gaze stream's name (default: the one Gaze stream, if any); 'none' imports no gaze.")
@click.option("--up", type=click.Choice(["z", "y"]), default="z", show_default=True,
              help="The stream's up axis (hara's outlets: z; Motive's frame: y).")
@_drop_option
@click.option("--out", required=True, type=_PATH, help="The session file to write.")
@click.option("--force", is_flag=True, help="Replace OUT if it exists.")
def import_xdf_command(xdf_file: Path, scene_file: Path, map_file: Path | None, mocap: str | None, gaze: str | None,
                       up: str, drop_unmapped: bool, out: Path, force: bool) -> None:
    """A session from a LabRecorder XDF file: its motion-capture (OptiTrack) and gaze (Pupil) LSL streams."""
    from hara.importers.xdf import import_xdf

    scene, mapping = _scene_and_mapping(scene_file, map_file)
    assert scene is not None  # --scene is required
    result = import_xdf(xdf_file, scene=scene, mapping=mapping, mocap=mocap, gaze=gaze, up=up,
                        drop_unmapped=drop_unmapped)
    _finish(result, out, force)


@app.command("export")
@click.argument("session", type=_PATH)
@click.option("--to", "to", required=True, type=click.Choice(["mcap", "rosbag2", "rosbag1", "csv"]),
              help="mcap: one ROS 2 .mcap file (Foxglove); rosbag2: a sqlite3 bag folder; rosbag1: a .bag; "
                   "csv: a folder of tables.")
@click.option("--out", required=True, type=_PATH, help="The file or folder to write.")
@click.option("--predictions", type=_PATH, default=None,
              help="Predicted labels to publish beside the labels: a hara predictions file (.h5) or segments "
                   "(start_s,end_s,label CSV).")
@click.option("--labels-as", type=click.Choice(["both", "string", "marker"]), default="both", show_default=True,
              help="Labels and predictions as std_msgs/String, as text markers, or both.")
@click.option("--force", is_flag=True, help="Replace OUT if it exists (once the new one is complete).")
def export_command(session: Path, to: str, out: Path, predictions: Path | None, labels_as: str, force: bool) -> None:
    """Write SESSION for ROS and Foxglove: poses as tf and PoseStamped, objects as markers, labels as topics."""
    from hara.exporters.rosbag import export_session
    from hara.labels import LabelVocabulary, read_labels_csv
    from hara.recording_file import read_recording

    recording = read_recording(session)
    predicted = None
    if predictions is not None and predictions.suffix.lower() in (".h5", ".hdf5"):
        from hara.exporters.rosbag import predicted_segments
        from hara.predictions import read_predictions

        stored = read_predictions(predictions)
        if stored.recognition is None:
            raise HaraInputError(f"{predictions}: holds no recognition (per-frame labels) to export.")
        end = float(recording.times_s[0] + recording.duration_s) if len(recording) else 0.0
        predicted = predicted_segments(stored.recognition.times_s, stored.recognition.label_ids,
                                       stored.vocabulary, end_s=end)
    elif predictions is not None:
        vocabulary = recording.labels.vocabulary if recording.labels is not None else LabelVocabulary()
        predicted = read_labels_csv(predictions, vocabulary=vocabulary, duration_s=recording.duration_s)
    export_session(recording, out, to=to, predictions=predicted, labels_as=labels_as, force=force)
    click.echo(f"wrote {out} ({len(recording)} frames, {len(recording.gaze)} gaze samples)")
