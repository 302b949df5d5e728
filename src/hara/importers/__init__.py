"""Importers: recordings from other tools' files, each stating what it assumed.

One reader per format, each returning an :class:`~hara.importers.report.ImportResult`
(the recording and an :class:`~hara.importers.report.ImportReport`):

- :func:`import_motive_csv` -- OptiTrack Motive CSV exports (rigid bodies, skeleton bones)
- :func:`import_pupil` -- Pupil Player exports and Pupil Capture recordings, into a session
- :func:`import_pose_table` -- long or wide pose tables, CSV or Parquet
- :func:`import_labels` -- label segments from a table, seconds or frames, any vocabulary
- :func:`import_rosbag` -- ROS 1 and ROS 2 bags through a bag map

The layouts and options are documented in ``docs/importers.md``.
"""

from hara.importers.bodies import BodyMapping, load_body_mapping, mapping_from_dict
from hara.importers.labels_table import import_labels
from hara.importers.motive_csv import MotiveTake, import_motive_csv, read_motive_csv
from hara.importers.pupil import import_pupil
from hara.importers.pupil_export import PupilGaze, read_pupil_gaze_csv
from hara.importers.pupil_raw import read_pldata, read_recording_gaze
from hara.importers.report import Assumption, ImportReport, ImportResult
from hara.importers.rosbag import BagMap, import_rosbag, load_bag_map
from hara.importers.session import save_session
from hara.importers.tables import import_pose_table
from hara.timing import ClockSync

__all__ = [
    "Assumption", "BagMap", "BodyMapping", "ClockSync", "ImportReport", "ImportResult", "MotiveTake", "PupilGaze",
    "import_labels", "import_motive_csv", "import_pose_table", "import_pupil", "import_rosbag", "load_bag_map",
    "load_body_mapping", "mapping_from_dict", "read_motive_csv", "read_pldata", "read_pupil_gaze_csv",
    "read_recording_gaze", "save_session",
]
