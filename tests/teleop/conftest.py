"""Fixtures shared by the teleop tests."""

import pytest

from tests.support.teleop import blob_sequence


@pytest.fixture(scope="module")
def frames():
    """40 depth frames of a moving blob (a hand-sized object in range)."""
    return blob_sequence(40)
