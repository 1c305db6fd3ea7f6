"""The quickstart notebook (``examples/quickstart.ipynb``) executes top to bottom, shows what it says it shows, and
its committed outputs (the docs page shows them) are those of this run.

It runs as ``ci/run_notebook.py`` runs it (that script's :func:`execute`: a fresh ``python3`` kernel through
nbclient, this checkout first on ``PYTHONPATH``, ``JAX_PLATFORMS=cpu``, ``PYTHONHASHSEED=0``, no execution
timestamps), in a temporary working folder (the notebook writes its export under ``quickstart_out/`` there).
The kernel inherits this process's environment: ``MUJOCO_GL=egl`` where libEGL is (``conftest.py``), so the GIF
is rendered where the rendering tests render, and its skip reason is printed where they skip.

Committed outputs are current (:func:`test_committed_outputs_are_this_runs`): every code cell was executed in
order and has outputs; each cell's printed text equals this run's with every number within one unit of its
last printed digit (``0.33269`` against ``0.33270`` passes, ``0.3328`` does not), except what says where and on
what it ran rather than what the notebook computes: the first cell's line (the package's path, the versions,
the backend), the GIF's size in kB (the renderer's), and the round-off ``max |d tau|`` (checked < 1e-9 below).
Each cell shows the same kinds of output (text, PNG, GIF) as this run; image bytes are not compared (they
follow the matplotlib and MuJoCo renderer versions). Where rendering is unavailable here the GIF cell is left
out of the comparison. A stale file: ``python ci/run_notebook.py``, then commit it.
"""

import importlib.util
import json
import math
import re
from pathlib import Path

import nbformat  # the test extra pins nbclient, nbformat and ipykernel
import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
VOLATILE = (  # printed facts about the machine, not results: masked before the comparison
    re.compile(r"^sts_jax \S+ from .*$", re.M),
    re.compile(r"(?<=frames/s, )[0-9]+ kB"),
    re.compile(r"(?<=max \|d tau\| = )\S+"),
)


def _run_notebook():
    spec = importlib.util.spec_from_file_location("run_notebook", ROOT / "ci" / "run_notebook.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _code_cells(nb):
    return [c for c in nb["cells"] if c["cell_type"] == "code"]


def _printed(cell) -> str:
    """A cell's stdout and plain-text results, joined, with the machine's facts masked."""
    text = []
    for o in cell.get("outputs", []):
        if o.get("output_type") == "stream" and o.get("name") == "stdout":
            text.append("".join(o["text"]))
        elif "data" in o and "text/plain" in o["data"] and not any(k.startswith("image/") for k in o["data"]):
            text.append("".join(o["data"]["text/plain"]))
    joined = "".join(text)
    for pattern in VOLATILE:
        joined = pattern.sub("<machine>", joined)
    return joined


def _kinds(cell) -> list[str]:
    return [o.get("name") or next(iter(sorted(o.get("data", {})))) for o in cell.get("outputs", [])]


def _unit(token: str) -> float:
    """One unit of the last printed digit of a number: ``16.91`` -> 0.01, ``+2.4137e-02`` -> 1e-6."""
    mantissa, _, exponent = token.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 10.0 ** (int(exponent or 0) - decimals)


def same_printed(committed: str, fresh: str) -> str | None:
    """``None`` where ``committed`` equals ``fresh`` but for numbers within one unit of the last printed digit;
    else what differs first."""
    words_c, words_f = NUMBER.split(committed), NUMBER.split(fresh)
    if words_c != words_f:
        return f"the text differs:\n--- committed\n{committed}\n--- this run\n{fresh}"
    for a, b in zip(NUMBER.findall(committed), NUMBER.findall(fresh)):
        if abs(float(a) - float(b)) > max(_unit(a), _unit(b)) * (1 + 1e-9):
            return f"committed {a}, this run {b}:\n--- committed\n{committed}\n--- this run\n{fresh}"
    return None


def test_same_printed_allows_one_unit_in_the_last_digit():
    assert same_printed("J = 0.33269, d = +2.4137e-02", "J = 0.33270, d = +2.4138e-02") is None
    assert same_printed("J = 0.33269", "J = 0.33279") is not None
    assert same_printed("fell: False", "fell: True") is not None
    assert same_printed("RMSE 16.91 deg", "RMSE 16.9 deg") is None  # 16.91 - 16.9 within 0.1
    assert same_printed("RMSE 16.91 deg", "RMSE 17.1 deg") is not None


def test_notebook_is_committed_with_outputs():
    nb = json.loads(NOTEBOOK.read_text(encoding="utf-8"))
    code = _code_cells(nb)
    assert code, "no code cells"
    assert [c["execution_count"] for c in code] == list(range(1, len(code) + 1)), "run: python ci/run_notebook.py"
    assert all(c["outputs"] for c in code), "a code cell without outputs: run python ci/run_notebook.py"
    assert not any("execution" in c["metadata"] for c in nb["cells"]), "execution timestamps: run ci/run_notebook.py"
    assert not any(o["output_type"] == "error" for c in code for o in c["outputs"]), "a committed error"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """The notebook after execution (as ``ci/run_notebook.py`` runs it), its working folder, and its text
    outputs joined."""
    cwd = tmp_path_factory.mktemp("quickstart")
    nb = _run_notebook().execute(nbformat.read(NOTEBOOK, as_version=4), cwd)  # raises CellExecutionError
    text = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            if o.get("output_type") == "stream" and o.get("name") == "stdout":
                text.append(o["text"])
            elif "data" in o and "text/plain" in o["data"]:
                text.append(o["data"]["text/plain"])
    return nb, cwd, "".join(text)


def test_committed_outputs_are_this_runs(executed):
    from sts_jax.report import video

    nb, _, _ = executed
    committed = _code_cells(json.loads(NOTEBOOK.read_text(encoding="utf-8")))
    fresh = _code_cells(nb)
    assert len(committed) == len(fresh)
    gif_cells = {i for i, c in enumerate(committed) if "image/gif" in _kinds(c)}
    rendering = video.unavailable() is None
    for i, (old, new) in enumerate(zip(committed, fresh)):
        if i in gif_cells and not rendering:
            continue
        where = f"code cell {i + 1} ({old.get('id')}); stale file: python ci/run_notebook.py"
        assert _kinds(old) == _kinds(new), f"{where}: outputs {_kinds(old)} committed, {_kinds(new)} now"
        problem = same_printed(_printed(old), _printed(new))
        assert problem is None, f"{where}: {problem}"


def test_notebook_runs_the_checkouts_package(executed):
    _, cwd, text = executed
    where = re.search(r"^sts_jax \S+ from (.+?);", text, re.M)
    assert where, text[:2000]
    assert (cwd / where.group(1)).resolve() == ROOT / "sts_jax"  # printed relative to the working folder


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
