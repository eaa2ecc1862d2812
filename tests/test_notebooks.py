"""The notebooks are committed clean and run top to bottom in a fresh kernel."""

import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))


def test_the_notebooks_exist():
    assert [path.name for path in NOTEBOOKS] == [
        "01_reproduce_report.ipynb",
        "02_tuning_q_r.ipynb",
        "03_model_uncertainty.ipynb",
        "04_meshcat.ipynb",
        "05_dynamic_arm.ipynb",
        "06_any_arm.ipynb",
        "07_sampling_delay_noise.ipynb",
        "08_over_lcm.ipynb",
        "09_torque_law.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_committed_without_outputs(path):
    cells = json.loads(path.read_text())["cells"]
    for cell in cells:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [], f"{path.name}: clear the outputs before committing"
            assert cell["execution_count"] is None, f"{path.name}: clear the execution counts"
    source = "".join("".join(cell["source"]) for cell in cells)
    assert "%matplotlib notebook" not in source and "%matplotlib widget" not in source


@pytest.mark.notebook
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda path: path.stem)
def test_notebook_runs_top_to_bottom(path, monkeypatch):
    nbclient = pytest.importorskip("nbclient")
    nbformat = pytest.importorskip("nbformat")
    # Shortens the notebooks' long loops; every cell still runs.
    monkeypatch.setenv("RR_ARM_NOTEBOOK_TEST", "1")
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    notebook = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        notebook,
        timeout=300,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    )
    client.execute()
    outputs = [
        output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs
    ]
    assert not [output for output in outputs if output.output_type == "error"]
    images = [output for output in outputs if "image/png" in output.get("data", {})]
    if path.stem != "04_meshcat":
        assert images, "the plots render inline"
