"""mkdocs hook: an API page lists every module of its package, so a new module appears without editing docs;
a notebook page shows the notebook itself, so the page and the notebook cannot drift apart.

A page line ``<!-- api-modules: sts_jax.plant -->`` becomes one ``::: sts_jax.plant.<module>`` block per public
module of that package (alphabetical; private ``_*`` modules and ``__main__`` left out), rendered by mkdocstrings.
A page line ``<!-- notebook: examples/quickstart.ipynb -->`` (a path from the repository root) becomes that
notebook's cells: its markdown cells as they are, its code cells as Python code blocks (its outputs, none in the
committed file, are left out). The notebook is read as JSON: nothing is executed or imported.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
MARKER = re.compile(r"^<!-- api-modules: ([\w.]+) -->$", re.M)
NOTEBOOK = re.compile(r"^<!-- notebook: ([\w./-]+\.ipynb) -->$", re.M)


def modules(package: str) -> list[str]:
    """The public modules of ``package`` (dotted name, a folder under the repository root), in name order."""
    folder = ROOT.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise ValueError(f"api-modules: {package} is not a package folder ({folder})")
    return sorted(f"{package}.{p.stem}" for p in folder.glob("*.py") if not p.stem.startswith("_"))


def notebook(path: str) -> str:
    """The cells of the notebook at ``path`` (from the repository root) as markdown: markdown cells as they are,
    code cells as fenced Python blocks."""
    file = ROOT / path
    if not file.is_file():
        raise ValueError(f"notebook: {path} is not a file ({file})")
    blocks = []
    for cell in json.loads(file.read_text(encoding="utf-8"))["cells"]:
        source = "".join(cell["source"]).strip("\n")
        if cell["cell_type"] == "markdown":
            blocks.append(source)
        elif cell["cell_type"] == "code" and source:
            blocks.append(f"```python\n{source}\n```")
    return "\n\n".join(blocks)


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """Expand each ``api-modules`` marker of a page into its modules' mkdocstrings blocks, and each ``notebook``
    marker into the notebook's cells."""
    markdown = NOTEBOOK.sub(lambda m: notebook(m.group(1)), markdown)
    return MARKER.sub(lambda m: "\n\n".join(f"::: {name}" for name in modules(m.group(1))), markdown)
