"""Shared by the labeling tool's tests and the child process of the crash test: scripted edit sequences."""

from __future__ import annotations

import numpy as np

from hara.labeltool.model import EditRefused, LabelEditor

#: The edits a script draws from, by name.
STEPS = ("split", "split", "split", "label", "label", "merge_previous", "merge_next", "move", "delete", "undo", "redo")


def scripted_edits(seed: int, count: int, start_s: float, end_s: float) -> list[tuple[str, float, int]]:
    """``count`` random (edit, time, label) steps over ``[start_s, end_s]``; one seed gives one sequence,
    whose first steps do not depend on ``count``."""
    rng = np.random.default_rng(seed)
    draws = rng.random((count, 3))  # one row per step, so a longer script starts with the shorter one
    names = (draws[:, 0] * len(STEPS)).astype(np.int64)
    times = (start_s + draws[:, 1] * (end_s - start_s)).round(3)
    labels = (draws[:, 2] * 8).astype(np.int64)
    return [(STEPS[int(n)], float(t), int(label)) for n, t, label in zip(names, times, labels, strict=True)]


def apply_step(editor: LabelEditor, step: tuple[str, float, int]) -> bool:
    """Make one scripted edit; False when the editor refused it (it then changed nothing)."""
    name, t, label = step
    actions = {
        "split": lambda: editor.split(t),
        "label": lambda: editor.set_label(t, label),
        "merge_previous": lambda: editor.merge_previous(t),
        "merge_next": lambda: editor.merge_next(t),
        "move": lambda: editor.move_nearest_boundary(t),
        "delete": lambda: editor.delete_boundary(t),
        "undo": editor.undo,
        "redo": editor.redo,
    }
    try:
        actions[name]()
    except EditRefused:
        return False
    return True


def labels_state(editor: LabelEditor) -> tuple[tuple[float, ...], tuple[int, ...]]:
    return tuple(editor.boundaries_s.tolist()), tuple(editor.label_ids.tolist())
