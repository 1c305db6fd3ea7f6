"""mkdocs hook: an API page lists every module of its package, so a new module appears without editing docs;
a notebook page shows the notebook itself, so the page and the notebook cannot drift apart.

A page line ``<!-- api-modules: sts_jax.plant -->`` becomes one ``::: sts_jax.plant.<module>`` block per public
module of that package (alphabetical; private ``_*`` modules and ``__main__`` left out), rendered by mkdocstrings.
A page line ``<!-- notebook: examples/quickstart.ipynb -->`` (a path from the repository root) becomes that
notebook's cells: its markdown cells as they are, its code cells as Python code blocks (its outputs, none in the
committed file, are left out). The notebook is read as JSON: nothing is executed or imported.

A page's image whose link leaves ``docs/`` for a file of the repository (``![...](../results/paper/rollouts.gif)``
on ``docs/results.md``: the link a reader of the repository follows) is served from the repository's own file:
:func:`on_files` adds each such image to the site under ``img/`` (``img/results/paper/rollouts.gif``) and
:func:`on_page_markdown` points the link there, so the figures stay in ``results/`` only and the strict build
checks every one exists.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
MARKER = re.compile(r"^<!-- api-modules: ([\w.]+) -->$", re.M)
NOTEBOOK = re.compile(r"^<!-- notebook: ([\w./-]+\.ipynb) -->$", re.M)
IMAGE = re.compile(r"(!\[[^\]]*\]\()(\.\./[^)\s]+)(\))")
IMAGE_SUFFIXES = {".png", ".gif", ".svg", ".jpg", ".jpeg", ".webp"}
MOUNT = "img"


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


def repository_image(docs_dir: Path, src_uri: str, link: str) -> str | None:
    """The repository path (``results/paper/rollouts.gif``) of an image link on the page ``src_uri`` that leaves
    ``docs_dir`` for a file of the repository; ``None`` for any other link. A missing file is an error."""
    target = (docs_dir / src_uri).parent.joinpath(link).resolve()
    if target.is_relative_to(docs_dir) or not target.is_relative_to(ROOT) or target.suffix not in IMAGE_SUFFIXES:
        return None
    if not target.is_file():
        raise ValueError(f"{src_uri}: image {link} is not a file of the repository ({target})")
    return target.relative_to(ROOT).as_posix()


def on_files(files: Files, config: Any) -> Files:
    """Add to the site every repository image a page links to (under ``img/``, from the repository's file)."""
    docs_dir = Path(config["docs_dir"]).resolve()
    mounted = set()
    for page in [f for f in files if f.src_uri.endswith(".md") and f.abs_src_path]:
        for m in IMAGE.finditer(Path(page.abs_src_path).read_text(encoding="utf-8")):
            path = repository_image(docs_dir, page.src_uri, m.group(2))
            if path is not None and path not in mounted:
                mounted.add(path)
                files.append(File.generated(config, f"{MOUNT}/{path}", abs_src_path=str(ROOT / path)))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, **kwargs: Any) -> str:
    """Expand each ``api-modules`` marker of a page into its modules' mkdocstrings blocks, each ``notebook``
    marker into the notebook's cells, and point each repository image at its copy under ``img/``."""
    docs_dir = Path(config["docs_dir"]).resolve()
    src_uri = page.file.src_uri

    def served(m: re.Match[str]) -> str:
        path = repository_image(docs_dir, src_uri, m.group(2))
        if path is None:
            return m.group(0)
        depth = src_uri.count("/")
        return f"{m.group(1)}{'../' * depth}{MOUNT}/{path}{m.group(3)}"

    markdown = IMAGE.sub(served, markdown)
    markdown = NOTEBOOK.sub(lambda m: notebook(m.group(1)), markdown)
    return MARKER.sub(lambda m: "\n\n".join(f"::: {name}" for name in modules(m.group(1))), markdown)
