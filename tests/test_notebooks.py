"""The notebooks run top to bottom against the checked-out package.

Each ``notebooks/*.py`` (jupytext py:percent, the reviewed source) is turned
into a notebook in memory and executed by nbclient in a kernel of this very
interpreter, from ``notebooks/`` (the notebooks' data paths are relative to
it); any cell that raises fails the test with the cell's error.
"""

import sys
from pathlib import Path

import jupytext
import nbclient
import pytest
from jupyter_client.kernelspec import KernelSpecManager
from jupyter_client.manager import KernelManager

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
SOURCES = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
#: Seconds a cell may take before the run is called hung.
CELL_TIMEOUT = 180


def test_the_three_notebooks_of_the_issue_are_there():
    assert [p.stem for p in SOURCES] == [
        "01_explore_a_scan",
        "02_compare_segmenters",
        "03_batch_and_classify",
    ]


@pytest.mark.parametrize("source", SOURCES, ids=lambda p: p.stem)
def test_notebook_runs_top_to_bottom(source):
    notebook = jupytext.reads(source.read_text(encoding="utf-8"), fmt="py:percent")
    # no kernel folders: only ipykernel's own spec is left, which starts
    # sys.executable, whatever kernels the machine or the user has installed
    specs = KernelSpecManager(kernel_dirs=[])
    kernel = KernelManager(kernel_name="python3", kernel_spec_manager=specs)
    assert kernel.kernel_spec.argv[0] == sys.executable
    client = nbclient.NotebookClient(
        notebook,
        km=kernel,
        timeout=CELL_TIMEOUT,
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    client.execute(cleanup_kc=True)  # shut the kernel down and close its channels
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code and all(cell.execution_count for cell in code)
    outputs = [out for cell in code for out in cell.outputs]
    assert [out for out in outputs if out.output_type == "error"] == []
    # the figures are drawn, not just computed: a notebook without pictures broke
    shown = [kind for out in outputs for kind in out.get("data", {})]
    assert "image/png" in shown
    if source.stem == "01_explore_a_scan":
        assert "application/vnd.plotly.v1+json" in shown
