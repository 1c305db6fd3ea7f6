"""The quickstart notebook (``examples/quickstart.ipynb``) executes top to bottom and shows what it says it shows.

It runs in a fresh Jupyter kernel (nbclient, the ``python3`` kernel of this interpreter) whose working folder is
a temporary one (the notebook writes its export under ``quickstart_out/`` there) and whose ``PYTHONPATH``
starts with this checkout, so the kernel imports the package under test. The kernel inherits this process's
environment: ``MUJOCO_GL=egl`` where libEGL is (``conftest.py``), so the GIF is rendered where the rendering
tests render, and its skip reason is printed where they skip. Committed without outputs (checked here), so a
change to the notebook is a small diff.
"""

import json
import math
import os
import re
from pathlib import Path

import nbclient  # the test extra pins nbclient, nbformat and ipykernel
import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"
CELL_TIMEOUT_S = 600  # one cell: the reverse-mode gradient compiles in ~15-40 s on a busy 2-core CPU


def test_notebook_is_committed_without_outputs():
    nb = json.loads(NOTEBOOK.read_text(encoding="utf-8"))
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code, "no code cells"
    assert all(not c["outputs"] and c["execution_count"] is None for c in code), "clear the outputs before commit"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The notebook after execution, its working folder, and its text outputs joined."""
    cwd = tmp_path_factory.mktemp("quickstart")
    nb = nbformat.read(NOTEBOOK, as_version=4)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT_S, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
    )
    client.execute(env=env)  # raises CellExecutionError on the first failing cell
    text = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream" and o.get("name") == "stdout":
                text.append(o["text"])
            elif "data" in o and "text/plain" in o["data"]:
                text.append(o["data"]["text/plain"])
    return nb, cwd, "".join(text)


def test_notebook_runs_the_checkouts_package(executed):
    _, _, text = executed
    where = re.search(r"^sts_jax \S+ from (.+?);", text, re.M)
    assert where, text[:2000]
    assert Path(where.group(1)).resolve() == ROOT / "sts_jax"


def test_notebook_tracks_and_differentiates(executed):
    _, _, text = executed
    assert "fell: False" in text
    rmse = re.search(r"RMSE_total ([0-9.]+) deg", text)
    assert rmse and 0 < float(rmse.group(1)) < 90
    for name in ("alpha", "body mass"):
        g = re.search(rf"d J / d {name}\s+= ([-+0-9.e]+)", text)
        assert g, f"no d J / d {name} in the output"
        assert math.isfinite(float(g.group(1))) and float(g.group(1)) != 0.0


def test_notebook_exports_and_the_numpy_law_reproduces_the_torques(executed):
    _, cwd, text = executed
    doc = json.loads((cwd / "quickstart_out" / "controllers" / "Hybrid.json").read_text())
    assert doc["schema"] == "sts_jax.controller/1" and doc["kind"] == "hybrid"
    assert (cwd / "quickstart_out" / "controllers" / "Hybrid.npz").is_file()
    d = re.search(r"max \|d tau\| = ([0-9.e+-]+) N m", text)
    assert d and float(d.group(1)) < 1e-9


def test_notebook_shows_the_gif_or_says_why_not(executed):
    from sts_jax.report import video

    nb, _, text = executed
    gifs = [o for c in nb.cells for o in c.get("outputs", []) if "image/gif" in o.get("data", {})]
    reason = video.unavailable()
    if reason is None:
        assert len(gifs) == 1, "rendering works here, but the notebook displayed no GIF"
    else:
        assert not gifs and "no GIF: " in text
