"""Tuning configuration: TOML files under ``tuning/``, validated into frozen dataclasses.

Every key is checked: an unknown key or section, a wrong type or an out-of-range value raises
:class:`ConfigError` naming the key (``weights.w2_per_N2m2s``). Defaults are the values of
``tuning/retuned.toml``; a file only needs the keys it changes.

The sections live in :mod:`sts_jax.config.sections` (the core) and :mod:`sts_jax.config.studies` (the
research studies), each with its own choices, check and ``--quick`` overlay; this module holds the
:class:`Config` of them, the TOML parsing and type coercion, and the loops over the sections. The section
classes and the tables derived from them are re-exported here.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import math
import tomllib
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, NamedTuple, get_type_hints

from sts_jax.config.base import Section, check_choices, check_seed
from sts_jax.config.errors import ConfigError
from sts_jax.config.sections import (
    LQR,
    LQR_RULES,
    Actuation,
    AlphaGrid,
    Ensemble,
    Gradient,
    Hardware,
    Hybrid,
    Loop,
    PIDTuning,
    Realism,
    Run,
    Scenario,
    Sensing,
    Wearer,
    Weights,
    WeightSweep,
)
from sts_jax.config.studies import (
    FULL_GAIN_GROUPS,
    FULL_GAIN_METHODS,
    ROBUST_GROUPS,
    TVLQR,
    ContactDesign,
    ContactRobust,
    Experiment,
    FullGain,
    PhaseAlpha,
    Population,
    Robust,
    WearerEffort,
)
from sts_jax.conventions import BACKENDS

__all__ = [
    "ConfigError",
    "Section",
    "Scenario",
    "Wearer",
    "Weights",
    "Loop",
    "Sensing",
    "Actuation",
    "PIDTuning",
    "LQR",
    "Hybrid",
    "AlphaGrid",
    "Gradient",
    "WeightSweep",
    "Run",
    "Realism",
    "Experiment",
    "FullGain",
    "Population",
    "Robust",
    "TVLQR",
    "PhaseAlpha",
    "WearerEffort",
    "ContactDesign",
    "ContactRobust",
    "Hardware",
    "Ensemble",
    "Config",
    "SECTIONS",
    "CHOICES",
    "QUICK",
    "INFINITE_ALLOWED",
    "LQR_RULES",
    "FULL_GAIN_METHODS",
    "FULL_GAIN_GROUPS",
    "ROBUST_GROUPS",
    "CROSS_CHECKS",
    "PATH_SUFFIXES",
    "config_dir",
    "from_dict",
    "apply_quick",
    "load",
    "resolve_paths",
    "to_dict",
    "with_seed",
    "Override",
    "parse_override",
    "with_overrides",
]


@dataclasses.dataclass(frozen=True)
class Config:
    """A whole config: one field per ``[section]``, in the order of ``summary.json``'s ``config``."""

    scenario: Scenario = Scenario()
    wearer: Wearer = Wearer()
    weights: Weights = Weights()
    loop: Loop = Loop()
    sensing: Sensing = Sensing()
    actuation: Actuation = Actuation()
    pid_tuning: PIDTuning = PIDTuning()
    lqr: LQR = LQR()
    hybrid: Hybrid = Hybrid()
    alpha_grid: AlphaGrid = AlphaGrid()
    gradient: Gradient = Gradient()
    weight_sweep: WeightSweep = WeightSweep()
    run: Run = Run()
    realism: Realism = Realism()
    experiment: Experiment = Experiment()
    full_gain: FullGain = FullGain()
    population: Population = Population()
    robust: Robust = Robust()
    tvlqr: TVLQR = TVLQR()
    phase_alpha: PhaseAlpha = PhaseAlpha()
    wearer_effort: WearerEffort = WearerEffort()
    contact_design: ContactDesign = ContactDesign()
    contact_robust: ContactRobust = ContactRobust()
    hardware: Hardware = Hardware()
    ensemble: Ensemble = Ensemble()


SECTIONS: dict[str, type[Section]] = get_type_hints(Config)
"""``{section name: its class}``, in :class:`Config`'s order (the order of every loop over the sections)."""

CHOICES: dict[str, tuple[str, ...]] = {
    f"{name}.{field}": allowed for name, cls in SECTIONS.items() for field, allowed in cls.CHOICES.items()
}
"""``{"section.key": allowed values}``: the sections' ``CHOICES``."""

QUICK: dict[str, dict[str, Any]] = {name: dict(cls.QUICK) for name, cls in SECTIONS.items() if cls.QUICK}
"""The ``--quick`` overlay: a smoke run of the whole job (coarse grids, few GD steps), the sections' ``QUICK``.
It is applied after the user's own values are validated, and only to the keys listed here (``[lqr]`` keeps a
single fixed ``q_scale``: :meth:`LQR.quick`); ``summary.json`` records ``quick: true``."""

INFINITE_ALLOWED = frozenset(f"{name}.{field}" for name, cls in SECTIONS.items() for field in cls.INFINITE)
"""Keys where ``inf`` means "none" (no velocity filter, no rate limit); every other number must be finite."""

CROSS_CHECKS: tuple[Callable[[Config], None], ...] = ()
"""Checks that read two sections or more, run after every section's own check, each raising
:class:`ConfigError`. None today: every rule reads a single section and lives in that section's ``check``."""


def _coerce(key: str, value: Any, typ: Any) -> Any:
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        try:
            x = float(value)
        except OverflowError:
            raise ConfigError(f"{key} = {value} is too large") from None
        base = key.split("[")[0]
        if math.isnan(x) or (math.isinf(x) and base not in INFINITE_ALLOWED):
            allowed = " (inf is allowed: none)" if base in INFINITE_ALLOWED else ""
            raise ConfigError(f"{key} must be a finite number{allowed}, got {value!r}")
        return x
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    if typ == tuple[str, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{key} must be a non-empty list of strings, got {value!r}")
        return tuple(_coerce(f"{key}[{i}]", v, str) for i, v in enumerate(value))
    if typ == tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{key} must be a non-empty list of numbers, got {value!r}")
        return tuple(_coerce(f"{key}[{i}]", v, float) for i, v in enumerate(value))
    raise TypeError(typ)  # pragma: no cover


def _check_sections(names: Iterable[str]) -> None:
    unknown = sorted(set(names) - set(SECTIONS), key=str)
    if unknown:
        raise ConfigError(f"unknown section [{unknown[0]}]; sections are {', '.join(SECTIONS)}")


def _check_keys(name: str, cls: type[Section], keys: Iterable[str]) -> dict[str, Any]:
    hints = get_type_hints(cls)
    unknown = sorted(set(keys) - set(hints), key=str)
    if unknown:
        raise ConfigError(f"unknown key {name}.{unknown[0]}; [{name}] accepts {', '.join(hints)}")
    return hints


def _section(name: str, cls: type[Section], data: dict[str, Any]) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"[{name}] must be a table")
    hints = _check_keys(name, cls, data)
    values = {k: _coerce(f"{name}.{k}", v, hints[k]) for k, v in data.items()}
    return dataclasses.replace(cls(), **values)


def _validate(cfg: Config) -> None:
    """Every section's choices, then every section's own check (both in :data:`SECTIONS` order), then
    :data:`CROSS_CHECKS`; the first problem found is raised."""
    sections = [(name, getattr(cfg, name)) for name in SECTIONS]
    for name, section in sections:
        check_choices(name, section)
    for _, section in sections:
        section.check()
    for check in CROSS_CHECKS:
        check(cfg)


def from_dict(data: dict[str, Any], quick: bool = False) -> Config:
    """Build and validate a :class:`Config` from nested dicts (a parsed TOML file).

    The user's values are validated first; ``quick`` then applies the :data:`QUICK` overlay.
    """
    if not isinstance(data, dict):
        raise ConfigError("a config must be a table of sections")
    _check_sections(data)
    cfg = Config(**{name: _section(name, cls, data.get(name, {})) for name, cls in SECTIONS.items()})
    _validate(cfg)
    return apply_quick(cfg) if quick else cfg


def apply_quick(cfg: Config) -> Config:
    """The :data:`QUICK` overlay on a validated config (each section's ``quick()``: coarse grids, few GD steps)."""
    out = dataclasses.replace(cfg, **{name: getattr(cfg, name).quick() for name in SECTIONS})
    _validate(out)
    return out


def config_dir() -> Path:
    """The folder of the shipped configs: ``tuning/`` of a checkout, else the installed copy
    (``sts_jax.configs``). Light: it imports nothing heavy, so the CLI can list and resolve configs before it
    picks MuJoCo's rendering backend."""
    repo = Path(__file__).resolve().parents[2] / "tuning"
    if (repo / "paper.toml").is_file():
        return repo
    # files() of a data-only package may be a MultiplexedPath; a file inside it is a real path.
    return Path(str(importlib.resources.files("sts_jax.configs").joinpath("paper.toml"))).parent


def load(path: str | Path, quick: bool = False) -> Config:
    """Read a TOML file into a validated :class:`Config` (``quick`` applies :data:`QUICK`)."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ConfigError(f"{path}: is a folder, not a config file (name a .toml file)")
        if path.is_file() and path.stat().st_size > MAX_CONFIG_BYTES:
            raise ConfigError(
                f"{path}: {path.stat().st_size} bytes is too large for a config file (at most {MAX_CONFIG_BYTES})"
            )
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {e.start}); save the config as UTF-8 TOML") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read it ({e.strerror or e})") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {' '.join(str(e).split())}") from None
    try:
        return resolve_paths(from_dict(data, quick=quick), path.parent)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


MAX_CONFIG_BYTES = 1_000_000
"""Largest config file read, bytes (a config is a few kB; anything larger is the wrong file)."""

PATH_SUFFIXES = (".xml", ".csv", ".txt", ".sto", ".mot")
"""Values of the sections' ``PATH_KEYS`` (``scenario.model``, ``scenario.reference``,
``run.paper_preset_plants``) ending so (any case) are file paths, resolved against the config file's folder
(as are ``FILE_KEYS``, always a file: ``experiment.realistic_loop``)."""


def _is_path(value: str) -> bool:
    return value.lower().endswith(PATH_SUFFIXES) or "/" in value or "\\" in value


def resolve_paths(cfg: Config, base: Path) -> Config:
    """``cfg`` with relative file paths (the sections' ``PATH_KEYS`` and ``FILE_KEYS``) made absolute against
    ``base``."""

    def fix(v: str, always: bool = False) -> str:
        is_file = bool(v) if always else _is_path(v)
        return str((base / v).resolve()) if is_file and not Path(v).is_absolute() else v

    changes: dict[str, Any] = {}
    for name, cls in SECTIONS.items():
        section = getattr(cfg, name)
        edits: dict[str, Any] = {}
        for key in cls.PATH_KEYS:
            v = getattr(section, key)
            edits[key] = tuple(fix(p) for p in v) if isinstance(v, tuple) else fix(v)
        for key in cls.FILE_KEYS:
            edits[key] = fix(getattr(section, key), always=True)
        if edits:
            changes[name] = dataclasses.replace(section, **edits)
    return dataclasses.replace(cfg, **changes)


def to_dict(cfg: Config) -> dict[str, Any]:
    """The config as nested plain dicts (lists for tuples), as written into ``summary.json``."""
    out = dataclasses.asdict(cfg)
    return {s: {k: list(v) if isinstance(v, tuple) else v for k, v in sec.items()} for s, sec in out.items()}


def with_seed(cfg: Config, seed: int | None, backend: str | None = None) -> Config:
    """``cfg`` with ``run.seed`` and ``scenario.backend`` replaced (``None``: unchanged): the CLI's overrides."""
    if seed is not None:
        check_seed("--seed", seed)
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed))
    if backend is not None:
        if backend not in BACKENDS:
            raise ConfigError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
        cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, backend=backend))
        try:  # the config's own checks, as for the same key in a file or through --set
            _validate(cfg)
        except ConfigError as e:
            raise ConfigError(f"--backend {backend}: {e}") from None
    return cfg


class Override(NamedTuple):
    """One ``--set section.key=value`` of the CLI, parsed (:func:`parse_override`).

    Attributes:
        text: The argument as given (every message about it quotes it).
        section: The ``[section]`` it sets.
        key: The key in that section.
        value: The value, parsed as a TOML value (a string where the text is not one).
    """

    text: str
    section: str
    key: str
    value: Any


def parse_override(text: str) -> Override:
    """Parse one ``--set section.key=value``: the value is read as a TOML value (``0.05``, ``true``, ``inf``,
    ``"exo"``, ``[0.3, 0.7]``); text that is not a TOML value is taken as a string, so a bare word or path
    needs no quotes (``scenario.backend=planar``). The section and key are checked here (with the messages a
    file gets); the value is checked where it is applied, by :func:`with_overrides`, exactly as a file's.

    Raises:
        ConfigError: no ``=``, a key that is not ``section.key``, an unknown section or key, a value over
            several lines; the message starts ``--set <text>:``.
    """
    name, eq, raw = text.partition("=")
    section, dot, key = name.strip().partition(".")
    try:
        if not eq or not dot or not section or not key or "." in key:
            raise ConfigError("expected section.key=value, e.g. weights.w2_per_N2m2s=1e-6")
        _check_sections([section])
        _check_keys(section, SECTIONS[section], [key])
        if "\n" in raw or "\r" in raw:
            raise ConfigError(f"the value of {section}.{key} must be on one line")
    except ConfigError as e:
        raise ConfigError(f"--set {text}: {e}") from None
    raw = raw.strip()
    try:
        value = tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        if raw.startswith(("[", "{", '"', "'")):  # meant as a list, table or quoted string, but not one
            raise ConfigError(
                f"--set {text}: the value of {section}.{key} is not a TOML value (a list is [0.3, 0.7]; strings "
                """need quotes inside it: '["knee"]', and a quoted string needs its closing quote)"""
            ) from None
        value = raw
    return Override(text, section, key, value)


def with_overrides(cfg: Config, overrides: Sequence[Override], quick: bool = False, base: Path | None = None) -> Config:
    """``cfg`` (validated) with each override set, one at a time, each validated exactly as a file's value
    (types, choices, ranges, the sections' own checks, then ``quick``'s overlay, which only coarsens).

    Relative file paths among the values are taken from ``base`` (the working directory by default, where the
    command was typed); the config's own paths are absolute already (:func:`resolve_paths`).

    Raises:
        ConfigError: the first override that the config refuses, as ``--set <text>: <the file's message>``.
    """
    for o in overrides:
        data = _changed_keys(cfg)
        data.setdefault(o.section, {})[o.key] = o.value
        try:
            cfg = resolve_paths(from_dict(data, quick=quick), Path.cwd() if base is None else base)
        except ConfigError as e:
            raise ConfigError(f"--set {o.text}: {e}") from None
    return cfg


def _changed_keys(cfg: Config) -> dict[str, dict[str, Any]]:
    """The keys of ``cfg`` that differ from the defaults, as a file would set them (lists for tuples): what
    :func:`from_dict` turns back into ``cfg`` (a default such as an empty list is not a value a file may write)."""
    out: dict[str, dict[str, Any]] = {}
    for name, cls in SECTIONS.items():
        section, default = getattr(cfg, name), cls()
        for field in dataclasses.fields(section):
            v = getattr(section, field.name)
            if v != getattr(default, field.name):
                out.setdefault(name, {})[field.name] = list(v) if isinstance(v, tuple) else v
    return out
