"""Every public name imports from where the docs say it lives."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxbiped
from jaxbiped import model

MODEL_API = [
    "BipedParams",
    "paper_params",
    "from_masses",
    "mass_matrix",
    "coriolis_matrix",
    "gravity_vector",
    "input_matrix",
    "forward_dynamics",
    "kinetic_energy",
    "potential_energy",
    "angular_momentum",
    "impact_map",
    "impact",
    "stance_force",
    "joint_positions",
    "com_position",
    "point_jacobian",
    "swing_foot_position",
]
# the documented top level (README, "Layout" and "Using it"): subpackages, then names
TOP_MODULES = [
    "control",
    "codesign",
    "distributed",
    "gait",
    "model",
    "nlp",
    "simulate",
    "stability",
]
TOP_API = [
    "optimize",
    "GaitSpec",
    "GaitSolution",
    "Trajectory",
    "default_guess",
    "minimize",
    "SolverOptions",
    "simulate_step",
    "walk",
    "PFL",
    "TVLQR",
    "Reference",
    "fixed_point",
    "PoincareResult",
    "SimOptions",
    "StepResult",
    "BipedParams",
    "paper_params",
    "from_masses",
    "enable_compilation_cache",
    "clear_caches",
    "sweep_gaits",
    "GaitSweep",
    "reproduce",
    "ReproConfig",
    "CodesignOptions",
    "CodesignResult",
    "DesignBounds",
    "DesignMetrics",
    "Objective",
    "closed_loop_metrics",
    "design_metrics",
    "lambda_and_gradient",
    "optimal_cot",
    "optimal_cot_gradient",
    "pareto_front",
    "Stability",
    "StableGait",
    "optimize_stable",
    "run_tasks",
    "local_pool",
    "multistart",
    "MultiStartResult",
]


def _has_own_docstring(obj) -> bool:
    """A docstring written for `obj` itself (not a dataclass's generated signature)."""
    doc = (obj.__dict__.get("__doc__") if isinstance(obj, type) else obj.__doc__) or ""
    return bool(doc.strip()) and not doc.startswith(f"{getattr(obj, '__name__', '')}(")


def test_public_names():
    """`__all__` is the documented set; every name imports, is the object of the
    module that defines it (not a copy or a wrapper) and has its own docstring."""
    import importlib
    import importlib.metadata
    import types

    assert sorted(jaxbiped.__all__) == sorted(TOP_MODULES + TOP_API)
    assert len(set(jaxbiped.__all__)) == len(jaxbiped.__all__)
    ns = {}
    exec("from jaxbiped import *", ns)  # the star import reads __all__
    assert set(jaxbiped.__all__) <= set(ns)
    for name in TOP_MODULES:
        assert isinstance(ns[name], types.ModuleType)
        assert ns[name] is importlib.import_module(f"jaxbiped.{name}"), name
    for name in TOP_API:
        obj = ns[name]
        home = importlib.import_module(obj.__module__)
        assert obj.__module__.startswith("jaxbiped."), (name, obj.__module__)
        assert getattr(home, obj.__name__) is obj, name
        assert callable(obj) and _has_own_docstring(obj), name
    for name in MODEL_API:
        obj = getattr(model, name)
        assert callable(obj) and _has_own_docstring(obj), name
    assert jaxbiped.__version__ == importlib.metadata.version("jaxbiped")


def test_compilation_cache_stores_and_reloads_programs(tmp_path):
    """A program compiled with the cache on lands in the directory, and a
    second process finds it there instead of compiling it again."""
    code = (
        "import sys, jax, jax.monitoring, jax.numpy as jnp, jaxbiped\n"
        "hits = []\n"
        "jax.monitoring.register_event_listener("
        "lambda e, **k: hits.append(e) if e == '/jax/compilation_cache/cache_hits' else None)\n"
        "jaxbiped.enable_compilation_cache(sys.argv[1], min_compile_seconds=0)\n"
        "jax.jit(lambda x: jnp.sin(x) * 3.0 + x ** 2)(jnp.arange(7.0)).block_until_ready()\n"
        "print(len(hits))\n"
    )
    runs = [
        subprocess.run(
            [sys.executable, "-c", code, str(tmp_path)],
            capture_output=True,
            text=True,
            check=True,
            env=dict(os.environ),
        )
        for _ in range(2)
    ]
    assert any(tmp_path.iterdir())
    hits = [int(r.stdout.split()[-1]) for r in runs]
    assert hits[0] == 0 and hits[1] >= 1, hits  # (jnp.arange's own program is cached too)


def test_compilation_cache_rejects_bad_input(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ValueError, match="path"):
        jaxbiped.enable_compilation_cache(f)
    with pytest.raises(ValueError, match="min_compile_seconds"):
        jaxbiped.enable_compilation_cache(tmp_path, min_compile_seconds=-1)


def test_program_cache_drops_the_least_recently_used():
    from jaxbiped.cache import ProgramCache

    c = ProgramCache(maxsize=2)
    c.put("a", 1)
    c.put("b", 2)
    assert c.get("a") == 1  # now "b" is the least recently used
    c.put("c", 3)
    assert "b" not in c and c.get("a") == 1 and c.get("c") == 3 and len(c) == 2
    assert c.get("b") is None
    with pytest.raises(ValueError, match="maxsize"):
        ProgramCache(maxsize=0)


@pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="counts Linux memory mappings")
def test_clear_caches_releases_the_machine_code():
    """Compiled programs held in a ProgramCache keep their machine code mapped
    (the cause of a worker's abort at vm.max_map_count); clear_caches empties
    every ProgramCache and unmaps it. In a subprocess: it drops JAX's caches."""
    code = (
        "import jax, jax.numpy as jnp, jaxbiped\n"
        "from jaxbiped.cache import ProgramCache\n"
        "def maps():\n"
        "    with open('/proc/self/maps') as f: return sum(1 for _ in f)\n"
        "x = jnp.linspace(0.0, 1.0, 9)\n"
        "c = ProgramCache(maxsize=100)\n"
        "before = maps()\n"
        "for i in range(60):\n"
        "    c.put(i, jax.jit(lambda x, i=i: jnp.sin(x * i) + jnp.cumsum(x) ** i).lower(x).compile())\n"
        "held = maps()\n"
        "jaxbiped.clear_caches()\n"
        "print(before, held, maps(), len(c))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env=dict(os.environ),
    )
    before, held, after, left = map(int, r.stdout.split())
    assert left == 0
    assert held - before > 60  # each program holds mappings of its own
    assert after - before < (held - before) / 4, (before, held, after)


class _CountingDetect:
    """A stand-in for `detect_sparsity`: a fixed random pattern, counting calls."""

    def __init__(self, n=7, m_eq=3, m_in=2, seed=0):
        from jaxbiped.nlp.structured import SparsityPattern

        rng = np.random.default_rng(seed)
        hess = rng.random((n, n)) < 0.3
        self.pattern = SparsityPattern(
            jac=rng.random((m_eq + m_in, n)) < 0.4, hess=hess | hess.T, m_eq=m_eq, m_in=m_in
        )
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return self.pattern


@pytest.fixture
def sparsity_dir(tmp_path, monkeypatch):
    from jaxbiped import cache

    d = tmp_path / "jaxbiped-sparsity"
    monkeypatch.setattr(cache, "sparsity_cache_dir", lambda: d)
    return d


def _same_pattern(a, b):
    return (
        np.array_equal(a.jac, b.jac)
        and np.array_equal(a.hess, b.hess)
        and (a.m_eq, a.m_in) == (b.m_eq, b.m_in)
    )


def test_sparsity_cache_detects_once_then_reads_the_file(sparsity_dir):
    from jaxbiped.cache import cached_sparsity

    detect = _CountingDetect()
    first = cached_sparsity("problem A", detect, n=7)
    assert detect.calls == 1 and len(list(sparsity_dir.iterdir())) == 1
    again = cached_sparsity("problem A", detect, n=7)
    assert (
        detect.calls == 1 and _same_pattern(again, first) and _same_pattern(again, detect.pattern)
    )
    assert again.jac.dtype == bool and isinstance(again.m_eq, int)
    other = cached_sparsity("problem B", detect, n=7)  # another problem: its own file
    assert detect.calls == 2 and _same_pattern(other, detect.pattern)
    assert len(list(sparsity_dir.iterdir())) == 2


def test_sparsity_cache_is_keyed_by_the_code(sparsity_dir, monkeypatch):
    from jaxbiped import cache

    detect = _CountingDetect()
    cache.cached_sparsity("problem A", detect, n=7)
    monkeypatch.setattr(cache, "_source_fingerprint", lambda: "edited source")
    cache.cached_sparsity("problem A", detect, n=7)
    assert detect.calls == 2


def test_sparsity_cache_replaces_unreadable_or_misfit_files(sparsity_dir):
    from jaxbiped.cache import cached_sparsity

    detect = _CountingDetect()
    cached_sparsity("problem A", detect, n=7)
    (path,) = sparsity_dir.iterdir()
    path.write_bytes(b"not an npz file")
    assert _same_pattern(cached_sparsity("problem A", detect, n=7), detect.pattern)
    assert detect.calls == 2
    cached_sparsity("problem A", detect, n=7)  # the file was rewritten and reads again
    assert detect.calls == 2
    path.write_bytes(path.read_bytes()[:60])  # a truncated zip archive
    assert _same_pattern(cached_sparsity("problem A", detect, n=7), detect.pattern)
    assert detect.calls == 3
    # a pattern of another size under the same name is not used
    assert _same_pattern(cached_sparsity("problem A", detect, n=8), detect.pattern)
    assert detect.calls == 4


def test_sparsity_cache_lives_beside_jax_cache_or_nowhere(monkeypatch):
    import jax

    from jaxbiped import cache

    d = jax.config.jax_compilation_cache_dir  # set by conftest
    assert cache.sparsity_cache_dir() == Path(d) / "jaxbiped-sparsity"
    monkeypatch.setattr(cache, "sparsity_cache_dir", lambda: None)
    detect = _CountingDetect()
    cache.cached_sparsity("problem A", detect, n=7)
    cache.cached_sparsity("problem A", detect, n=7)
    assert detect.calls == 2  # no directory: detected every time


def test_atomic_writes_get_the_mode_a_plain_open_gives(tmp_path):
    """Written files are readable as any other file the process writes (the
    temporary file's private 0600 does not survive the rename)."""
    import os

    from jaxbiped.atomic import atomic_write_json

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    path = atomic_write_json(tmp_path / "a.json", {"a": 1})
    assert os.stat(path).st_mode & 0o777 == os.stat(plain).st_mode & 0o777


def test_plots_leave_a_notebook_kernels_backend_alone(monkeypatch):
    """Outside Jupyter the figures use Agg (files only); inside a kernel the
    kernel's backend stays, so that notebooks show them."""
    import sys

    import matplotlib

    from jaxbiped import plots

    before = matplotlib.get_backend()
    try:
        matplotlib.use("svg")
        monkeypatch.setitem(sys.modules, "ipykernel", object())
        plots.pyplot()
        assert matplotlib.get_backend() == "svg"
        monkeypatch.delitem(sys.modules, "ipykernel")
        plots.pyplot()
        assert matplotlib.get_backend().lower() == "agg"
    finally:
        matplotlib.use(before)
