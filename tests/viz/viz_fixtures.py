"""Predictions and .rrd readers for the viz tests (no simulator needed)."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from hara.labels import LabelVocabulary
from hara.predictions import AnticipationSeries, Predictions, Recognition
from hara.recording import Recording


def make_predictions(
    recording: Recording,
    *,
    rate_hz: float = 10.0,
    anticipation_hz: float = 1.0,
    top_k: int = 3,
    steps: int = 11,
    seed: int = 0,
    anticipated: tuple[str, ...] = ("pouring", "placing", "null"),
    predicted: str | None = None,
) -> Predictions:
    """Recognition at ``rate_hz`` (probabilities) and anticipation at ``anticipation_hz``.

    Anticipated slot k has the label ``anticipated[k]`` and moves the cup along a straight
    line; the predicted label is the arg-max unless ``predicted`` forces one label.
    """
    rng = np.random.default_rng(seed)
    vocabulary = recording.labels.vocabulary if recording.labels is not None else LabelVocabulary()
    start, end = float(recording.times_s[0]), float(recording.times_s[-1])
    times = np.arange(start, end, 1.0 / rate_hz)
    scores = rng.dirichlet(np.ones(len(vocabulary)), size=times.size)
    ids = scores.argmax(axis=1) if predicted is None else np.full(times.size, vocabulary.id(predicted))
    recognition = Recognition(times, scores, ids)
    a_times = np.arange(start, end, 1.0 / anticipation_hz)
    step_times = np.linspace(0.0, 1.0, steps)
    label_ids = np.array([[vocabulary.id(anticipated[k % len(anticipated)]) for k in range(top_k)]] * a_times.size)
    a_scores = np.tile(np.linspace(0.9, 0.3, top_k), (a_times.size, 1))
    cup = recording.scene.index("cup")
    object_index = np.full((a_times.size, top_k), cup)
    joint_index = np.full((a_times.size, top_k), -1)
    frames = np.searchsorted(recording.times_s, a_times)
    starts = recording.object_poses[frames, cup, :3]  # (A, 3)
    directions = np.array([[0.3, 0.0, 0.2], [0.0, 0.3, 0.0], [0.0, 0.0, 0.0]])[np.arange(top_k) % 3]
    positions = starts[:, None, None, :] + step_times[None, None, :, None] * directions[None, :, None, :]
    return Predictions(
        vocabulary=vocabulary,
        model="test-model",
        recognition=recognition,
        anticipation=AnticipationSeries(a_times, step_times, label_ids, a_scores, object_index, joint_index, positions),
        object_names=recording.scene.object_names,
        joint_names=recording.scene.skeleton.joints,
        session="test",
    )


def rerun_cli() -> Path:
    """The rerun command that comes with rerun-sdk in this environment."""
    beside = Path(sys.executable).parent / "rerun"
    found = beside if beside.exists() else (Path(w) if (w := shutil.which("rerun")) else None)
    if found is None:
        pytest.fail("the rerun CLI (installed with rerun-sdk) is missing")
    return found


_CHUNK_LINE = re.compile(r"with (\d+) rows .* - (/\S*) - data columns: \[(.*)\]")


def rrd_row_counts(path: Path) -> dict[tuple[str, str], int]:
    """Rows per (entity path, component) of the data recording, from `rerun rrd print`.

    Blueprint entities (/view, /container, /viewport) are left out.
    """
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(path)], capture_output=True, text=True, check=False)
    assert verify.returncode == 0, verify.stderr
    printed = subprocess.run([rerun_cli(), "rrd", "print", str(path)], capture_output=True, text=True, check=False)
    assert printed.returncode == 0, printed.stderr
    counts: dict[tuple[str, str], int] = defaultdict(int)
    for line in printed.stdout.splitlines():
        match = _CHUNK_LINE.search(line)
        if not match:
            continue
        rows, entity, columns = int(match.group(1)), match.group(2), match.group(3)
        if entity.startswith(("/view", "/container", "/viewport")):
            continue
        for column in columns.split():
            counts[(entity, column)] += rows
    return dict(counts)


def rrd_column(path: Path, entity: str, column: str, *, static: bool | None = None) -> list[object]:
    """All values of one component column of an entity, in file order, via rerun's RrdReader."""
    from rerun.chunk import RrdReader

    values: list[object] = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or (static is not None and chunk.is_static != static):
            continue
        batch = chunk.to_record_batch()
        if column in batch.schema.names:
            values.extend(batch.column(column).to_pylist())
    return values
