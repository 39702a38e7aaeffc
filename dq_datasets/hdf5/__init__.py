"""robomimic HDF5 storage: :class:`RobomimicWriter` (an ``EpisodeSink``), :class:`RobomimicReader`
``mask/`` filter keys, and :class:`DemoReads` (fast whole-demo reads for bulk consumers). Every
h5py use of the project lives in this package. Layout and dtypes: robomimic's; DQ's additions (completion
marker, metadata encoding): :mod:`dq_datasets.hdf5.layout`.
"""

from dq_datasets.hdf5.bulk import DemoMembers, DemoReads
from dq_datasets.hdf5.masks import filter_keys, read_mask, write_mask
from dq_datasets.hdf5.reader import RobomimicReader
from dq_datasets.hdf5.mask_files import add_mask, add_masks  # isort: skip  (after the reader it uses)
from dq_datasets.hdf5.writer import RobomimicWriter, prepare_episode

__all__ = [
    "RobomimicReader",
    "RobomimicWriter",
    "DemoReads",
    "DemoMembers",
    "prepare_episode",
    "add_mask",
    "add_masks",
    "filter_keys",
    "read_mask",
    "write_mask",
]
