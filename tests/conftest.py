"""Shared pytest fixtures."""

from __future__ import annotations

import pytest
import warp as wp

import rmib  # noqa: F401,E402  (sets Warp's log level)

# Every Warp device the kernels are checked on: always the CPU, plus the first GPU when present.
devices = ["cpu"] + (["cuda:0"] if wp.is_cuda_available() else [])


@pytest.fixture(params=devices)
def device(request):
    """A Warp device name, parametrised over `devices`."""
    return request.param
