"""Named scopes for the solver's parts.

``@part(name)`` runs a function inside ``jax.named_scope(name)``. The name
only labels the operations' metadata (``op_name``), which profiles
(`jax.profiler`) and `benchmarks/compile_anatomy.py` read: the compiled
program, its round-off and its persistent-cache key are the same without it
(JAX strips locations, where the names live, from the key).
"""

from __future__ import annotations

import functools

import jax

#: The names `part` accepts, for tools that group operations by part (some
#: decorated functions are nested in others and exist only while the solver
#: traces, so the list is fixed here rather than collected).
PARTS = frozenset(
    {
        "iterate",
        "scaling",
        "gradient",
        "jacobian",
        "hessian",  # derivatives at an iterate
        "direction",
        "inertia_correction",
        "kkt_factor",  # the Newton step's factorisation
        "kkt_solve",
        "gmres",
        "condensed_solve",  # and solve
        "line_search",
        "trial_point",
        "accept_step",
        "restoration_step",
        "multiplier_estimate",
    }
)


def part(name: str):
    """Decorator: trace the function inside ``jax.named_scope(name)``."""
    if name not in PARTS:
        raise ValueError(f"part name must be one of {sorted(PARTS)}, got {name!r}")

    def decorate(fn):
        @functools.wraps(fn)
        def scoped(*args, **kwargs):
            with jax.named_scope(name):
                return fn(*args, **kwargs)

        return scoped

    return decorate
