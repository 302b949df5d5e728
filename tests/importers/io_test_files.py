"""Helpers of the importer and exporter tests: where the real recordings are, and small
synthetic files in the formats the importers read (written the way the devices write them)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
REAL_DATA = REPO_ROOT.parent / "shared" / "data" / "real"
TEST_DATA = REPO_ROOT / "tests" / "data"


def real(*parts: str) -> Path:
    """A file under ../shared/data/real; skips the test when it is missing."""
    path = REAL_DATA.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"{path} is not there (../shared/data/real is absent or incomplete)")
    return path


def write_motive_csv(
    path: Path,
    bodies: Sequence[tuple[str, str, str]],
    times: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray,
    *,
    rotation_type: str = "Quaternion",
    length_units: str | None = "Millimeters",
    export_rate: str | None = "120.000000",
    total_frames: int | None = None,
    blank_row_after_header: bool = True,
) -> Path:
    """A Motive 1.23/2.x style CSV export.

    Parameters
    ----------
    bodies : sequence of (type, name, id)
        "Rigid Body" or "Bone", the name and the ID cell.
    positions : (T, B, 3) in the file's unit; rotations : (T, B, 4) quaternion or (T, B, 3) Euler degrees.
        NaN becomes a blank cell.
    """
    count = times.size
    header = ["Format Version", "1.23", "Take Name", "synthetic take", "Take Notes", "",
              "Capture Frame Rate", "120.000000"]
    if export_rate is not None:
        header += ["Export Frame Rate", export_rate]
    header += ["Capture Start Time", "2024-01-02 01.02.03.500 PM", "Total Frames in Take", str(count),
               "Total Exported Frames", str(total_frames if total_frames is not None else count),
               "Rotation Type", rotation_type]
    if length_units is not None:
        header += ["Length Units", length_units]
    header += ["Coordinate Space", "Global"]
    rotation_axes = "XYZW" if rotation_type == "Quaternion" else "XYZ"
    per_body = len(rotation_axes) + 3
    types, names, ids, kinds, titles = [""], [""], [""], ["", ""], ["Frame", "Time (Seconds)"]
    for body_type, name, body_id in bodies:
        types += [body_type] * per_body
        names += [name] * per_body
        ids += [body_id] * per_body
        kinds += ["Rotation"] * len(rotation_axes) + ["Position"] * 3
        titles += list(rotation_axes) + list("XYZ")
    lines = [",".join(header)]
    if blank_row_after_header:
        lines.append("")
    lines += [",".join(["", "Type", *types[1:]]), ",".join(["", "Name", *names[1:]]),
              ",".join(["", "ID", *ids[1:]]), ",".join(kinds), ",".join(titles)]
    for frame in range(count):
        cells = [str(frame), f"{times[frame]:.6f}"]
        for body in range(len(bodies)):
            values = [*rotations[frame, body], *positions[frame, body]]
            cells += ["" if not np.isfinite(v) else f"{v:.6f}" for v in values]
        lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def random_quaternions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=(*shape, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:] < 0, -q, q)


def lab_scene_yaml(*, headset: int | None = None, stand_in: dict[str, int] | None = None) -> str:
    """A scene with a cup (id 3) and a bowl (id 4) and Motive's upper-body skeleton."""
    lines = [
        "name: lab",
        "objects:",
        "  3: {name: cup, shape: cylinder, size: [0.08, 0.08, 0.1], properties: [movable, drinkable]}",
        "  4: {name: bowl, size: [0.2, 0.2, 0.065], properties: [movable, pourto]}",
        "skeleton:",
        "  joints: [Hip, Ab, Chest, Neck, Head, LShoulder, LUArm, LFArm, LHand, RShoulder, RUArm, RFArm, RHand]",
    ]
    if stand_in:
        lines.append("  rigid_bodies: {" + ", ".join(f"{k}: {v}" for k, v in stand_in.items()) + "}")
    if headset is not None:
        lines += ["gaze:", f"  headset: {headset}", "  eye_in_headset: [0.0, 0.02, 0.05, 0.0, 0.0, 0.0, 1.0]"]
    return "\n".join(lines) + "\n"
