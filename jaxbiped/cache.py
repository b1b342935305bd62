"""JAX's persistent compilation cache, switched on explicitly.

The gait stage solve takes tens of seconds to compile on a small CPU
(docs/design.md, "What an iteration and a compilation cost"); with the cache
on, a later process loads the compiled program from disk instead (the
set-5 solve: 4.5 s, tracing and lowering included, against 30 s).
The CLI turns it on for every command; Python users call
`enable_compilation_cache` once, e.g. at the top of a notebook. It is not
done at import, since it changes a process-wide JAX setting.
"""

from __future__ import annotations

import os
from pathlib import Path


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
