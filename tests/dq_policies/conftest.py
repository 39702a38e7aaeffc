"""Fixtures of the policy tests (files from :mod:`policy_data`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.dq_policies.policy_data import make_file


@pytest.fixture(scope="module")
def small_file(tmp_path_factory) -> Path:
    """8 demos of 24-40 steps with a ``valid`` filter key (2 demos)."""
    path = tmp_path_factory.mktemp("policies") / "small.hdf5"
    return make_file(path, [24, 30, 36, 40, 28, 32, 26, 34], masks={"valid": ["demo_6", "demo_7"],
                                                                   "better": ["demo_0", "demo_1", "demo_2"]})


@pytest.fixture(autouse=True, scope="module")
def _one_torch_thread():
    """One intra-op thread: on a shared 2-core machine torch's OpenMP threads wait on each other
    (measured: a small UNet step 1.4-2.6 s with 2 threads, 44 ms with 1 under load 13)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
