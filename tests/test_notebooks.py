"""Every notebook in notebooks/ runs top to bottom (nbclient, the venv's python3 kernel);
a failing cell fails the test. The stored .ipynb files have the cells
notebooks/build_notebooks.py writes and are stored executed: every code cell ran, without
errors, and each notebook shows a figure (`make notebooks` re-executes them)."""

import importlib.util
import os
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbclient.exceptions import CellExecutionError

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
CELL_TIMEOUT = 240  # s per cell


def _builder():
    spec = importlib.util.spec_from_file_location("build_notebooks",
                                                  NOTEBOOKS / "build_notebooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


NAMES = sorted(_builder().NOTEBOOKS)


def test_the_four_notebooks_exist_and_match_their_builder():
    assert NAMES == [
        "01_simulate_and_visualize.ipynb",
        "02_forward_model.ipynb",
        "03_gp_q_learning.ipynb",
        "04_hardware_runner.ipynb",
    ]
    builder = _builder()
    for name in NAMES:
        on_disk = nbformat.read(NOTEBOOKS / name, as_version=4)
        built = builder.nb(builder.NOTEBOOKS[name])
        assert [c.source for c in on_disk.cells] == [c.source for c in built.cells], (
            f"{name} differs from notebooks/build_notebooks.py: rerun it"
        )


def _images(book) -> list:
    return [o for c in book.cells if c.cell_type == "code" for o in c.get("outputs", [])
            if "image/png" in o.get("data", {})]


@pytest.mark.parametrize("name", NAMES)
def test_stored_notebook_is_executed_with_its_outputs(name):
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    code = [c for c in book.cells if c.cell_type == "code"]
    not_run = [i for i, c in enumerate(code) if c.get("execution_count") is None]
    assert not not_run, f"{name}: code cells {not_run} were not executed: run `make notebooks`"
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), (
        f"{name}: cells not executed top to bottom in one kernel: run `make notebooks`")
    errors = [o for c in code for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, f"{name}: stored with an error output"
    assert _images(book), f"{name}: stored without a figure"


def test_an_unexecuted_notebook_is_caught():
    """The stored-output check can fail: the builder's unexecuted notebook has none."""
    builder = _builder()
    book = builder.nb(builder.NOTEBOOKS[NAMES[0]])
    assert all(c.get("execution_count") is None for c in book.cells if c.cell_type == "code")
    assert not _images(book)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, monkeypatch):
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "lcm:meshcat")
    # the kernel is the python3 of this interpreter's environment (the venv)
    monkeypatch.setenv("PATH", str(Path(sys.executable).parent) + os.pathsep
                       + os.environ.get("PATH", ""))
    book = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = NotebookClient(book, timeout=CELL_TIMEOUT, kernel_name="python3",
                            resources={"metadata": {"path": str(NOTEBOOKS)}})
    try:
        client.execute()
    except CellExecutionError as err:
        pytest.fail(f"{name}: a cell failed:\n{str(err)[-3000:]}")
    errors = [o for c in book.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert _images(book), f"{name} shows no figure"
