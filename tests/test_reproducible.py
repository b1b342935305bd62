"""Reproducible mode (jaxbiped.reproducible): the same bits under the settings
other x86 CPUs would give, emulated on this one by XLA:CPU instruction-set
caps, OpenBLAS kernel choices and a one-core affinity, each in a fresh
process (XLA and OpenBLAS read their settings once)."""

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from jaxbiped import reproducible

ROOT = Path(__file__).resolve().parents[1]


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


FLAGS = _cpu_flags()

#: emulated machines this CPU can stand in for: name -> (environment, cores)
MACHINES = {"host": ({}, None)}
if "avx2" in FLAGS and "fma" in FLAGS:
    MACHINES["avx2"] = (
        {"XLA_FLAGS": "--xla_cpu_max_isa=AVX2", "OPENBLAS_CORETYPE": "Haswell"},
        None,
    )
if "avx" in FLAGS:
    # a CPU without FMA: glibc's math functions without their FMA builds too
    MACHINES["avx"] = (
        {
            "XLA_FLAGS": "--xla_cpu_max_isa=AVX",
            "OPENBLAS_CORETYPE": "Sandybridge",
            "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA",
        },
        None,
    )
if hasattr(os, "sched_getaffinity") and len(os.sched_getaffinity(0)) >= 2:
    MACHINES["host_1_core"] = ({}, 1)
VARIABLES = ("XLA_FLAGS", "GLIBC_TUNABLES", "OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")

# Float64 results whose bits depend on the machine: a * b + c (one rounding
# with FMA, two without), a 64 x 64 matrix-vector product (its additions in
# an order set by the vector width), exp (XLA's polynomial, FMA again), sin
# (glibc's, an FMA build on FMA CPUs) and a Cholesky factorisation
# (OpenBLAS's kernels).
PROBE = """
import hashlib
import jax, jax.numpy as jnp, numpy as np
import jaxbiped
from jaxbiped import reproducible
rng = np.random.default_rng(0)
a, b, c = (rng.standard_normal(512) for _ in range(3))
M = rng.standard_normal((64, 64))
S = rng.standard_normal((8, 40, 40))
S = S @ S.transpose(0, 2, 1) + 40 * np.eye(40)
f = jax.jit(lambda a, b, c, M, S: (a * b + c, M @ a[:64], jnp.exp(a), jnp.sin(8 * a), jnp.linalg.cholesky(S)))
h = hashlib.sha256()
for y in f(a, b, c, M, S):
    h.update(np.asarray(y).tobytes())
print(reproducible.mode(), h.hexdigest())
"""


def _run(code, env_extra=None, reproducible_mode=False, cores=None):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", *reproducible.ENVIRONMENT)}
    env.update(env_extra or {})
    if reproducible_mode:
        env.update(reproducible.environment(env))
    if cores is not None:
        # the child pins itself first thing: a preexec_fn would run Python in a
        # fork of this (JAX-threaded) process
        cpus = sorted(os.sched_getaffinity(0))[:cores]
        code = f"import os; os.sched_setaffinity(0, {cpus!r})\n" + code

    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        timeout=600,
    )


def _probe(machine, reproducible_mode):
    env, cores = MACHINES[machine]
    r = _run(PROBE, env, reproducible_mode, cores)
    assert r.returncode == 0, r.stderr[-2000:]
    mode, digest = r.stdout.split()[-2:]
    assert mode == ("reproducible" if reproducible_mode else "default")
    return digest


@pytest.mark.skipif(len(MACHINES) < 2, reason="this CPU emulates no second machine")
def test_reproducible_mode_gives_the_same_bits_on_every_emulated_machine():
    digests = {m: _probe(m, True) for m in MACHINES}
    assert len(set(digests.values())) == 1, digests


@pytest.mark.skipif("avx2" not in MACHINES, reason="needs a CPU with AVX2 and FMA")
def test_default_numerics_differ_on_the_emulated_machines():
    """What the test above guards against: without the mode the same program
    gives other bits under another machine's settings."""
    digests = {m: _probe(m, False) for m in ("host", "avx2", "avx") if m in MACHINES}
    assert len(set(digests.values())) > 1, digests


def test_environment_appends_the_settings_so_they_win():
    env = {
        "XLA_FLAGS": "--xla_cpu_max_isa=AVX512 --xla_cpu_enable_fast_math=true",
        "GLIBC_TUNABLES": "glibc.malloc.arena_max=2:glibc.cpu.hwcaps=-AVX512F",
    }
    assert reproducible.mode(env) == "default"
    new = reproducible.environment(env)
    assert new["XLA_FLAGS"].startswith(env["XLA_FLAGS"] + " ")
    assert new["GLIBC_TUNABLES"] == "glibc.malloc.arena_max=2:glibc.cpu.hwcaps=-AVX512F,-FMA,-FMA4"
    assert all(new[k] == v for k, v in reproducible.ENVIRONMENT.items())
    assert reproducible.mode({**env, **new}) == "reproducible"
    # a flag set again after the mode's overrides it: no longer the mode
    later = {**new, "XLA_FLAGS": new["XLA_FLAGS"] + " --xla_cpu_max_isa=AVX2"}
    assert reproducible.mode(later) == "default"
    assert reproducible.mode({**new, "OPENBLAS_CORETYPE": "Haswell"}) == "default"
    assert reproducible.mode({**new, "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-FMA"}) == "default"
    assert reproducible.mode({}) == "default"


def test_shell_exports_give_the_mode():
    r = _run("import runpy; runpy.run_module('jaxbiped.reproducible', run_name='__main__')")
    assert r.returncode == 0, r.stderr[-2000:]
    env = {}
    for line in r.stdout.splitlines():
        word, assignment = shlex.split(line)
        assert word == "export"
        k, _, v = assignment.partition("=")
        env[k] = v
    assert reproducible.mode(env) == "reproducible"


def test_apply_restarts_the_process_in_the_mode():
    code = (
        "import os, sys, jax, jaxbiped\n"
        "from jaxbiped import reproducible\n"
        "print('start', reproducible.mode(), flush=True)\n"
        "reproducible.apply()\n"
        "print('after', reproducible.mode(), reproducible.contracts_fma(), "
        "os.environ['OPENBLAS_CORETYPE'])\n"
    )
    r = _run(code)
    assert r.returncode == 0, r.stderr[-2000:]
    core = reproducible.ENVIRONMENT["OPENBLAS_CORETYPE"]
    # the script runs twice: up to apply() as started, then all of it in the mode
    expected = ["start", "default", "start", "reproducible", "after", "reproducible", "False", core]
    assert r.stdout.split() == expected


def test_apply_without_restart_raises_and_leaves_the_default():
    code = (
        "import jaxbiped\n"
        "from jaxbiped import reproducible\n"
        "try:\n"
        "    reproducible.apply(restart=False)\n"
        "except RuntimeError as e:\n"
        "    print('raised', 'not started in reproducible mode' in str(e), reproducible.mode())\n"
    )
    r = _run(code)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["raised", "True", "default"]


@pytest.mark.skipif("fma" not in FLAGS, reason="the check sees FMA contraction only")
def test_apply_raises_when_the_backend_took_other_flags():
    """Started in the mode, but XLA_FLAGS changed before JAX's backend started:
    the probe sees the FMA contraction."""
    code = (
        "import os, jax.numpy as jnp, jaxbiped\n"
        "from jaxbiped import reproducible\n"
        "os.environ['XLA_FLAGS'] = '--xla_cpu_max_isa=AVX2'\n"
        "jnp.ones(3).block_until_ready()\n"
        "try:\n"
        "    reproducible.apply()\n"
        "except RuntimeError as e:\n"
        "    print('raised', 'FMA' in str(e))\n"
    )
    r = _run(code, reproducible.environment({}))
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["raised", "True"]


def test_cli_option_applies_the_mode_before_anything_compiles():
    """`jaxbiped --reproducible` restarts into the mode from main(), before the
    command runs; apply's own check would raise if XLA ignored the flags."""
    code = (
        "import sys, jaxbiped.cli, jaxbiped.reproducible as r\n"
        "rc = jaxbiped.cli.main(['--reproducible', 'model', '--json'])\n"
        "print(rc, r.mode(), r.contracts_fma())\n"
    )
    r = _run(code)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split()[-3:] == ["0", "reproducible", "False"]


def test_benchmark_metadata_records_the_numerics():
    sys.path.insert(0, str(ROOT))
    from benchmarks import metadata

    meta = metadata.collect(True, {})
    assert meta["numerics"] == reproducible.mode()
    assert meta["numerics"] in ("default", "reproducible")
