import jax
import numpy as np
import pytest

import jaxbiped  # noqa: F401  (switches on float64)


@pytest.fixture(autouse=True, scope="session")
def _x64():
    assert jax.config.jax_enable_x64, "jaxbiped must switch on float64 at import"


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
