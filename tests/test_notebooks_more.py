"""The notebooks that `test_notebooks.py` leaves to this file."""

import pytest
from test_notebooks import HERE, NOTEBOOKS, check_notebook

REST = [p for p in NOTEBOOKS if p not in HERE]


@pytest.mark.slow
@pytest.mark.parametrize("path", REST, ids=[p.stem for p in REST])
def test_notebook_runs(path):
    check_notebook(path)
