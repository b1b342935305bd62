"""JAX's persistent compilation cache, switched on explicitly, and the
gait problem's sparsity patterns kept beside it.

The gait stage solve takes tens of seconds to compile on a small CPU
(docs/solver.md, "Compile cost"); with the cache
on, a later process loads the compiled program from disk instead (the
set-5 stage solve: 3.3 s, tracing and lowering included, against 20 s;
`benchmarks/first_process.py`).
The CLI turns it on for every command; Python users call
`enable_compilation_cache` once, e.g. at the top of a notebook. It is not
done at import, since it changes a process-wide JAX setting.

Before its first solve a process also detects the sparsity of the gait
problem's derivatives (dense probes of the Jacobian and the Hessian, about
14 s on a 2-core CPU). Whenever JAX's cache directory is set, by
`enable_compilation_cache` or otherwise, `cached_sparsity` keeps the
patterns found in its subfolder ``jaxbiped-sparsity``, keyed by jaxbiped's
own source code and the JAX version, so a later process reads them instead.

Compiled programs are also kept in memory, by `ProgramCache`: a bounded
least-recently-used store, since each program holds its machine code in the
process (see `ProgramCache`). `clear_caches` drops them all.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import os
import weakref
import zipfile
from pathlib import Path

# every live ProgramCache, so that clear_caches reaches them all
_PROGRAM_CACHES: weakref.WeakSet = weakref.WeakSet()


class ProgramCache:
    """Compiled programs of this process by key, at most `maxsize` of them;
    the least recently used is dropped first.

    Bounded because a compiled XLA:CPU program keeps its machine code in
    memory mappings of the process, about three per kernel (the gait stage
    solve has ~900 kernels, ~2,700 mappings), and Linux aborts a process that
    reaches ``vm.max_map_count`` mappings (65,530 by default): a test worker
    that kept every program it had compiled or loaded died that way
    ("Fatal Python error: Aborted").
    """

    def __init__(self, maxsize: int):
        if not (isinstance(maxsize, int) and maxsize >= 1):
            raise ValueError(f"maxsize must be an int >= 1, got {maxsize!r}")
        self.maxsize = maxsize
        self._items: collections.OrderedDict = collections.OrderedDict()
        _PROGRAM_CACHES.add(self)

    def get(self, key):
        """The program stored under `key` (now the most recently used), or None."""
        if key not in self._items:
            return None
        self._items.move_to_end(key)
        return self._items[key]

    def put(self, key, program):
        self._items[key] = program
        self._items.move_to_end(key)
        while len(self._items) > self.maxsize:
            self._items.popitem(last=False)

    def __contains__(self, key):
        return key in self._items

    def __len__(self):
        return len(self._items)

    def clear(self):
        self._items.clear()


def clear_caches() -> None:
    """Drop every compiled program this process holds, jaxbiped's (stage
    solves, batched solves) and JAX's own (`jax.clear_caches`), and with
    them their machine code. Later calls compile again, or load from the
    persistent cache when it is on. Sparsity patterns are kept."""
    import jax

    for c in _PROGRAM_CACHES:
        c.clear()
    jax.clear_caches()


def default_cache_dir() -> Path:
    """``$JAXBIPED_CACHE_DIR``, else ``~/.cache/jaxbiped/xla``."""
    env = os.environ.get("JAXBIPED_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "jaxbiped" / "xla"


def enable_compilation_cache(path=None, *, min_compile_seconds: float = 0.5) -> Path:
    """Store every program that took at least `min_compile_seconds` (s) to
    compile under `path` (default `default_cache_dir()`), and load it from
    there in later processes. Returns the directory used.

    The cache is keyed by the program, the JAX/XLA version and the machine,
    so a stale entry is never used; deleting the directory is always safe.
    """
    import jax

    path = default_cache_dir() if path is None else Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"path must be a directory, got the file {path}")
    if not (isinstance(min_compile_seconds, (int, float)) and min_compile_seconds >= 0):
        raise ValueError(f"min_compile_seconds must be a number >= 0, got {min_compile_seconds!r}")
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_seconds))
    return path


def local_cache_dir() -> str | None:
    """This process's persistent compilation cache folder, or None when none is
    on or it is not a local path (a ``gs://`` cache)."""
    import jax

    d = jax.config.jax_compilation_cache_dir
    return str(d) if d and "://" not in str(d) else None


def join_cache(path: str | None) -> None:
    """In a worker process: use `path` (a client's `local_cache_dir`) as the
    persistent compilation cache, when the folder exists here (a shared
    filesystem) and this process has no cache of its own."""
    import jax

    if path and Path(path).is_dir() and not jax.config.jax_compilation_cache_dir:
        enable_compilation_cache(path)


@functools.lru_cache(maxsize=1)
def _source_fingerprint() -> str:
    """sha256 of jaxbiped's source files and the JAX version: a pattern on
    disk is only reused by the code that found it."""
    import jax

    root = Path(__file__).resolve().parent
    h = hashlib.sha256(jax.__version__.encode())
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def sparsity_cache_dir() -> Path | None:
    """``<JAX's cache directory>/jaxbiped-sparsity``, or None when JAX has no
    local cache directory (then patterns are not kept)."""
    d = local_cache_dir()
    return None if d is None else Path(d) / "jaxbiped-sparsity"


def cached_sparsity(name: str, detect, *, n: int):
    """The `jaxbiped.nlp.SparsityPattern` of problem `name` (a string
    that determines the problem together with jaxbiped's code), from disk if
    an earlier process found it, else ``detect()``, which is then stored
    (atomically). `n`: the number of variables, checked on reading. A file
    that cannot be read or does not fit is detected again and replaced."""
    import numpy as np

    from .atomic import atomic_savez
    from .nlp.structured import SparsityPattern

    d = sparsity_cache_dir()
    if d is None:
        return detect()
    path = d / (hashlib.sha256((_source_fingerprint() + name).encode()).hexdigest()[:32] + ".npz")
    try:
        # our own handle: np.load leaves its file open when the archive is corrupt
        with open(path, "rb") as fh, np.load(fh) as z:
            jac, hess = z["jac"], z["hess"]
            m_eq, m_in = int(z["m_eq"]), int(z["m_in"])
        if (
            jac.dtype == bool
            and hess.dtype == bool
            and hess.shape == (n, n)
            and jac.shape == (m_eq + m_in, n)
        ):
            return SparsityPattern(jac=jac, hess=hess, m_eq=m_eq, m_in=m_in)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):  # absent or unreadable
        pass
    pattern = detect()
    try:
        atomic_savez(
            path,
            jac=np.asarray(pattern.jac, bool),
            hess=np.asarray(pattern.hess, bool),
            m_eq=pattern.m_eq,
            m_in=pattern.m_in,
            name=name,
        )
    except OSError:  # a read-only cache: detect again next time
        pass
    return pattern
