"""The example notebook runs from top to bottom (issue 15): design for a patient, plain CasADi, the compiled C."""

from __future__ import annotations

import pytest

from prosthesis_sym.runtime.functions import PROJECT_ROOT

pytestmark = pytest.mark.slow

NOTEBOOK = PROJECT_ROOT / "examples" / "patient_design.ipynb"


def test_example_notebook_executes(tmp_path):
    import nbclient
    import nbformat

    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert not any(cell.get("outputs") for cell in nb.cells if cell.cell_type == "code"), (
        "commit the notebook without outputs: the tests produce them"
    )
    nbclient.NotebookClient(
        nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()
    text = "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "Knee controller for one patient (1.7 m, 70 kg)" in text
    assert "compiled C and serialized CasADi agree" in text
