"""Write a session as a ROS 2 bag (sqlite3 folder or single MCAP file) or a ROS 1 bag.

Uses the pure-Python ``rosbags`` writers with the ROS 2 Humble and ROS 1 Noetic type stores;
the messages are those of :mod:`hara.exporters.ros_messages`. Every message definition
goes into the bag, so Foxglove, RViz, ``ros2 bag`` and ``rosbag`` read it without hara.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from hara.errors import HaraInputError
from hara.exporters.ros_messages import TimedMessage, session_messages
from hara.labels import LabelVocabulary, Segments
from hara.recording import Recording

FORMATS = ("mcap", "rosbag2", "rosbag1")


def _prepare(out: Path, force: bool) -> None:
    if out.exists() and not force:
        raise HaraInputError(f"{out}: already exists; pass --force to replace it.")
    if not out.parent.is_dir():
        raise HaraInputError(f"{out}: the folder {out.parent} does not exist.")


def _replace(built: Path, out: Path) -> None:
    """Move a finished bag onto ``out``, replacing what was there only now."""
    if out.is_dir() and not out.is_symlink():
        aside = out.with_name(f".{out.name}.old")
        os.replace(out, aside)
        os.replace(built, out)
        shutil.rmtree(aside)
    else:
        os.replace(built, out)


def _sorted(messages: list[TimedMessage]) -> list[TimedMessage]:
    return sorted(messages, key=lambda m: m.time_ns)


def write_ros2_bag(
    recording: Recording,
    out: str | Path,
    *,
    storage: str = "mcap",
    predictions: Segments | None = None,
    labels_as: str = "both",
    force: bool = False,
) -> Path:
    """Write a ROS 2 bag.

    Parameters
    ----------
    recording : Recording
    out : path
        With ``storage="mcap"`` a single ``.mcap`` file (what Foxglove opens); with
        ``storage="sqlite3"`` a bag folder (``metadata.yaml`` and a ``.db3``).
    storage : {"mcap", "sqlite3"}
    predictions : Segments, optional
    labels_as : {"both", "string", "marker"}
    force : bool
        Replace ``out`` if it exists (only once the new bag is complete).

    Returns
    -------
    Path
        ``out``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    out = Path(out)
    if storage not in ("mcap", "sqlite3"):
        raise HaraInputError(f"The ROS 2 storage must be 'mcap' or 'sqlite3'. Got {storage!r} instead.")
    if storage == "mcap" and out.suffix != ".mcap":
        raise HaraInputError(f"{out}: an MCAP file must end in .mcap (Foxglove and ROS 2 go by the suffix).")
    _prepare(out, force)
    typestore = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=out.parent) as scratch:
        folder = Path(scratch) / (out.stem if storage == "mcap" else out.name)
        writer = Writer(folder, version=8, storage_plugin=plugin)
        _write_all(writer, typestore, recording, predictions, labels_as, ros1=False)
        if storage == "mcap":
            (built,) = folder.glob("*.mcap")
        else:
            built = folder
        _replace(built, out)
    return out


def write_ros1_bag(
    recording: Recording,
    out: str | Path,
    *,
    predictions: Segments | None = None,
    labels_as: str = "both",
    force: bool = False,
) -> Path:
    """Write a ROS 1 ``.bag`` file (same topics as the ROS 2 bag, ROS 1 Noetic types)."""
    from rosbags.rosbag1 import Writer

    out = Path(out)
    if out.suffix != ".bag":
        raise HaraInputError(f"{out}: a ROS 1 bag must end in .bag (rosbag and rosbags go by the suffix).")
    _prepare(out, force)
    typestore = ros1_typestore()
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.", dir=out.parent) as scratch:
        built = Path(scratch) / "session.bag"
        writer = Writer(built)
        _write_all(writer, typestore, recording, predictions, labels_as, ros1=True)
        _replace(built, out)
    return out


def ros1_typestore() -> Any:
    """ROS 1 Noetic types plus tf2_msgs/TFMessage, which the rosbags store lacks."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.ROS1_NOETIC)
    typestore.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    return typestore


def _write_all(writer: Any, typestore: Any, recording: Recording, predictions: Segments | None, labels_as: str,
               *, ros1: bool) -> None:
    if labels_as not in ("both", "string", "marker"):
        raise HaraInputError(f"Labels go out as 'both', 'string' or 'marker'. Got {labels_as!r} instead.")
    messages = _sorted(list(session_messages(recording, typestore, predictions=predictions, labels_as=labels_as)))
    if all(m.topic == "/hara/markers" for m in messages):  # object boxes alone show nothing
        raise HaraInputError("The session has no tracked pose, gaze sample or label to export.")
    serialize = typestore.serialize_ros1 if ros1 else typestore.serialize_cdr
    writer.open()
    try:
        connections: dict[str, Any] = {}
        for item in messages:
            if item.topic not in connections:
                connections[item.topic] = writer.add_connection(item.topic, item.msgtype, typestore=typestore)
            writer.write(connections[item.topic], item.time_ns, serialize(item.message, item.msgtype))
    finally:
        writer.close()


def predicted_segments(times_s: np.ndarray, label_ids: np.ndarray, vocabulary: LabelVocabulary, *,
                       end_s: float) -> Segments:
    """Per-time predicted labels (each holding until the next) as segments ending at ``end_s``.

    Parameters
    ----------
    times_s : ndarray, shape (P,)
        Prediction times, seconds, strictly increasing.
    label_ids : ndarray of int, shape (P,)
    vocabulary : LabelVocabulary
    end_s : float
        Where the last prediction stops (the session's end); at least just after the last time.
    """
    times = np.asarray(times_s, dtype=np.float64)
    ids = np.asarray(label_ids, dtype=np.int64)
    if times.size == 0:
        raise HaraInputError("The predictions hold no recognition times to export.")
    starts = np.concatenate([[True], ids[1:] != ids[:-1]])
    end = max(float(end_s), float(times[-1]) + 1e-6)
    return Segments(np.concatenate([times[starts], [end]]), ids[starts], vocabulary)


def export_session(
    recording: Recording,
    out: str | Path,
    *,
    to: str,
    predictions: Segments | None = None,
    labels_as: str = "both",
    force: bool = False,
) -> Path:
    """Write a session as ``to`` = "mcap", "rosbag2" (sqlite3 folder), "rosbag1" or "csv" (a folder)."""
    if to == "mcap":
        return write_ros2_bag(recording, out, storage="mcap", predictions=predictions, labels_as=labels_as,
                              force=force)
    if to == "rosbag2":
        return write_ros2_bag(recording, out, storage="sqlite3", predictions=predictions, labels_as=labels_as,
                              force=force)
    if to == "rosbag1":
        return write_ros1_bag(recording, out, predictions=predictions, labels_as=labels_as, force=force)
    if to == "csv":
        from hara.exporters.csv_tables import write_csv_folder

        return write_csv_folder(recording, out, predictions=predictions, force=force)
    raise HaraInputError(f"Export formats are {', '.join((*FORMATS, 'csv'))}. Got {to!r} instead.")
