"""Every public name imports from where the docs say it lives."""

import os
import subprocess
import sys

import pytest

import jaxbiped
from jaxbiped import model

MODEL_API = ["BipedParams", "paper_params", "from_masses", "mass_matrix", "coriolis_matrix",
             "gravity_vector", "input_matrix", "forward_dynamics", "kinetic_energy",
             "potential_energy", "angular_momentum", "impact_map", "impact", "stance_force",
             "joint_positions", "com_position", "point_jacobian", "swing_foot_position"]
TOP_API = ["optimize", "GaitSpec", "GaitSolution", "Trajectory", "default_guess", "minimize",
           "SolverOptions", "simulate_step", "walk", "PFL", "TVLQR", "Reference", "fixed_point",
           "PoincareResult", "SimOptions", "StepResult", "BipedParams", "paper_params", "from_masses",
           "enable_compilation_cache"]


def test_public_names():
    for name in MODEL_API:
        assert callable(getattr(model, name)) or isinstance(getattr(model, name), type), name
    for name in TOP_API:
        assert hasattr(jaxbiped, name), name
    assert jaxbiped.__version__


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
        "print(len(hits))\n")
    runs = [subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                           text=True, check=True, env=dict(os.environ)) for _ in range(2)]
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
