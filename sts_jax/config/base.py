"""What a config section is, and the range rules that the sections' checks share.

A section is one ``[table]`` of a TOML file: a frozen dataclass :class:`Section` whose fields are its keys (the
unit is in the key's name: ``hold_s`` in s, ``body_mass_kg`` in kg). Beside its fields it states, as class
data and methods:

* ``CHOICES``: ``{field: allowed values}`` of the string fields that take one of a few values;
* ``INFINITE``: the float fields where ``inf`` means "none" (every other number must be finite);
* ``PATH_KEYS``: string (or list of strings) fields that name a file when the value looks like a path;
  ``FILE_KEYS``: string fields that always name a file ("" for none); both are resolved against the config
  file's folder;
* ``QUICK``: its ``--quick`` overlay, ``{field: coarse value}`` (a smoke run: coarse grids, few steps);
* :meth:`Section.check`: its own range rules, raising :class:`ConfigError` that names ``section.key``;
* :meth:`Section.quick`: the coarsened copy (``QUICK`` applied; a section overrides it for a conditional one).

The class data is deliberately unannotated: only fields carry annotations, so ``typing.get_type_hints`` of a
section lists exactly its TOML keys.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any, Self

from sts_jax.config.errors import ConfigError

_NO_CHOICES: Mapping[str, tuple[str, ...]] = MappingProxyType({})
_NO_QUICK: Mapping[str, Any] = MappingProxyType({})
_NO_KEYS: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class Section:
    """A config section: subclasses add the fields and, where they have them, the class data below."""

    CHOICES = _NO_CHOICES
    INFINITE = frozenset[str]()
    PATH_KEYS = _NO_KEYS
    FILE_KEYS = _NO_KEYS
    QUICK = _NO_QUICK

    def check(self) -> None:
        """Raise :class:`ConfigError` on a value out of range (types and ``CHOICES`` are checked before)."""

    def quick(self) -> Self:
        """The ``--quick`` copy: each ``QUICK`` value where it is coarser than the user's (:func:`coarser`), so
        ``--quick`` never refines what a config already made coarse (unchanged when it has none)."""
        if not self.QUICK:
            return self
        return dataclasses.replace(self, **{k: coarser(k, getattr(self, k), v) for k, v in self.QUICK.items()})


def coarser(field: str, value: Any, quick: Any) -> Any:
    """The coarser of a config value and its ``--quick`` value: the shorter list (fewer grid points), the larger
    step (a field ``step`` or ``*_step``), else the smaller count (steps, points, members, rollouts)."""
    if isinstance(quick, tuple):
        return value if len(value) <= len(quick) else quick
    if isinstance(quick, bool) or not isinstance(value, (int, float)):
        return quick
    return max(value, quick) if field == "step" or field.endswith("_step") else min(value, quick)


def check_choices(name: str, section: Section) -> None:
    """Each ``CHOICES`` field of ``section`` (the ``[name]`` table) holds one of its allowed values."""
    for field, allowed in section.CHOICES.items():
        value = getattr(section, field)
        if value not in allowed:
            raise ConfigError(f"{name}.{field} = {value!r} is not one of {', '.join(map(repr, allowed))}")


def check_positive(key: str, value: float, strict: bool = True) -> None:
    """``value > 0`` (``strict``) or ``value >= 0``, in the key's own unit."""
    if not (value > 0 if strict else value >= 0):
        raise ConfigError(f"{key} must be {'> 0' if strict else '>= 0'}, got {value}")


def check_at_least_one(key: str, count: int) -> None:
    """A count (steps, passes, members, rollouts per batch) of at least 1."""
    if count < 1:
        raise ConfigError(f"{key} must be >= 1, got {count}")


def check_members(
    key: str, values: Iterable[str], allowed: tuple[str, ...], noun: str, twice: str | None = None
) -> None:
    """A list whose every entry is one of ``allowed`` (else "unknown ``noun``"), none listed twice (``twice``:
    the noun of that message, ``noun`` by default)."""
    values = tuple(values)
    for v in values:
        if v not in allowed:
            raise ConfigError(f"{key}: unknown {noun} {v!r}; use {', '.join(map(repr, allowed))}")
    if len(set(values)) != len(values):
        raise ConfigError(f"{key} lists a {twice or noun} twice: {list(values)}")


def divides_unit(step: float) -> bool:
    """Whether a grid ``step`` (dimensionless, > 0) divides [0, 1] into whole steps (to 1e-9)."""
    return abs(round(1.0 / step) * step - 1.0) <= 1e-9


MAX_SEED = 2**32 - 1
"""Largest seed (``jax.random.key`` takes 32-bit seeds without loss)."""


def check_seed(key: str, seed: int) -> None:
    """A whole-number seed in [0, :data:`MAX_SEED`]."""
    if not 0 <= seed <= MAX_SEED:
        raise ConfigError(f"{key} must be a whole number in [0, {MAX_SEED}], got {seed}")
