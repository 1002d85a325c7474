"""examples/quickstart.ipynb runs top to bottom (tiny sizes) and is committed without outputs.

The sizes go in papermill-style: a cell right after the one tagged "parameters" overrides them.
"""

import pytest
from support import REPO

nbformat = pytest.importorskip("nbformat", reason="the test extra installs nbformat")
nbclient = pytest.importorskip("nbclient", reason="the test extra installs nbclient")

NOTEBOOK = REPO / "examples" / "quickstart.ipynb"
SMALL = """
ITERATIONS = 2
NUM_PAIRS = 4
NLR_EPISODES = 2
SWEEP_DAMPINGS = (0.01, 0.1)
SWEEP_SEEDS = 1
SWEEP_ITERATIONS = 2
LEG_EPISODES = 2
LEG_SECONDS = 0.05
"""


def test_notebook_is_committed_without_outputs():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(notebook)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)
    tagged = [c for c in code if "parameters" in c.metadata.get("tags", [])]
    assert len(tagged) == 1
    names = {line.split("=")[0].strip() for line in SMALL.strip().splitlines()}
    assert names == {line.split("=")[0].strip() for line in tagged[0].source.splitlines()
                     if "=" in line and not line.startswith("#")}  # fmt: skip


@pytest.mark.slow
def test_notebook_runs_with_small_sizes(tmp_path):
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    at = next(i for i, c in enumerate(notebook.cells) if "parameters" in c.metadata.get("tags", []))
    injected = nbformat.v4.new_code_cell(SMALL.strip(), metadata={"tags": ["injected-parameters"]})
    notebook.cells.insert(at + 1, injected)
    client = nbclient.NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()  # raises CellExecutionError with the failing cell's traceback
    images = [
        mime
        for cell in notebook.cells
        for output in cell.get("outputs", [])
        for mime in output.get("data", {})
        if mime.startswith("image/")
    ]
    # learning curve, swing spectrum, sweep, leg video (gif) and strip
    assert len(images) == 5 and "image/gif" in images
    for name in ("pendulum_swing.png", "leg_drop.gif", "leg_drop_strip.png"):
        assert (tmp_path / name).stat().st_size > 0
    text = "".join(
        output.get("text", "") for cell in notebook.cells for output in cell.get("outputs", [])
    )
    assert "normalised discounted payoff" in text and "peak frequency" in text
