"""The abstract bases of the KKT solver and derivative strategies."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped.nlp import (
    AbstractDerivatives,
    AbstractKKTSolver,
    DenseDerivatives,
    DenseKKTSolver,
    SolverOptions,
)
from jaxbiped.nlp.structured import StructuredDerivatives, StructuredKKTSolver


def test_concrete_strategies_subclass_the_bases():
    assert issubclass(DenseKKTSolver, AbstractKKTSolver)
    assert issubclass(StructuredKKTSolver, AbstractKKTSolver)
    assert issubclass(DenseDerivatives, AbstractDerivatives)
    assert issubclass(StructuredDerivatives, AbstractDerivatives)


def test_bases_cannot_be_instantiated():
    with pytest.raises(TypeError):
        AbstractKKTSolver()
    with pytest.raises(TypeError):
        AbstractDerivatives()


def test_a_subclass_must_implement_every_abstract_method():
    class FactorOnly(AbstractKKTSolver):
        def factor(self, H, J, sigma, delta_w, delta_c):
            return None, True

    with pytest.raises(TypeError, match="solve"):
        FactorOnly()


def test_a_minimal_solver_plugs_in():
    class Diagonal(AbstractKKTSolver):
        """Solves only with J = 0 rows: a diagonal H + sigma + delta_w."""

        def factor(self, H, J, sigma, delta_w, delta_c):
            d = jnp.diag(H) + sigma + delta_w
            return (d, delta_c), jnp.all(d > 0)

        def solve(self, fac, r_x, r_c):
            d, dc = fac
            return r_x / d, -r_c / dc

    (dx, dy), ok = Diagonal().factor_and_solve(
        jnp.eye(2) * 2.0, jnp.zeros((1, 2)), jnp.zeros(2), 0.0, 0.5, jnp.ones(2), jnp.ones(1)
    )
    assert bool(ok)
    np.testing.assert_allclose(dx, [0.5, 0.5])
    np.testing.assert_allclose(dy, [-2.0])


def test_options_reject_other_objects():
    with pytest.raises(ValueError, match="kkt_solver"):
        SolverOptions(kkt_solver=object())
    with pytest.raises(ValueError, match="derivatives"):
        SolverOptions(derivatives="dense")


def test_strategies_are_hashable_configuration():
    # static jit arguments: equal configurations compare and hash equal
    assert DenseKKTSolver() == DenseKKTSolver()
    assert hash(DenseKKTSolver(refinement_steps=2)) == hash(DenseKKTSolver(refinement_steps=2))
    assert DenseKKTSolver(refinement_steps=2) != DenseKKTSolver()
    assert StructuredKKTSolver(krylov_steps=5) == StructuredKKTSolver(krylov_steps=5)
    assert SolverOptions() == SolverOptions() and hash(SolverOptions()) == hash(SolverOptions())
    assert repr(StructuredKKTSolver()) == (
        "StructuredKKTSolver(refinement_steps=3, refinement_tol=1e-12, krylov_steps=0, "
        "precond_delta_c=1e-08, krylov_tol=0.0, elimination='sequential')"
    )
    d = dataclasses.replace(StructuredKKTSolver(), krylov_steps=4)
    assert d.krylov_steps == 4
