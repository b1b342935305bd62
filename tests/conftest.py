import os
import tempfile
from pathlib import Path

# One persistent XLA compilation cache for the whole run: the xdist workers,
# the CLI and sweep subprocesses and the notebook kernels compile many of the
# same programs (the solver for the same spec), and each would otherwise
# compile them again. Keyed by the program text and the jax version, so a
# stale entry is never used; set JAX_COMPILATION_CACHE_DIR to choose the place.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      str(Path(tempfile.gettempdir()) / "jaxbiped-tests-xla-cache"))
# the CLI's own cache setting (jaxbiped.cli), pointed at the same place
os.environ.setdefault("JAXBIPED_CACHE_DIR", os.environ["JAX_COMPILATION_CACHE_DIR"])

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxbiped  # noqa: F401  (switches on float64)

# in case a plugin imported jax before the variable was set
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


@pytest.fixture(autouse=True, scope="session")
def _x64():
    assert jax.config.jax_enable_x64, "jaxbiped must switch on float64 at import"


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
