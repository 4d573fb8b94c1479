"""Shared test set-up: Warp on the CPU, quietly (CI has no GPU)."""

import os

import pytest
import warp as wp

wp.config.quiet = True
DEVICE = os.environ.get("ICECARVE_TEST_DEVICE", "cpu")


@pytest.fixture(scope="session")
def device() -> str:
    """The Warp device tests run on: CPU unless ICECARVE_TEST_DEVICE says otherwise."""
    wp.init()
    return DEVICE
