"""Execute the quickstart notebook and write it back with its outputs, so the committed file (and the docs page
made from it) shows what a run shows.

    python ci/run_notebook.py [NOTEBOOK] [--check]

Runs ``examples/quickstart.ipynb`` (or ``NOTEBOOK``) top to bottom in a fresh ``python3`` kernel (nbclient; the
kernelspec of this interpreter), in the notebook's own folder (as Jupyter runs it: the export lands in
``examples/quickstart_out/``, git-ignored), with this checkout first on ``PYTHONPATH``, ``JAX_PLATFORMS=cpu``
(the committed outputs are the CPU's numbers whatever accelerator the machine has) and ``PYTHONHASHSEED=0``.
The notebook draws no random numbers; JAX on one CPU is deterministic, so a rerun on the same environment gives
the same text, figure and GIF.

What changes from run to run without saying anything about the notebook is left out of the file: nbclient's
per-cell execution timestamps (not recorded), the kernel's Python patch version in the notebook's
``language_info``, and every cell's ``execution`` metadata. The file is written as nbformat writes it (one-space
indent, sorted keys), so a rerun that changes no output leaves ``git diff`` empty.

``--check`` executes into memory and exits 1 (naming the first differing cell) where the file's outputs are not
what the run gave, without writing anything. Exit status otherwise 0; a failing cell raises (nbclient's
``CellExecutionError``) and nothing is written.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time
from pathlib import Path

import nbclient
import nbformat

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOK = ROOT / "examples" / "quickstart.ipynb"
KERNEL = "python3"
CELL_TIMEOUT_S = 600  # one cell: the reverse-mode gradient compiles in ~15-40 s on a busy 2-core CPU
LANGUAGE_INFO_KEYS = ("codemirror_mode", "file_extension", "mimetype", "name", "nbconvert_exporter", "pygments_lexer")


def kernel_env() -> dict[str, str]:
    """This process's environment with the checkout first on ``PYTHONPATH``, the CPU backend and a fixed hash
    seed."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONHASHSEED"] = "0"
    return env


def execute(nb: nbformat.NotebookNode, cwd: Path, env: dict[str, str] | None = None) -> nbformat.NotebookNode:
    """``nb`` executed in place in a fresh kernel working in ``cwd``, its volatile metadata stripped."""
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name=KERNEL,
        record_timing=False,
        resources={"metadata": {"path": str(cwd)}},
    )
    client.execute(env=kernel_env() if env is None else env)
    return strip(nb)


def strip(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """Drop what changes between identical runs: cell ``execution`` metadata and ``language_info.version``."""
    info = nb.metadata.get("language_info", {})
    nb.metadata["language_info"] = {k: info[k] for k in LANGUAGE_INFO_KEYS if k in info}
    for cell in nb.cells:
        cell.metadata.pop("execution", None)
    return nb


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("notebook", nargs="?", type=Path, default=NOTEBOOK)
    parser.add_argument("--check", action="store_true", help="compare with the file's outputs, write nothing")
    args = parser.parse_args(argv)
    path = args.notebook.resolve()
    before = nbformat.read(path, as_version=4)
    start = time.perf_counter()
    nb = execute(copy.deepcopy(before), path.parent)
    took = time.perf_counter() - start
    if args.check:
        for i, (old, new) in enumerate(zip(before.cells, nb.cells)):
            if old.get("outputs") != new.get("outputs"):
                print(f"run_notebook: cell {i} ({old.get('id')}): committed outputs differ from this run")
                return 1
        print(f"run_notebook: {path.name} outputs are current ({took:.0f} s)")
        return 0
    nbformat.validate(nb)
    nbformat.write(nb, path)
    print(f"run_notebook: executed {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path} in {took:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
