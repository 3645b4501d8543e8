"""docs/tutorial.ipynb runs top to bottom (so it never rots), in a temporary folder."""

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
rhino3dm = pytest.importorskip("rhino3dm")

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "tutorial.ipynb"


def test_tutorial_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(not cell.get("outputs") for cell in nb.cells if cell.cell_type == "code"), \
        "the notebook is committed without outputs"
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError on the first failing cell
    outputs = [o for cell in nb.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    html = [o for o in outputs if "text/html" in o.get("data", {})]
    assert len(html) >= 2 and all("<iframe" in o["data"]["text/html"] for o in html)  # the tube in 3D, twice
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 2  # the history plot and the sheets
    out = tmp_path / "tutorial-out"
    for name in ("strips.png", "strips.svg", "tube.3dm", "tube.glb"):
        assert (out / name).is_file(), name
    model = rhino3dm.File3dm.Read(str(out / "tube.3dm"))
    assert model.Strings["ctubes.name"] == "trefoil"
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "converged" in text or "max_iterations" in text
