"""Reading and checking joint-trajectory files (CSV, OpenSim .sto/.mot); writing the shipped reference and
numeric tables in either format (:func:`write_table`, the inverse of :func:`read_table`).

No OpenSim needed: the formats are parsed and written here.

User files
----------
The file type comes from the extension, in any case (``.csv`` or ``.CSV``); ``FILE_SUFFIXES`` lists them.

* CSV (``.csv``, ``.txt``): UTF-8 text (a byte-order mark is allowed); lines starting with ``#`` and blank
  lines are skipped; the first other line is the header, the rest are numbers. Cells are separated by
  commas, or, where the header has no comma, by tabs, or, where it has neither, by runs of spaces.
* OpenSim storage (``.sto``, ``.mot``): ``key=value`` header lines up to a line ``endheader``
  (``inDegrees=yes/no`` is read), then a tab- or space-separated header and numbers.

Accepted column names (case-insensitive):

* time: ``time``, ``time_s``, ``t`` (seconds).
* hip: ``hip_flexion``, ``hip_flex``, ``hip``;
  knee: ``knee_angle``, ``knee_flexion``, ``knee_flex``, ``knee``;
  ankle: ``ankle_angle``, ``ankle_dorsiflexion``, ``ankle_dorsi``, ``ankle_flexion``, ``ankle``.
  Each may carry a side suffix ``_r`` / ``_l`` and then a unit suffix ``_deg`` / ``_rad``
  (e.g. ``knee_angle_r``, ``hip_flex_deg``, ``ankle_angle_l_rad``). An OpenSim state path
  ``/jointset/<joint>/<coordinate>/value`` is read as ``<coordinate>``; ``.../speed`` columns and all
  other columns are ignored.
* A joint given for one side only (or without a side) is used for both legs: the symmetric reference.

Signs: every angle must be flexion / dorsiflexion positive (the paper's convention). Files in another
convention (gait2392's ``knee_angle_r`` is negative in flexion; opensim-core's ``sitToStand_3dof9musc``
is negative in flexion at all three joints) are read with ``signs={"knee": -1, ...}``.

Units: a column's ``_deg`` / ``_rad`` suffix wins; else the caller's ``in_degrees``; else the file's
``inDegrees`` header; a CSV with none of these is refused. The units are then checked against the values,
for the file as a whole (all angle columns of one file must share one unit):

* a column said to be in rad whose |q| exceeds ``RADIAN_LIMIT`` (2 pi) or whose excursion exceeds
  ``MAX_EXCURSION_RAD`` (about 143 deg, more than any sit-to-stand joint travels) is in degrees: refused;
* columns whose units disagree (some deg, some rad) are refused, naming the odd one: the rad ones where a
  column's values exceed 2 pi (the file is in degrees), else the minority;
* a column said to be in degrees beyond ``DEGREE_LIMIT`` (360) is not a joint angle; a file said to be in
  degrees whose largest |angle| is below ``DEGREE_FLOOR`` is in radians: both refused.

Errors: every problem with a file raises :class:`ReferenceFileError` (a ``ValueError``) with a one-line
message naming the file, the problem, and the line / column where there is one.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sts_jax.conventions import JOINT_TYPES, SIDES
from sts_jax.fileio import write_text

JOINTS = JOINT_TYPES
"""Joint order of the three-column (one-side) arrays: ``conventions.JOINT_TYPES``."""

TIME_NAMES = ("time", "time_s", "t")

ANGLE_NAMES: dict[str, tuple[str, ...]] = {
    "hip": ("hip_flexion", "hip_flex", "hip"),
    "knee": ("knee_angle", "knee_flexion", "knee_flex", "knee"),
    "ankle": ("ankle_angle", "ankle_dorsiflexion", "ankle_dorsi", "ankle_flexion", "ankle"),
}

_ALIAS_TO_JOINT = {alias: joint for joint, aliases in ANGLE_NAMES.items() for alias in aliases}

CSV_SUFFIXES = (".csv", ".txt")
STORAGE_SUFFIXES = (".sto", ".mot")
FILE_SUFFIXES = CSV_SUFFIXES + STORAGE_SUFFIXES
"""Extensions of the trajectory files read (compared case-insensitively)."""

RADIAN_LIMIT = 2.0 * math.pi
"""A joint angle claimed to be in rad with |q| above this is taken to be in degrees."""

MAX_EXCURSION_RAD = 2.5
"""A joint angle claimed to be in rad whose range (max - min) exceeds this (143 deg; a sit-to-stand knee
travels about 100 deg) is taken to be in degrees."""

DEGREE_LIMIT = 360.0
"""A joint angle claimed to be in degrees with |q| above this is not a joint angle."""

DEGREE_FLOOR = 3.2
"""A sit-to-stand file claimed to be in degrees whose largest |angle| is below this (about pi) is taken to be
in radians: the knee alone travels about 90 deg."""

MIN_ROWS = 4

MIN_RELATIVE_STEP = 1e-9
"""Smallest time step as a fraction of the file's time span (closer samples make the spline blow up)."""


class ReferenceFileError(ValueError):
    """A trajectory file that cannot be used, with a message naming the problem and where it is."""


@dataclass(frozen=True, eq=False)
class Table:
    """A numeric table read from a file.

    Attributes:
        path: Where it came from.
        columns: Column names as written in the file.
        data: Values, shape ``(rows, len(columns))``.
        lines: 1-based file line number of each data row (for error messages).
        in_degrees: The file's ``inDegrees`` header (``None`` where it has none).
    """

    path: Path
    columns: tuple[str, ...]
    data: np.ndarray
    lines: np.ndarray
    in_degrees: bool | None


def _parse_rows(path: Path, rows: list[tuple[int, list[str]]], columns: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Numbers of the data rows ``(line number, cells)`` and their line numbers."""
    data = np.empty((len(rows), len(columns)))
    for i, (line_no, cells) in enumerate(rows):
        if len(cells) != len(columns):
            raise ReferenceFileError(
                f"{path.name}: line {line_no} has {len(cells)} values but the header has {len(columns)} columns"
            )
        for j, cell in enumerate(cells):
            try:
                data[i, j] = float(cell)
            except ValueError:
                raise ReferenceFileError(
                    f"{path.name}: line {line_no}, column {columns[j]!r}: cannot read {_short(cell)!r} as a number"
                ) from None
    return data, np.array([r[0] for r in rows], dtype=int)


def _short(s: str, n: int = 40) -> str:
    """``s`` cut to ``n`` characters for a one-line message."""
    return s if len(s) <= n else s[: n - 3] + "..."


def file_kind(path: str | os.PathLike) -> str:
    """``"csv"`` or ``"storage"`` from the extension (any case).

    Raises:
        ReferenceFileError: another extension; the message lists the accepted ones.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in CSV_SUFFIXES:
        return "csv"
    if suffix in STORAGE_SUFFIXES:
        return "storage"
    raise ReferenceFileError(
        f"{path.name}: unsupported file type {path.suffix or '(no extension)'!r}; accepted: "
        f"{', '.join(FILE_SUFFIXES)} (any case)"
    )


MAX_FILE_BYTES = 64 * 2**20
"""Largest trajectory file read, bytes (64 MiB: about 5 minutes of a 1 kHz table of every joint's q, q' and q''
at 10 digits, 60 times the shipped reference's 4 s). A larger file is refused before it is read: parsing
takes about 12 times its size in memory."""


def read_text(path: str | os.PathLike) -> str:
    """The text of a trajectory file (UTF-8, optional byte-order mark).

    Raises:
        ReferenceFileError: no such file (``reference file not found: PATH``), a directory, unreadable,
            larger than :data:`MAX_FILE_BYTES`, binary or not UTF-8.
    """
    path = Path(path)
    try:
        size = path.stat().st_size if path.is_file() else 0
        if size > MAX_FILE_BYTES:
            raise ReferenceFileError(
                f"{path.name}: {size / 2**20:.1f} MiB, more than the {MAX_FILE_BYTES // 2**20} MiB a trajectory file "
                "may hold; resample or cut it (the reference is resampled to the physics rate anyway)"
            )
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ReferenceFileError(f"reference file not found: {path}") from None
    except IsADirectoryError:
        raise ReferenceFileError(f"{path}: is a directory, not a trajectory file") from None
    except OSError as e:
        raise ReferenceFileError(f"{path}: cannot read the file ({e.strerror or e})") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ReferenceFileError(f"{path.name}: UTF-16 text; save the file as UTF-8 (or plain ASCII) text")
    if b"\x00" in raw:
        line = raw.count(b"\n", 0, raw.index(b"\x00")) + 1
        raise ReferenceFileError(
            f"{path.name}: line {line} holds a NUL byte: a binary file, not a text {'/'.join(FILE_SUFFIXES)} file"
        )
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        raise ReferenceFileError(
            f"{path.name}: line {line}: byte 0x{raw[e.start]:02x} is not UTF-8 text; save the file as UTF-8 "
            "(or plain ASCII) text"
        ) from None


_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def read_table(path: str | os.PathLike) -> Table:
    """Read a CSV (.csv/.txt) or OpenSim .sto/.mot file into a ``Table`` (no checks beyond the format).

    Raises:
        ReferenceFileError: no such file, an unknown extension, not text, unreadable format (no header,
            ragged rows, non-numbers, no ``endheader``).
    """
    path = Path(path)
    try:
        exists = path.exists()
    except OSError as e:  # a name the system refuses to look up (too long, say)
        raise ReferenceFileError(f"{path}: cannot read the file ({e.strerror or e})") from None
    if not exists:
        raise ReferenceFileError(f"reference file not found: {path}")
    storage = file_kind(path) == "storage"
    text = _LINE_BREAK.split(read_text(path))
    in_degrees = None
    start = 0
    if storage:
        for i, line in enumerate(text):
            key, _, value = line.strip().partition("=")
            if key.strip().lower() == "indegrees":
                in_degrees = value.strip().lower() in ("yes", "true", "1")
            if line.strip().lower() == "endheader":
                start = i + 1
                break
        else:
            raise ReferenceFileError(f"{path.name}: no 'endheader' line; not an OpenSim .sto/.mot file")
    body = [
        (i + 1, line)
        for i, line in enumerate(text[start:], start=start)
        if line.strip() and not (not storage and line.lstrip().startswith("#"))
    ]
    if not body:
        raise ReferenceFileError(f"{path.name}: no header line with column names")
    header = body[0][1].strip()
    if storage:

        def split(s: str) -> list[str]:
            return s.split("\t") if "\t" in s else s.split()
    else:
        sep = "," if "," in header else "\t" if "\t" in header else None

        def split(s: str) -> list[str]:
            return s.split(sep)

    columns = tuple(c.strip() for c in split(header))
    rows = [(n, [c.strip() for c in split(line.strip())]) for n, line in body[1:]]
    data, lines = _parse_rows(path, rows, columns)
    return Table(path, columns, data, lines, in_degrees)


def format_rows(data: np.ndarray, fmt: str = "%.10g") -> list[str]:
    """The rows of a numeric table (shape ``(rows, columns)``) as tab-separated text, each number printed with
    ``fmt``: what :func:`write_table` writes (format once, write several files)."""
    data = np.asarray(data, dtype=float)
    if data.ndim != 2:
        raise ValueError(f"a table is 2-D, got shape {data.shape}")
    row = "\t".join([fmt] * data.shape[1])
    return [row % tuple(r) for r in data.tolist()]


def write_table(
    path: str | os.PathLike,
    columns: Sequence[str],
    data: np.ndarray | Sequence[str],
    *,
    name: str = "",
    in_degrees: bool | None = None,
    metadata: Mapping[str, str] | None = None,
    comments: Sequence[str] = (),
    fmt: str = "%.10g",
) -> Path:
    """Write a numeric table as CSV (``.csv``/``.txt``) or OpenSim storage (``.sto``/``.mot``), atomically;
    :func:`read_table` reads it back (and OpenSim's ``TimeSeriesTable`` reads the storage form).

    Storage: the table's ``name`` line, ``version=1``, ``nRows``, ``nColumns``, ``inDegrees`` (when given), one
    ``key=value`` line per ``metadata`` entry, the ``comments`` as free lines, ``endheader``, then the
    tab-separated header and rows (OpenSim keeps the free lines as the table's ``header`` metadata). CSV: the
    ``name``, ``comments`` and ``metadata`` (``key: value``) as ``#`` lines, then comma-separated header and rows.

    Args:
        path: Target file; the extension chooses the format (any case).
        columns: Column names (no tab, comma or newline), the first usually ``time``.
        data: Values, shape ``(rows, len(columns))``, or those rows already formatted by :func:`format_rows`.
        name: First line of the file (storage) or first comment (CSV).
        in_degrees: The storage header's ``inDegrees=yes/no`` (``None``: no such line; CSV: not written).
        metadata: Extra header entries: ``key`` without ``=``, ``value`` without ``=`` (storage), no newlines.
        comments: Free header lines (no newlines; in storage none may be ``endheader`` or hold ``=``).
        fmt: printf format of every number (``"%.10g"``: 10 significant digits) when ``data`` is numbers.

    Returns:
        The path written.

    Raises:
        ValueError: a shape mismatch, or a name, key, value or comment that the format cannot hold.
    """
    path = Path(path)
    storage = file_kind(path) == "storage"
    if isinstance(data, np.ndarray) and (data.ndim != 2 or data.shape[1] != len(columns)):
        raise ValueError(f"data has shape {data.shape} but there are {len(columns)} columns")
    rows = format_rows(data, fmt) if isinstance(data, np.ndarray) else list(data)
    if any(r.count("\t") != len(columns) - 1 for r in rows):
        raise ValueError(f"a formatted row does not have the {len(columns)} values of the {len(columns)} columns")
    bad = [c for c in columns if not c or any(ch in c for ch in "\t,\r\n")]
    if bad:
        raise ValueError(f"column names must be non-empty without tabs, commas or newlines: {bad}")
    meta = dict(metadata or {})
    texts = [name, *comments, *meta, *meta.values()]
    if any("\n" in x or "\r" in x for x in texts) or any("=" in k or not k for k in meta):
        raise ValueError("header lines, metadata keys and values cannot hold newlines; keys not '=' either")
    if storage and any("=" in x or x.strip().lower() == "endheader" for x in [*comments, *meta.values()]):
        raise ValueError("a storage file's free header lines and metadata values cannot hold '=' or be 'endheader'")
    if storage:
        lines = [name or path.stem, "version=1", f"nRows={len(rows)}", f"nColumns={len(columns)}"]
        if in_degrees is not None:
            lines.append(f"inDegrees={'yes' if in_degrees else 'no'}")
        lines += [f"{k}={v}" for k, v in meta.items()]
        lines += [*comments, "endheader", "\t".join(columns), *rows]
    else:
        lines = [f"# {x}" for x in ([name] if name else []) + list(comments)]
        lines += [f"# {k}: {v}" for k, v in meta.items()]
        lines += [",".join(columns), *(r.replace("\t", ",") for r in rows)]
    return write_text(path, "\n".join(lines) + "\n")


def _classify(name: str) -> tuple[str, str | None, str | None] | None:
    """Map a column name to ``(joint, side, unit)``, or ``None`` if it is not a joint angle."""
    s = name.strip().lower()
    if "/" in s:
        parts = [p for p in s.split("/") if p]
        if len(parts) < 2 or parts[-1] != "value":
            return None
        s = parts[-2]
    unit = None
    for suffix in ("_deg", "_rad"):
        if s.endswith(suffix):
            unit, s = suffix[1:], s[: -len(suffix)]
            break
    side = None
    for sd in SIDES:
        if s.endswith("_" + sd):
            side, s = sd, s[:-2]
            break
    joint = _ALIAS_TO_JOINT.get(s)
    return None if joint is None else (joint, side, unit)


def _accepted_names() -> str:
    return "; ".join(f"{j}: {', '.join(a)}" for j, a in ANGLE_NAMES.items())


@dataclass(frozen=True)
class _Column:
    """One angle column picked for the reference, with its claimed unit and where the claim comes from."""

    joint: str
    index: int
    name: str
    deg: bool
    source: str  # "suffix", "argument" or "header"
    peak: float  # max |value|, file units
    excursion: float  # max - min, file units

    def claim(self) -> str:
        unit = "degrees" if self.deg else "radians"
        return {
            "suffix": f"its name says {unit}",
            "argument": f"in_degrees={self.deg}",
            "header": f"inDegrees={'yes' if self.deg else 'no'}",
        }[self.source]

    def fix(self) -> str:
        return {
            "suffix": f"rename column {self.name!r}",
            "argument": f"set scenario.reference_units = {'rad' if self.deg else 'deg'!r} "
            f"(in_degrees={not self.deg} in the library)",
            "header": f"fix the inDegrees header or set scenario.reference_units = "
            f"{'rad' if self.deg else 'deg'!r} (in_degrees={not self.deg})",
        }[self.source]


def _names(cols: Sequence[_Column]) -> str:
    return ", ".join(repr(c.name) for c in cols)


def _check_units(name: str, columns: Sequence[_Column]) -> None:
    """The unit checks of the module docstring, for all angle columns of one file together."""
    # unique columns (one file column may serve both sides)
    cols = list({c.index: c for c in columns}.values())
    for c in cols:
        if c.deg and c.peak > DEGREE_LIMIT:
            raise ReferenceFileError(
                f"{name}: column {c.name!r} reaches |q| = {c.peak:g} deg (> {DEGREE_LIMIT:g}): not a joint angle"
            )
    rad = [c for c in cols if not c.deg]
    deg = [c for c in cols if c.deg]
    for c in rad:
        if c.peak > RADIAN_LIMIT or c.excursion > MAX_EXCURSION_RAD:
            what = (
                f"reaches |q| = {c.peak:g} (> 2 pi rad)"
                if c.peak > RADIAN_LIMIT
                else f"spans {c.excursion:g} rad (> {MAX_EXCURSION_RAD:g} rad = "
                f"{math.degrees(MAX_EXCURSION_RAD):.0f} deg, implausible for a sit-to-stand)"
            )
            others = [o for o in rad if o is not c]
            also = f"; also said to be in radians: {_names(others)}" if others else ""
            claim = "the units say radians" if c.source == "suffix" else c.claim()
            raise ReferenceFileError(
                f"{name}: values look like degrees but {claim}: "
                f"column {c.name!r} {what}, so the file's angles are in degrees{also}; {c.fix()}"
            )
    if rad and deg:
        clearly_deg = [c for c in deg if c.peak > RADIAN_LIMIT]
        if clearly_deg:
            odd, rest = rad, deg
        elif all(c.peak < DEGREE_FLOOR for c in deg):
            odd, rest = deg, rad
        else:
            odd, rest = (rad, deg) if len(rad) <= len(deg) else (deg, rad)
        o = odd[0]
        raise ReferenceFileError(
            f"{name}: columns disagree in units: {_names(odd)} in {'degrees' if o.deg else 'radians'} "
            f"({o.claim()}; peak |q| = {max(c.peak for c in odd):g}) but {_names(rest)} in "
            f"{'degrees' if rest[0].deg else 'radians'} (peak |q| = {max(c.peak for c in rest):g}); the angles of "
            f"one file must share one unit: {o.fix()}"
        )
    if deg and not rad:
        top = max(deg, key=lambda c: c.peak)
        if top.peak < DEGREE_FLOOR:
            raise ReferenceFileError(
                f"{name}: values look like radians but the units say degrees (inDegrees=yes or _deg): "
                f"the largest |angle| is {top.peak:g} (column {top.name!r}), too small for a sit-to-stand; "
                f"{top.fix()}"
            )


def angles_from_table(
    table: Table,
    *,
    in_degrees: bool | None = None,
    signs: Mapping[str, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pick time and hip/knee/ankle angles of both sides out of a table and check them.

    Args:
        table: From ``read_table``.
        in_degrees: Units of angle columns without a ``_deg``/``_rad`` suffix; ``None`` uses the file's
            ``inDegrees`` header.
        signs: Multipliers applied to the file's values per joint (``"hip"``, ``"knee"``, ``"ankle"``),
            e.g. ``{"knee": -1}`` for a flexion-negative knee. Default: all +1.

    Returns:
        ``(t, q)``: time in s, shape ``(N,)``; flexion-positive angles in rad, shape ``(N, 6)`` ordered
        ``[hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l]``.

    Raises:
        ReferenceFileError: missing time or angle columns, ambiguous columns, NaN/inf, time not strictly
            increasing, too few rows, units contradicting the magnitudes or each other, an angle of the
            wrong sign.
        ValueError: bad ``signs`` (an argument, not the file).
    """
    name = table.path.name
    signs = dict(signs or {})
    unknown = set(signs) - set(JOINTS)
    if unknown:
        raise ValueError(f"signs: unknown joint(s) {sorted(unknown)}; use {JOINTS}")
    for joint, sign in signs.items():
        try:
            ok = math.isfinite(float(sign)) and float(sign) != 0.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"signs[{joint!r}] must be a finite non-zero number (usually -1), got {sign!r}")
    if in_degrees is not None and in_degrees not in (True, False):
        raise ValueError(f"in_degrees must be True, False or None, got {in_degrees!r}")
    lower = [c.strip().lower() for c in table.columns]
    time_idx = next((lower.index(n) for n in TIME_NAMES if n in lower), None)
    found: dict[tuple[str, str | None], tuple[int, str | None]] = {}
    for idx, col in enumerate(table.columns):
        cls = _classify(col)
        if cls is None:
            continue
        joint, side, unit = cls
        if (joint, side) in found:
            other = table.columns[found[(joint, side)][0]]
            raise ReferenceFileError(
                f"{name}: columns {other!r} and {col!r} both give {joint}{'_' + side if side else ''}; keep one"
            )
        found[(joint, side)] = (idx, unit)
    missing = [j for j in JOINTS if not any(k[0] == j for k in found)]
    if time_idx is None:
        missing.insert(0, "time")
    if missing:
        raise ReferenceFileError(
            f"{name}: missing column(s) for {', '.join(missing)}. Accepted names: time: "
            f"{', '.join(TIME_NAMES)}; {_accepted_names()} (optionally with _r/_l and _deg/_rad suffixes). "
            f"Columns found: {_short(', '.join(table.columns), 200)}"
        )
    assert time_idx is not None
    if table.data.shape[0] < MIN_ROWS:
        raise ReferenceFileError(f"{name}: {table.data.shape[0]} data rows; at least {MIN_ROWS} are needed")

    picks: list[tuple[str, int, str | None]] = []  # (joint, column index, unit) in model order
    for side in SIDES:
        other = "l" if side == "r" else "r"
        for joint in JOINTS:
            key = next(k for k in ((joint, side), (joint, None), (joint, other)) if k in found)
            picks.append((joint, *found[key]))

    used: list[int] = sorted({time_idx, *(p[1] for p in picks)})
    bad = ~np.isfinite(table.data[:, used])
    if bad.any():
        row, col = np.argwhere(bad)[0]
        value = table.data[row, used[col]]
        raise ReferenceFileError(
            f"{name}: {'NaN' if np.isnan(value) else value} in column {table.columns[used[col]]!r} "
            f"at line {table.lines[row]}"
        )
    t = table.data[:, time_idx].copy()
    with np.errstate(over="ignore", invalid="ignore"):
        steps = np.diff(t)
    if not (steps > 0).all():
        i = int(np.argmax(~(steps > 0))) + 1
        raise ReferenceFileError(
            f"{name}: time is not strictly increasing at line {table.lines[i]} (t = {t[i]:g} s after {t[i - 1]:g} s)"
        )
    with np.errstate(over="ignore"):
        span = t[-1] - t[0]
    if not np.isfinite(span):
        raise ReferenceFileError(f"{name}: the time column runs from {t[0]:g} to {t[-1]:g} s: not a time span")
    if steps.min() < MIN_RELATIVE_STEP * span:
        i = int(np.argmin(steps)) + 1
        raise ReferenceFileError(
            f"{name}: time steps too close together at line {table.lines[i]} (t = {t[i]:.17g} s after "
            f"{t[i - 1]:.17g} s, {steps[i - 1]:g} s of a {span:g} s file); remove the duplicate sample"
        )

    columns: list[_Column] = []
    for joint, idx, unit in picks:
        col = table.columns[idx]
        if unit is not None:
            deg, source = unit == "deg", "suffix"
        elif in_degrees is not None:
            deg, source = bool(in_degrees), "argument"
        elif table.in_degrees is not None:
            deg, source = table.in_degrees, "header"
        else:
            raise ReferenceFileError(
                f"{name}: cannot tell the units of column {col!r}; name it with a _deg or _rad suffix "
                f"or set scenario.reference_units = 'deg' or 'rad' (in_degrees=True/False in the library)"
            )
        values = table.data[:, idx]
        with np.errstate(over="ignore"):
            excursion = float(np.max(values) - np.min(values))
        columns.append(_Column(joint, idx, col, deg, source, float(np.max(np.abs(values))), excursion))
    _check_units(name, columns)

    q = np.empty((t.size, len(columns)))
    for k, c in enumerate(columns):
        values = table.data[:, c.index]
        q[:, k] = float(signs.get(c.joint, 1.0)) * (np.radians(values) if c.deg else values)
    for k, c in enumerate(columns):
        if c.joint in ("hip", "knee") and q[:, k].max() < 0.0 and q[:, k].min() < -math.radians(10.0):
            if float(signs.get(c.joint, 1.0)) < 0:
                fix = (
                    f"the sign was flipped (signs={{{c.joint!r}: -1}}): remove {c.joint!r} from scenario.reference_flip"
                )
            else:
                fix = (
                    f"if the file uses the opposite sign, set scenario.reference_flip = [{c.joint!r}] in the config "
                    f"(signs={{{c.joint!r}: -1}} in the library)"
                )
            raise ReferenceFileError(
                f"{name}: column {c.name!r} is negative throughout (min "
                f"{math.degrees(q[:, k].min()):.1f} deg) but {c.joint} angles must be flexion-positive; {fix}"
            )
    return t, q


_SHIPPED_ANGLES = ("hip_flexion", "knee_flexion", "ankle_dorsiflexion")
SHIPPED_COLUMNS = (
    ("time_s", "t", None),
    *((f"{n}_deg", "q", i) for i, n in enumerate(_SHIPPED_ANGLES)),
    *((f"{n}_vel_deg_s", "qd", i) for i, n in enumerate(_SHIPPED_ANGLES)),
    *((f"{n}_acc_deg_s2", "qdd", i) for i, n in enumerate(_SHIPPED_ANGLES)),
)
"""Columns of a shipped reference CSV: (name, array, joint index). Degrees, flexion positive."""


def write_reference(
    csv_path: str | os.PathLike,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    meta: Mapping,
    comments: Sequence[str] = (),
) -> None:
    """Write a processed one-side reference as CSV (degrees) plus a JSON sidecar of the same stem.

    Args:
        csv_path: Output CSV path; the sidecar is ``csv_path`` with suffix ``.json``.
        t: Time, shape ``(N,)``, s.
        q: Hip/knee/ankle angles, shape ``(N, 3)``, rad, flexion positive (converted to degrees in the file).
        qd: Their velocities, shape ``(N, 3)``, rad/s.
        qdd: Their accelerations, shape ``(N, 3)``, rad/s^2.
        meta: JSON-serialisable provenance (written to the sidecar).
        comments: Extra ``#`` header lines.
    """
    csv_path = Path(csv_path)
    arrays = {"t": np.asarray(t), "q": np.degrees(q), "qd": np.degrees(qd), "qdd": np.degrees(qdd)}
    cols = [arrays[a] if i is None else arrays[a][:, i] for _, a, i in SHIPPED_COLUMNS]
    table = np.column_stack(cols)
    lines = [f"# {c}" for c in comments]
    lines.append(
        "# units: time s; angles deg; velocities deg/s; accelerations deg/s^2; "
        "flexion/dorsiflexion positive; one side (the reference is symmetric)"
    )
    lines.append(f"# provenance: {csv_path.with_suffix('.json').name}")
    lines.append(",".join(name for name, _, _ in SHIPPED_COLUMNS))
    fmt = ["%.3f"] + ["%.10g"] * (table.shape[1] - 1)
    lines += [",".join(f % v for f, v in zip(fmt, row)) for row in table]
    write_text(csv_path.with_suffix(".json"), json.dumps(meta, indent=2, sort_keys=False) + "\n")
    write_text(csv_path, "\n".join(lines) + "\n")


def read_reference(
    csv_path: str | os.PathLike,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
    """Read a CSV written by ``write_reference`` and its sidecar.

    Returns:
        ``(t, q, qd, qdd, meta)``: time in s ``(N,)``; angles, velocities, accelerations ``(N, 3)`` in rad,
        rad/s, rad/s^2 (hip, knee, ankle; flexion positive); the sidecar's dict (empty if absent).
    """
    csv_path = Path(csv_path)
    table = read_table(csv_path)
    names = [name for name, _, _ in SHIPPED_COLUMNS]
    if table.columns != tuple(names):
        raise ReferenceFileError(f"{csv_path.name}: not a shipped reference file (columns {table.columns})")
    d = table.data
    t, q, qd, qdd = d[:, 0], np.radians(d[:, 1:4]), np.radians(d[:, 4:7]), np.radians(d[:, 7:10])
    sidecar = csv_path.with_suffix(".json")
    try:
        meta = json.loads(sidecar.read_text(encoding="utf-8")) if sidecar.exists() else {}
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ReferenceFileError(f"{sidecar.name}: cannot read the provenance sidecar ({e})") from None
    return t, q, qd, qdd, meta
