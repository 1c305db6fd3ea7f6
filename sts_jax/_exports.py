"""Lazy re-exports for the package ``__init__`` modules.

Each subpackage lists its public names in a table ``{name: module}``; a name is imported from its module on
first access (PEP 562 module ``__getattr__``). So ``import sts_jax`` and ``import sts_jax.<folder>`` stay
light (the CLI chooses MuJoCo's rendering backend before MuJoCo is imported), and no import order between
folders can form a circle at import time.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy(package: str, table: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: ``table`` maps a public name to the submodule (relative
    to ``package``) that defines it; a submodule's own name maps to ``""`` and returns the submodule."""

    def __getattr__(name: str) -> Any:
        if name not in table:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module = table[name]
        if module == "":
            return importlib.import_module(f"{package}.{name}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__() -> list[str]:
        return sorted(table)

    return __getattr__, __dir__
