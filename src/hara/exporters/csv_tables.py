"""Write a session as a folder of CSV tables that hara's table importer reads back.

``poses.csv`` (the long layout of ``docs/importers.md``: ``time_s,body,kind,x,y,z,qx,qy,qz,qw,valid``),
``gaze.csv`` (``time_s,origin_x..z,far_x..z,confidence``), ``labels.csv`` and
``predictions.csv`` (``start_s,end_s,label``), and ``scene.yaml``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from hara.errors import HaraInputError
from hara.labels import Segments, segments_to_csv
from hara.recording import Recording
from hara.scene import tracked_frame_poses


def _pose_rows(times: np.ndarray, names: tuple[str, ...], kind: str, poses: np.ndarray) -> list[str]:
    rows = []
    for index, time_s in enumerate(times):
        for slot, name in enumerate(names):
            pose = poses[index, slot]
            if np.isfinite(pose).all():
                cells = ",".join(f"{v:.9g}" for v in pose)
                rows.append(f"{time_s:.9f},{_quoted(name)},{kind},{cells},1")
            else:
                rows.append(f"{time_s:.9f},{_quoted(name)},{kind},,,,,,,,0")
    return rows


def _quoted(text: str) -> str:
    return f'"{text}"' if any(c in text for c in ',"\n') else text


def write_csv_folder(
    recording: Recording,
    out: str | Path,
    *,
    predictions: Segments | None = None,
    force: bool = False,
) -> Path:
    """Write the session's tables into the folder ``out`` (created; replaced only with ``force``).

    Raises
    ------
    HaraInputError
        When ``out`` exists and ``force`` is False, or its parent folder is missing.
    """
    out = Path(out)
    if out.exists() and not force:
        raise HaraInputError(f"{out}: already exists; pass --force to replace it.")
    if not out.parent.is_dir():
        raise HaraInputError(f"{out}: the folder {out.parent} does not exist.")
    scratch = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    scratch.chmod(0o777 & ~umask)  # mkdtemp makes it 700; the export gets a folder's usual mode
    try:
        header = "time_s,body,kind,x,y,z,qx,qy,qz,qw,valid"
        # objects in their tracked frames: importing with the scene (and its frame offsets) gives the poses back
        tracked = tracked_frame_poses(recording.object_poses, recording.scene)
        rows = _pose_rows(recording.times_s, recording.scene.object_names, "object", tracked)
        rows += _pose_rows(recording.times_s, recording.scene.skeleton.joints, "joint", recording.joint_poses)
        order = np.argsort([float(r.split(",", 1)[0]) for r in rows], kind="stable")
        (scratch / "poses.csv").write_text("\n".join([header, *(rows[i] for i in order)]) + "\n", encoding="utf-8")
        gaze = recording.gaze
        lines = ["time_s,origin_x,origin_y,origin_z,far_x,far_y,far_z,confidence"]
        for i in range(len(gaze)):
            values = [*gaze.origins[i], *gaze.far_points[i]]
            cells = ",".join("" if not np.isfinite(v) else f"{v:.9g}" for v in values)
            lines.append(f"{gaze.times_s[i]:.9f},{cells},{gaze.confidence[i]:.6g}")
        (scratch / "gaze.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
        if recording.labels is not None:
            (scratch / "labels.csv").write_text(segments_to_csv(recording.labels), encoding="utf-8")
        if predictions is not None:
            (scratch / "predictions.csv").write_text(segments_to_csv(predictions), encoding="utf-8")
        (scratch / "scene.yaml").write_text(recording.scene.to_yaml(), encoding="utf-8")
        if out.exists():
            aside = out.with_name(f".{out.name}.old")
            os.replace(out, aside)
            os.replace(scratch, out)
            shutil.rmtree(aside) if aside.is_dir() else aside.unlink()
        else:
            os.replace(scratch, out)
    finally:
        if scratch.exists():
            shutil.rmtree(scratch)
    return out
