"""Every notebook runs top to bottom (nbclient, MPLBACKEND=Agg); a failing cell fails here."""

import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))


def test_the_notebooks_are_there():
    names = [path.name for path in NOTEBOOKS]
    assert names == [
        "01_single_segment.ipynb",
        "02_three_segments.ipynb",
        "03_stiffness_control.ipynb",
        "04_paper_vs_exact.ipynb",
        "05_fitting.ipynb",
        "06_springs_and_loads.ipynb",
        "07_stiffness_shaping.ipynb",
    ]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
@pytest.mark.slow
def test_notebook_executes(path, monkeypatch, tmp_path):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    book = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") for cell in book.cells if cell.cell_type == "code"), (
        "notebooks are committed without outputs"
    )
    NotebookClient(
        book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    outputs = [o for cell in book.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    # Every code cell ran (nbclient raises on a failing cell; this guards against skipping).
    assert all(cell.execution_count for cell in book.cells if cell.cell_type == "code")
