"""ACT / ALOHA episode folders (one HDF5 file per episode), read through the reader protocol:
:class:`~dq_datasets.act.reader.ActReader`; the layout: :mod:`dq_datasets.act.layout`."""

from __future__ import annotations

from dq_datasets.act.layout import is_act_folder
from dq_datasets.act.reader import ActReader

__all__ = ["ActReader", "is_act_folder"]
