"""Typed access to HDF5 nodes for tests that build or corrupt files with raw h5py.

``f[key]`` is typed ``Group | Dataset | Datatype``; these narrow it and fail the test loudly when the
node is of another kind.
"""

from __future__ import annotations

import h5py


def h5_group(parent: h5py.Group, key: str) -> h5py.Group:
    """``parent[key]``, which must be a group."""
    node = parent[key]
    assert isinstance(node, h5py.Group), f"{key} is a {type(node).__name__}, not a group"
    return node


def h5_dataset(parent: h5py.Group, key: str) -> h5py.Dataset:
    """``parent[key]``, which must be a dataset."""
    node = parent[key]
    assert isinstance(node, h5py.Dataset), f"{key} is a {type(node).__name__}, not a dataset"
    return node
