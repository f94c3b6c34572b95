"""Every notebook in notebooks/ runs top to bottom (nbclient, the venv's python3 kernel);
a failing cell fails the test. The .ipynb files match what notebooks/build_notebooks.py
writes."""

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
    images = [o for c in book.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert images, f"{name} shows no figure"
