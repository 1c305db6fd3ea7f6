"""mkdocs hook: an API page lists every module of its package, so a new module appears without editing docs.

A page line ``<!-- api-modules: sts_jax.plant -->`` becomes one ``::: sts_jax.plant.<module>`` block per public
module of that package (alphabetical; private ``_*`` modules and ``__main__`` left out), rendered by mkdocstrings.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
MARKER = re.compile(r"^<!-- api-modules: ([\w.]+) -->$", re.M)


def modules(package: str) -> list[str]:
    """The public modules of ``package`` (dotted name, a folder under the repository root), in name order."""
    folder = ROOT.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise ValueError(f"api-modules: {package} is not a package folder ({folder})")
    return sorted(f"{package}.{p.stem}" for p in folder.glob("*.py") if not p.stem.startswith("_"))


def on_page_markdown(markdown: str, **kwargs: Any) -> str:
    """Expand each ``api-modules`` marker of a page into its modules' mkdocstrings blocks."""
    return MARKER.sub(lambda m: "\n\n".join(f"::: {name}" for name in modules(m.group(1))), markdown)
