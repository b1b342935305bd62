"""The Status enumeration and the names kept for it."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped import nlp
from jaxbiped.nlp import STATUS_NAMES, Status, minimize, status_name

CODES = {
    "RUNNING": -1,
    "CONVERGED": 0,
    "MAX_ITERATIONS": 1,
    "INFEASIBLE": 2,
    "NONFINITE": 3,
    "LINE_SEARCH_FAILED": 4,
    "RESTORATION_FAILED": 5,
    "LINEAR_SOLVER_FAILED": 6,
    "DIVERGING": 7,
    "ACCEPTABLE": 8,
}


def test_codes_are_unchanged():
    assert {s.name: int(s) for s in Status} == CODES
    for name, code in CODES.items():
        if name != "RUNNING":
            assert getattr(nlp, name) == code  # the module-level names


def test_names_and_messages():
    assert STATUS_NAMES == {code: name.lower() for name, code in CODES.items()}
    messages = [s.message for s in Status]
    assert all(isinstance(m, str) and m for m in messages)
    assert len(set(messages)) == len(messages)
    assert Status(2).label == "infeasible" and "infeasib" in Status(2).message
    assert status_name(Status.DIVERGING) == "diverging"
    assert status_name(np.array([[0, 7]])) == [["converged", "diverging"]]
    assert status_name(42) == "unknown(42)"


def test_result_status_compares_with_the_enumeration():
    res = minimize(lambda x: jnp.sum((x - 2.0) ** 2), jnp.zeros(2))
    assert int(res.status) == Status.CONVERGED
    assert bool(res.status == Status.CONVERGED) and res.status_name == "converged"
    assert Status(int(res.status)) is Status.CONVERGED


@pytest.mark.parametrize("code", [c for c in CODES.values()])
def test_round_trip(code):
    assert Status(code).label == status_name(code)
