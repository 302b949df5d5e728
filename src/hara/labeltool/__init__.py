"""The labeling tool, ``hara label``: segments edited by keyboard over a session's playback (thesis A.3).

Modules, by concept:

- :mod:`hara.labeltool.model` -- :class:`~hara.labeltool.model.LabelEditor`, the segments with
  split, merge, relabel and boundary edits, undo and redo (no Qt);
- :mod:`hara.labeltool.journal` -- the autosave journal beside a session and crash recovery;
- :mod:`hara.labeltool.session` -- one session opened for labeling: recording, editor, journal, saving;
- :mod:`hara.labeltool.prelabel` -- a model's smoothed segmentation as the labels to start from;
- :mod:`hara.labeltool.scene_geometry` -- what the scene view draws at a frame, as arrays;
- :mod:`hara.labeltool.keys` -- the keys and what they do (the help overlay and the README list);
- :mod:`hara.labeltool.timeline`, :mod:`hara.labeltool.scene_view`, :mod:`hara.labeltool.window`
  and :mod:`hara.labeltool.app` -- the Qt window (PySide6 and pyqtgraph), imported only by ``hara label``.

Only the last four import Qt, so the editing model runs (and is tested) without it.
"""

#: The scene views: 3D where OpenGL works (auto), OpenGL, or the 2D top and side views.
SCENE_VIEWS = ("auto", "3d", "2d")
#: What happens to a journal found on opening a session: ask, restore its edits, or discard them.
JOURNAL_POLICIES = ("ask", "restore", "discard")
