import numpy as np
import pytest

import shadowmap


@pytest.fixture(scope="session")
def hand() -> shadowmap.ShadowHand:
    return shadowmap.ShadowHand()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
