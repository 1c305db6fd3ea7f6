"""A JSON document edit for the export tests: one definition for tests/test_export.py and
tests/test_export_safety.py."""

from collections.abc import Callable
from typing import Any


def set_at(*keys: str, value: Any) -> Callable[[dict], None]:
    """An edit that sets ``doc[keys[0]]...[keys[-1]] = value`` in place."""

    def edit(doc: dict) -> None:
        d = doc
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return edit
