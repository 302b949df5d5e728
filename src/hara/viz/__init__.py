"""Visualization: the session in Rerun (``hara view``) and matplotlib snapshots (``hara snapshot``).

Modules, by concept:

- :mod:`hara.viz.rerun_log` -- :class:`~hara.viz.rerun_log.SessionLogger`, which logs frames,
  labels, predictions and heatmaps to a Rerun stream, for a whole file or chunk by chunk live;
- :mod:`hara.viz.rerun_session` -- a whole session to an ``.rrd`` file or a viewer, the layout;
- :mod:`hara.viz.snapshot` and :mod:`hara.viz.snapshot_scene` -- one still picture (matplotlib);
- :mod:`hara.viz.heatmaps` -- heatmap grids on object surfaces and their values;
- :mod:`hara.viz.shapes` and :mod:`hara.viz.colors` -- what both views draw, and non-label colours.

Rerun is imported only by the Rerun modules and matplotlib only by the snapshot, so each
command loads what it needs. Label colours always come from
:meth:`hara.labels.LabelVocabulary.color`.
"""
