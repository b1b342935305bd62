"""Every notebook in notebooks/ runs top to bottom (nbclient), so the examples cannot rot."""

from pathlib import Path

import pytest

nbclient = pytest.importorskip(
    "nbclient", reason="nbclient is not installed (pip install -e '.[dev]')"
)
nbformat = pytest.importorskip(
    "nbformat", reason="nbformat is not installed (pip install -e '.[dev]')"
)

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
#: the notebooks run here; the others in `test_notebooks_more.py`: two files,
#: so that pytest-xdist (``--dist loadfile``) gives them to two workers (the
#: four take about six minutes one after another)
HERE = NOTEBOOKS[::2]


def check_notebook(path):
    """Execute the notebook at `path` top to bottom; no cell may fail."""
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    )
    client.execute()  # raises CellExecutionError naming the failing cell
    errors = [
        o
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
        if o.get("output_type") == "error"
    ]
    assert not errors


@pytest.mark.slow
@pytest.mark.parametrize("path", HERE, ids=[p.stem for p in HERE])
def test_notebook_runs(path):
    check_notebook(path)
