"""LeRobot v3.0 datasets: :func:`export_lerobot` (robomimic HDF5 -> LeRobot folder) and
:func:`import_lerobot` (back), written and read with pyarrow (LeRobot itself is not needed).

Format facts: LeRobot v3.0's dataset layout (checked against LeRobot 0.4.4). What LeRobot has no field for travels in a sidecar under
``meta/dq/`` (:mod:`.sidecar`), so HDF5 -> LeRobot -> HDF5 is exact for files DQ writes.
``tools/lerobot_check.sh`` checks exports with LeRobot 0.4.4's own reader. Reading a folder:
:class:`LeRobotSource` (:mod:`.source`, the checked read-only view of its meta and files) and
:class:`LeRobotReader` (:mod:`.reader`, the reader protocol over it).
"""

from typing import TYPE_CHECKING

from dq_datasets.lerobot.export import DEFAULT_STATE_KEYS, ExportOptions, ExportResult, export_lerobot
from dq_datasets.lerobot.import_ import ImportReport, import_lerobot
from dq_datasets.lerobot.layout import UnsafePathError, UnsupportedVersionError
from dq_datasets.lerobot.source import LeRobotSource

if TYPE_CHECKING:  # loaded lazily at run time (see __getattr__)
    from dq_datasets.lerobot.reader import LeRobotReader

__all__ = [
    "export_lerobot",
    "ExportResult",
    "ExportOptions",
    "LeRobotReader",
    "DEFAULT_STATE_KEYS",
    "import_lerobot",
    "ImportReport",
    "LeRobotSource",
    "UnsupportedVersionError",
    "UnsafePathError",
]


def __getattr__(name: str):  # the reader imports the importer; load it on first use
    if name == "LeRobotReader":
        from dq_datasets.lerobot.reader import LeRobotReader

        return LeRobotReader
    raise AttributeError(f"module 'dq_datasets.lerobot' has no attribute {name!r}")
