"""Fixtures of the learning tests."""

import pytest

from shadowmap.learning import models
from tests.support.learning import TINY


@pytest.fixture
def tiny(monkeypatch):
    """The tiny branch size, registered as "tiny" for the test's duration."""
    monkeypatch.setitem(models.CONFIGS, "tiny", TINY)
    return "tiny"
