"""Reproducible mode: the settings under which a CPU computation gives the
same bits on every x86-64 CPU with AVX (docs/reproducibility.md).

By default four things follow the machine, and each changes the round-off
of the gait solve enough to send the interior-point iterations down another
path, often to another local optimum:

- XLA:CPU compiles for the host: it contracts ``a * b + c`` into one fused
  multiply-add (one rounding instead of two) where the CPU has FMA, its
  vectorised loops (matrix-vector products, reductions) add in an order set
  by the vector registers, and LLVM tunes the code for the CPU model;
- float64 ``sin``, ``cos``, ``log``, ``pow`` and ``atan2`` are the C
  library's (glibc), which runs an FMA build of them where the CPU has FMA;
- the LAPACK behind `jnp.linalg` on CPU (Cholesky, triangular solves) is
  SciPy's OpenBLAS, which picks its kernels for the CPU it detects;
- the number of threads, which sets how a library may split a product.

The mode pins each of them (`XLA_FLAGS`, `ENVIRONMENT`). glibc and OpenBLAS
read their settings when the process starts or the library loads, XLA when
its CPU backend starts, so the mode belongs to a process from its start:
`apply` restarts the program with the settings when it was started without
them. Results are then equal bit for bit for the same versions of jax,
jaxlib, SciPy, glibc and jaxbiped on x86-64 CPUs with AVX (Linux); not
across versions, nor between x86 and ARM.
"""

from __future__ import annotations

import os
import shlex
import sys
from collections.abc import Mapping

__all__ = [
    "ENVIRONMENT",
    "GLIBC_HWCAPS",
    "XLA_FLAGS",
    "apply",
    "contracts_fma",
    "environment",
    "mode",
    "start_environment",
]

#: XLA flags of the mode, name -> value; appended to ``XLA_FLAGS``, where the
#: last occurrence of a flag wins.
XLA_FLAGS: dict[str, str] = {
    # Generate code for the AVX instruction set, tuned for the first CPU that
    # had it ("sandybridge"), whatever the host: 256-bit vectors, so the same
    # order of additions, and no FMA (AVX has none), so no contraction of
    # a * b + c into one rounding. Capping at AVX2 or AVX512 would keep FMA.
    "xla_cpu_max_isa": "AVX",
    # Pinned so that a user's XLA_FLAGS cannot switch it on: fast math lets
    # LLVM reassociate sums, whose order then follows the vector width.
    "xla_cpu_enable_fast_math": "false",
    # Eigen's products (XLA's larger dots) in one thread: with a thread pool
    # they round according to their split among the threads (the gait's bits
    # change with this flag alone).
    "xla_cpu_multi_thread_eigen": "false",
}

#: CPU features glibc must not use for its math functions (tunable
#: ``glibc.cpu.hwcaps``): their FMA builds round differently.
GLIBC_HWCAPS: tuple[str, ...] = ("-FMA", "-FMA4")

#: Environment variables of the mode besides ``XLA_FLAGS`` and
#: ``GLIBC_TUNABLES``: SciPy's OpenBLAS (the LAPACK of `jnp.linalg` on CPU)
#: reads them once, when it is loaded.
ENVIRONMENT: dict[str, str] = {
    # the AVX kernels without FMA, instead of the ones chosen for the host
    "OPENBLAS_CORETYPE": "Sandybridge",
    # one thread, so no split that depends on the core count (a guard: the
    # gait's small factorisations gave the same bits either way)
    "OPENBLAS_NUM_THREADS": "1",
}

_HWCAPS = "glibc.cpu.hwcaps"
_RESTARTED = "JAXBIPED_REPRODUCIBLE_RESTARTED"


def _last_values(xla_flags: str) -> dict[str, str]:
    """``--name=value`` flags of an XLA_FLAGS string -> {name: last value}."""
    out = {}
    for token in xla_flags.split():
        name, _, value = token.lstrip("-").partition("=")
        out[name] = value if value else "true"
    return out


def _tunables(text: str) -> list[tuple[str, str]]:
    """``a=1:b=2`` -> [("a", "1"), ("b", "2")]."""
    return [tuple(t.partition("=")[::2]) for t in text.split(":") if t]


def _with_hwcaps(text: str) -> str:
    """GLIBC_TUNABLES `text` with `GLIBC_HWCAPS` added to its hwcaps list."""
    items = _tunables(text)
    caps = [c for name, v in items if name == _HWCAPS for c in v.split(",") if c]
    caps += [c for c in GLIBC_HWCAPS if c not in caps]
    rest = [f"{name}={v}" for name, v in items if name != _HWCAPS]
    return ":".join([*rest, f"{_HWCAPS}={','.join(caps)}"])


def environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """The variables to set for the mode, given the environment `env`
    (default: this process's): its ``XLA_FLAGS`` with the mode's flags
    appended (they win over earlier ones), its ``GLIBC_TUNABLES`` with
    `GLIBC_HWCAPS` added, and `ENVIRONMENT`."""
    env = os.environ if env is None else env
    ours = " ".join(f"--{k}={v}" for k, v in XLA_FLAGS.items())
    before = env.get("XLA_FLAGS", "").strip()
    return {
        "XLA_FLAGS": f"{before} {ours}".strip(),
        "GLIBC_TUNABLES": _with_hwcaps(env.get("GLIBC_TUNABLES", "")),
        **ENVIRONMENT,
    }


def start_environment() -> dict[str, str]:
    """The environment this process started with (Linux: /proc/self/environ;
    elsewhere `os.environ`): what glibc and a library loaded early read."""
    try:
        with open("/proc/self/environ", "rb") as f:
            raw = f.read()
    except OSError:
        return dict(os.environ)
    out = {}
    for item in raw.split(b"\0"):
        k, sep, v = item.partition(b"=")
        if sep:
            out[os.fsdecode(k)] = os.fsdecode(v)
    return out


def mode(env: Mapping[str, str] | None = None) -> str:
    """``"reproducible"`` when `env` holds the mode's settings, else
    ``"default"``. `env` defaults to `start_environment()`: the variables
    this process started with, which are the ones in effect."""
    env = start_environment() if env is None else env
    flags = _last_values(env.get("XLA_FLAGS", ""))
    same_flags = all(flags.get(k, "").lower() == v.lower() for k, v in XLA_FLAGS.items())
    same_env = all(env.get(k) == v for k, v in ENVIRONMENT.items())
    hwcaps = [v for name, v in _tunables(env.get("GLIBC_TUNABLES", "")) if name == _HWCAPS]
    same_glibc = bool(hwcaps) and set(GLIBC_HWCAPS) <= set(hwcaps[-1].split(","))
    return "reproducible" if same_flags and same_env and same_glibc else "default"


def contracts_fma() -> bool:
    """Whether XLA:CPU in this process compiles ``a * b + c`` with one
    rounding (a fused multiply-add), which the mode rules out. Starts JAX's
    CPU backend if it has not started."""
    import jax
    import numpy as np

    rng = np.random.default_rng(0)
    a, b, c = (rng.standard_normal(256).astype(np.float32) for _ in range(3))
    cpu = jax.devices("cpu")[0]
    y = jax.jit(lambda a, b, c: a * b + c)(*(jax.device_put(v, cpu) for v in (a, b, c)))
    return bool(np.any(np.asarray(y) != a * b + c))


def _restartable() -> bool:
    # an interactive session or a notebook kernel would lose its state
    interactive = hasattr(sys, "ps1") or sys.flags.interactive or "ipykernel" in sys.modules
    return bool(getattr(sys, "orig_argv", None)) and not interactive


def apply(*, restart: bool = True) -> None:
    """Run this process in the reproducible mode. Call it first thing in a
    script (importing jax or jaxbiped before is fine).

    When the process was started without the mode's variables, `apply`
    starts the same command line again in its place (`os.execve`) with the
    variables of `environment()`; nothing the script did before survives.
    With ``restart=False``, or in an interactive session, it raises instead:
    start Python with the variables, e.g. ``eval "$(python -m
    jaxbiped.reproducible)"`` in the shell. Once the mode is in effect it
    compiles one tiny probe to check that XLA honours the flags (a check
    only a CPU with FMA can make; elsewhere it passes).

    Raises:
        RuntimeError: the process cannot be restarted in the mode, or JAX's
            CPU backend did not take the flags (the probe contracted an FMA).
    """
    if mode() != "reproducible":
        if os.environ.get(_RESTARTED) or not (restart and _restartable()):
            raise RuntimeError(
                "this process was not started in reproducible mode: glibc, OpenBLAS and XLA "
                "read their settings when it starts; start Python with the variables of "
                "jaxbiped.reproducible.environment(), e.g. "
                '`eval "$(python -m jaxbiped.reproducible)"` in the shell'
            )
        sys.stdout.flush()
        sys.stderr.flush()
        # the marker stops a second restart should the mode still not be seen
        env = {**os.environ, **environment(), _RESTARTED: "1"}
        os.execve(sys.executable, sys.orig_argv, env)
    if contracts_fma():
        raise RuntimeError(
            "reproducible mode: XLA's CPU backend contracts a * b + c into an FMA; the "
            "backend started with other XLA_FLAGS than this process's start environment"
        )


if __name__ == "__main__":
    # `eval "$(python -m jaxbiped.reproducible)"`: the mode for every later
    # command of the shell (benchmarks, notebooks, the test suite)
    for key, value in environment().items():
        print(f"export {key}={shlex.quote(value)}")
