"""Every tutorial notebook in ``notebooks/`` runs top to bottom without a cell error, in the quick
mode of its first cell (``QUAD_DRAKE_QUICK=1``: smaller grids and fewer runs, every cell still runs)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))


@pytest.fixture(scope="module")
def kernel_env(tmp_path_factory):
    """A ``python3`` kernel that runs *this* interpreter, with a headless matplotlib backend.

    jupyter_client launches a kernelspec whose argv starts with ``python`` using
    ``sys.executable``, so the venv's own ``share/jupyter/kernels/python3`` (installed with
    ipykernel) already runs this interpreter. If no ``python3`` spec is visible at all, install
    ipykernel's spec into a temporary prefix and put it on JUPYTER_PATH.
    """
    from jupyter_client.kernelspec import find_kernel_specs

    saved = {name: os.environ.get(name) for name in ("MPLBACKEND", "JUPYTER_PATH", "QUAD_DRAKE_QUICK")}
    os.environ["MPLBACKEND"] = "Agg"
    os.environ["QUAD_DRAKE_QUICK"] = "1"
    if "python3" not in find_kernel_specs():
        from ipykernel.kernelspec import install

        prefix = tmp_path_factory.mktemp("kernel")
        install(prefix=str(prefix), kernel_name="python3")
        share = str(prefix / "share" / "jupyter")
        os.environ["JUPYTER_PATH"] = os.pathsep.join(filter(None, [share, saved["JUPYTER_PATH"]]))
        assert "python3" in find_kernel_specs(), "could not install a python3 kernelspec"
    yield
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


def test_notebooks_exist():
    assert NOTEBOOKS, f"no notebooks in {NOTEBOOKS_DIR}"


def test_notebooks_are_stored_without_outputs():
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        dirty = [i for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count)]
        assert not dirty, f"{path.name}: code cells {dirty} have stored outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path, kernel_env):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS_DIR)}}
    )
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as err:  # names the cell and the traceback
        pytest.fail(f"{path.name}: {err}", pytrace=False)


def test_kernel_runs_this_environment(kernel_env):
    """The ``python3`` kernel is this venv's interpreter, not some other Python on PATH."""
    probe = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("import sys; print(sys.prefix)")])
    nbclient.NotebookClient(probe, timeout=60, kernel_name="python3").execute()
    assert probe.cells[0].outputs[0]["text"].strip() == sys.prefix
