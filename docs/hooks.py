"""mkdocs hook: an API page lists every module of its package, so a new module appears without editing docs;
a notebook page shows the notebook itself, so the page and the notebook cannot drift apart.

A page line ``<!-- api-modules: sts_jax.plant -->`` becomes one ``::: sts_jax.plant.<module>`` block per public
module of that package (alphabetical; private ``_*`` modules and ``__main__`` left out), rendered by mkdocstrings.
A page line ``<!-- notebook: examples/quickstart.ipynb -->`` (a path from the repository root) becomes that
notebook's cells with the outputs committed in it (``python ci/run_notebook.py`` writes them): its markdown cells
as they are, its code cells as Python code blocks, each followed by its outputs (:func:`outputs`): printed text
and plain results as text blocks, a PNG, GIF, JPEG or SVG as an image served from the site (:func:`on_files`
adds each one under ``img/notebooks/``, named by the notebook's path, the cell's id and the output's index:
``img/notebooks/examples/quickstart/991c672f-1.gif``), HTML as it is, markdown as it is, a traceback as text.
The notebook is read as JSON: nothing is executed or imported.

A page's image whose link leaves ``docs/`` for a file of the repository (``![...](../results/paper/rollouts.gif)``
on ``docs/results.md``: the link a reader of the repository follows) is served from the repository's own file:
:func:`on_files` adds each such image to the site under ``img/`` (``img/results/paper/rollouts.gif``) and
:func:`on_page_markdown` points the link there, so the figures stay in ``results/`` only and the strict build
checks every one exists.
"""

from __future__ import annotations

import base64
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
NOTEBOOK_MOUNT = f"{MOUNT}/notebooks"
ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")  # the colours of a traceback
IMAGE_TYPES = {"image/png": "png", "image/gif": "gif", "image/jpeg": "jpg", "image/svg+xml": "svg"}


def modules(package: str) -> list[str]:
    """The public modules of ``package`` (dotted name, a folder under the repository root), in name order."""
    folder = ROOT.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise ValueError(f"api-modules: {package} is not a package folder ({folder})")
    return sorted(f"{package}.{p.stem}" for p in folder.glob("*.py") if not p.stem.startswith("_"))


def read_notebook(path: str) -> dict[str, Any]:
    """The notebook at ``path`` (from the repository root), as its JSON."""
    file = ROOT / path
    if not file.is_file():
        raise ValueError(f"notebook: {path} is not a file ({file})")
    return json.loads(file.read_text(encoding="utf-8"))


def _text(value: str | list[str]) -> str:
    return value if isinstance(value, str) else "".join(value)


def _fence(text: str, lang: str) -> str:
    """``text`` as a fenced block, its fence longer than any run of backticks inside."""
    runs = [len(r) for r in re.findall(r"`{3,}", text)]
    fence = "`" * max([3, *(n + 1 for n in runs)])
    return f"{fence}{lang}\n{text.strip(chr(10))}\n{fence}"


def _cells(nb: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """Each cell with the stem its images are named by: its id, or ``cell-<index>`` in a notebook without ids."""
    return [(str(cell.get("id") or f"cell-{i}"), cell) for i, cell in enumerate(nb["cells"])]


def images(path: str) -> dict[str, bytes]:
    """The image outputs of the notebook at ``path``: site path (``img/notebooks/<path>/<cell>-<k>.<ext>``, the
    notebook's suffix dropped) -> the image's bytes (base64-decoded; an SVG's text as UTF-8)."""
    folder = f"{NOTEBOOK_MOUNT}/{path.removesuffix('.ipynb')}"
    found = {}
    for stem, cell in _cells(read_notebook(path)):
        for k, out in enumerate(cell.get("outputs", [])):
            data = out.get("data", {})
            mime = next((m for m in IMAGE_TYPES if m in data), None)
            if mime is not None:
                raw = _text(data[mime])
                body = raw.encode("utf-8") if mime == "image/svg+xml" else base64.b64decode(raw)
                found[f"{folder}/{stem}-{k}.{IMAGE_TYPES[mime]}"] = body
    return found


def outputs(cell: dict[str, Any], stem: str, folder: str) -> list[str]:
    """The markdown blocks of one code cell's outputs; its images are linked as ``<folder>/<stem>-<k>.<ext>``.

    Printed text (stdout and stderr, each run of one stream as one block) and a result's ``text/plain`` become
    text blocks; an image output links its file; ``text/html`` is passed through as raw HTML (inside a
    ``<div>``), ``text/markdown`` as markdown; an error becomes its traceback, colours removed."""
    blocks: list[str] = []
    printed: list[str] = []  # the run of one stream that the next output may continue
    name = None
    for k, out in enumerate(cell.get("outputs", [])):
        kind = out.get("output_type")
        if kind == "stream" and out.get("name") == name:
            printed.append(_text(out.get("text", "")))
            continue
        if printed and "".join(printed).strip():
            blocks.append(_fence(ANSI.sub("", "".join(printed)), "text"))
        printed, name = [], None
        data = out.get("data", {})
        mime = next((m for m in IMAGE_TYPES if m in data), None)
        if kind == "stream":
            printed, name = [_text(out.get("text", ""))], out.get("name")
        elif kind == "error":
            blocks.append(_fence(ANSI.sub("", "\n".join(out.get("traceback", []))), "text"))
        elif mime is not None:
            blocks.append(f"![output of the cell above]({folder}/{stem}-{k}.{IMAGE_TYPES[mime]})")
        elif "text/html" in data:
            blocks.append(f'<div class="notebook-output">\n{_text(data["text/html"]).strip()}\n</div>')
        elif "text/markdown" in data:
            blocks.append(_text(data["text/markdown"]).strip("\n"))
        elif "text/plain" in data:
            blocks.append(_fence(ANSI.sub("", _text(data["text/plain"])), "text"))
    if printed and "".join(printed).strip():
        blocks.append(_fence(ANSI.sub("", "".join(printed)), "text"))
    return blocks


def notebook(path: str, root: str = "") -> str:
    """The cells of the notebook at ``path`` (from the repository root) as markdown: markdown cells as they are,
    code cells as fenced Python blocks followed by their outputs (:func:`outputs`), image links relative to
    ``root`` (the site's root seen from the page: ``../`` for ``guide/quickstart.md``)."""
    folder = f"{root}{NOTEBOOK_MOUNT}/{path.removesuffix('.ipynb')}"
    blocks = []
    for stem, cell in _cells(read_notebook(path)):
        source = _text(cell["source"]).strip("\n")
        if cell["cell_type"] == "markdown":
            blocks.append(source)
        elif cell["cell_type"] == "code" and source:
            blocks.append(_fence(source, "python"))
            blocks.extend(outputs(cell, stem, folder))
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
    """Add to the site every repository image a page links to (under ``img/``, from the repository's file) and
    every image output of a notebook a page shows (under ``img/notebooks/``, from the notebook's JSON)."""
    docs_dir = Path(config["docs_dir"]).resolve()
    mounted = set()
    for page in [f for f in files if f.src_uri.endswith(".md") and f.abs_src_path]:
        text = Path(page.abs_src_path).read_text(encoding="utf-8")
        for m in NOTEBOOK.finditer(text):
            for uri, body in images(m.group(1)).items():
                if uri not in mounted:
                    mounted.add(uri)
                    files.append(File.generated(config, uri, content=body))
        for m in IMAGE.finditer(text):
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
    markdown = NOTEBOOK.sub(lambda m: notebook(m.group(1), "../" * src_uri.count("/")), markdown)
    return MARKER.sub(lambda m: "\n\n".join(f"::: {name}" for name in modules(m.group(1))), markdown)
