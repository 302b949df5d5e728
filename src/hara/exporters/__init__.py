"""Exporters: a session back into the tools a lab uses (ROS, Foxglove, spreadsheets).

- :func:`write_ros2_bag` -- a ROS 2 bag: one ``.mcap`` file, or a sqlite3 bag folder
- :func:`write_ros1_bag` -- a ROS 1 ``.bag``
- :func:`write_csv_folder` -- CSV tables that :func:`hara.importers.import_pose_table` reads back
- :func:`export_session` -- any of them by name

Topics and frames are listed in :mod:`hara.exporters.ros_messages` and ``docs/importers.md``.
"""

from hara.exporters.csv_tables import write_csv_folder
from hara.exporters.rosbag import export_session, write_ros1_bag, write_ros2_bag

__all__ = ["export_session", "write_csv_folder", "write_ros1_bag", "write_ros2_bag"]
