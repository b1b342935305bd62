import os
import tempfile
from pathlib import Path

# One persistent XLA compilation cache for the whole run: the xdist workers,
# the CLI and sweep subprocesses and the notebook kernels compile many of the
# same programs (the solver for the same spec), and each would otherwise
# compile them again. Keyed by the program text and the jax version, so a
# stale entry is never used; set JAX_COMPILATION_CACHE_DIR to choose the place.
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(tempfile.gettempdir()) / "jaxbiped-tests-xla-cache")
)
# the CLI's own cache setting (jaxbiped.cli), pointed at the same place
os.environ.setdefault("JAXBIPED_CACHE_DIR", os.environ["JAX_COMPILATION_CACHE_DIR"])

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxbiped  # noqa: E402  (switches on float64)

# in case a plugin imported jax before the variable was set
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


@pytest.fixture(autouse=True, scope="session")
def _x64():
    assert jax.config.jax_enable_x64, "jaxbiped must switch on float64 at import"


def _mappings() -> int | None:
    """Memory mappings of this process (Linux), else None."""
    try:
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def _mapping_budget() -> int:
    try:
        return int(Path("/proc/sys/vm/max_map_count").read_text()) // 3
    except (OSError, ValueError):
        return 20000


_MAPPING_BUDGET = _mapping_budget()  # the kernel's limit does not change during a run


@pytest.fixture(autouse=True, scope="module")
def _bounded_machine_code():
    """Between test files, drop the compiled programs once they hold a third
    of the kernel's mapping limit: each keeps its machine code mapped (about
    three mappings per XLA kernel), and a worker that had loaded every
    program of the files it ran, from a warm persistent cache, aborted at
    vm.max_map_count (65,530) mappings. Later files load them again from the
    persistent cache."""
    yield
    n = _mappings()
    if n is not None and n > _MAPPING_BUDGET:
        jaxbiped.clear_caches()


# The set-5 gaits several test files start from, solved once per worker
# (under xdist a session fixture is per worker process).
SET5_N12_SPEC = jaxbiped.GaitSpec(knots=12, exempt=1)  # the CLI's exempt for N = 12
SET5_N20_SPEC = jaxbiped.GaitSpec(knots=20, exempt=2)


@pytest.fixture(scope="session")
def set5_n12():
    """Paper set 5 optimized at N = 12 (`SET5_N12_SPEC`), default continuation."""
    sol = jaxbiped.optimize(jaxbiped.paper_params(5), SET5_N12_SPEC)
    assert sol.converged, sol.message()
    return sol


@pytest.fixture(scope="session")
def set5_n20():
    """Paper set 5 optimized at N = 20 (`SET5_N20_SPEC`), default continuation."""
    return jaxbiped.optimize(jaxbiped.paper_params(5), SET5_N20_SPEC)


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
