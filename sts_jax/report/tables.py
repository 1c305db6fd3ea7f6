"""Tables of results and the side-by-side comparison with the paper (its Tables 4-5; the docs' Results page).

Everything here works on plain Python / numpy data, never prints, and writes files atomically (a temp file
in the target directory, then ``os.replace``), so an interrupted run never leaves a half-written result.

A per-controller *summary* (as built by the tuning job) is::

    {"joints": {joint: {"rmse_deg", "mae_deg", "peak_error_deg", "overshoot_pct", "rise_time_s",
                        "settling_time_s", "peak_torque_Nm"}},
     "rmse_total_deg": float, "effort_N2m2s": float, "J": float, "diverged": bool,
     "rmse_side_deg": {"r": [hip, knee, ankle], "l": [hip, knee, ankle]}}

with joints named as in :data:`sts_jax.conventions.JOINTS`, angles in degrees (flexion positive), times in s,
torques in N m. Values may be NaN (e.g. a settling time that is never reached): NaN is written as ``n/a``
in Markdown, as an empty cell in CSV and as ``null`` in JSON.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sts_jax.controllers.registry import CONTROLLER_NAMES as CONTROLLERS
from sts_jax.conventions import JOINT_TYPES, JOINTS, SIDES
from sts_jax.fileio import write_bytes, write_text  # noqa: F401  (re-exported)
from sts_jax.paper import PAPER_RESULTS, PAPER_RMSE_REDUCTION_PCT  # noqa: F401  (re-exported)

JOINT_METRICS: tuple[str, ...] = (
    "rmse_deg",
    "mae_deg",
    "peak_error_deg",
    "overshoot_pct",
    "rise_time_s",
    "settling_time_s",
    "peak_torque_Nm",
)
"""Per-joint metric keys of a summary, in table order."""

SUMMARY_METRICS: tuple[str, ...] = ("rmse_total_deg", "effort_N2m2s", "J", "diverged")
"""Per-controller keys of a summary, in table order."""

METRIC_LABELS: dict[str, str] = {
    "rmse_deg": "RMSE (deg)",
    "mae_deg": "MAE (deg)",
    "peak_error_deg": "peak |error| (deg)",
    "overshoot_pct": "overshoot (%)",
    "rise_time_s": "rise time (s)",
    "settling_time_s": "settling time (s)",
    "peak_torque_Nm": "peak |torque| (N m)",
    "rmse_total_deg": "RMSE total (deg)",
    "effort_N2m2s": "effort (N^2 m^2 s)",
    "J": "J_c",
    "diverged": "diverged",
}
"""Human-readable names with units, for table headers and plot axes."""

SIDE_NOTE = (
    "sts_jax values per joint type are the mean of the right and left sides "
    "(the plant and the reference are left/right symmetric)."
)
"""The paper comparison's note where the sides agree (:func:`side_note`)."""

SIDE_TOLERANCE_DEG = 1e-4
"""Largest right/left RMSE difference, deg, still reported as the sides agreeing: rounding makes a symmetric
plant's sides differ by ~1e-9 deg in float64; 1e-4 deg is invisible in every table."""


def side_rmse(summary: Mapping) -> dict[str, list[float]]:
    """A controller summary's RMSE per joint type on each side, deg: ``{"r": [hip, knee, ankle], "l": [...]}``
    (NaN where a joint is missing)."""
    return {s: [joint_type_value(summary, "rmse_deg", jt, s) for jt in JOINT_TYPES] for s in SIDES}


def sides_summary(controllers: Mapping[str, Mapping], reference_symmetric: bool) -> dict[str, Any]:
    """Whether a study's right and left sides differ: ``reference_symmetric`` (the reference's right and left
    columns are equal), ``max_rmse_diff_deg`` (the largest |RMSE right - RMSE left| over controllers and
    joint types) and ``differ`` (the reference is asymmetric, or that difference exceeds
    :data:`SIDE_TOLERANCE_DEG`)."""
    diffs = [
        abs(r - left)
        for c in controllers.values()
        for r, left in zip(*side_rmse(c).values())
        if math.isfinite(r) and math.isfinite(left)
    ]
    worst = max(diffs, default=0.0)
    return {
        "reference_symmetric": bool(reference_symmetric),
        "max_rmse_diff_deg": worst,
        "differ": (not reference_symmetric) or worst > SIDE_TOLERANCE_DEG,
        "tolerance_deg": SIDE_TOLERANCE_DEG,
    }


def side_note(sides: Mapping[str, Any] | None) -> str:
    """How the paper comparison combines the sides: :data:`SIDE_NOTE` where they agree (or nothing is known),
    else what differs and where the per-side numbers are."""
    if not sides or not sides.get("differ"):
        return SIDE_NOTE
    why = (
        "the reference is left/right asymmetric"
        if not sides.get("reference_symmetric", True)
        else f"the results differ by up to {sides['max_rmse_diff_deg']:.3g} deg"
    )
    return (
        "sts_jax values per joint type are the mean of the right and left sides, which are not the same here "
        f"({why}); the RMSE per side table gives each side."
    )


def side_rows(controllers: Mapping[str, Mapping]) -> list[dict[str, Any]]:
    """One row per controller and side: ``{"controller", "side", "hip", "knee", "ankle"}``, RMSE in deg."""
    names = {"r": "right", "l": "left"}
    return [
        {"controller": name, "side": names[side], **dict(zip(JOINT_TYPES, values))}
        for name, c in controllers.items()
        for side, values in side_rmse(c).items()
    ]


# --------------------------------------------------------------------------------------------- writing
# write_bytes / write_text are re-exported from sts_jax.fileio (atomic writes).
def to_jsonable(obj: Any) -> Any:
    """Convert ``obj`` to JSON-ready Python: numpy/JAX scalars and arrays to numbers and lists,
    tuples to lists, paths to strings, NaN and +-inf to ``None``.

    Raises:
        TypeError: for objects with no JSON meaning.
    """
    if obj is None or isinstance(obj, (str, bool)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if hasattr(obj, "_asdict"):  # NamedTuple
        return to_jsonable(obj._asdict())
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray) or hasattr(obj, "__array__"):
        arr = np.asarray(obj)
        if arr.dtype.kind not in "biufU":
            raise TypeError(f"cannot convert an array of dtype {arr.dtype} to JSON")
        return to_jsonable(arr.tolist()) if arr.ndim else to_jsonable(arr.item())
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def write_json(path: str | os.PathLike, obj: Any, indent: int = 2) -> Path:
    """Write ``obj`` as strict JSON (NaN/inf as ``null``) atomically.

    The object is serialised completely before the file is touched, so a failure leaves any previous file
    intact. Returns the path.
    """
    text = json.dumps(to_jsonable(obj), indent=indent, allow_nan=False)
    return write_text(path, text + "\n")


# --------------------------------------------------------------------------------------------- tables
def _num(x: Any) -> float:
    """A value as float, NaN for missing/None."""
    if x is None:
        return float("nan")
    return float(x)


def _is_missing(v: Any) -> bool:
    return v is None or (isinstance(v, (float, np.floating)) and not math.isfinite(v))


def metrics_table(controllers: Mapping[str, Mapping]) -> list[dict]:
    """One row per controller and joint: ``{"controller", "joint", *JOINT_METRICS}``.

    Joints come in :data:`JOINTS` order; a metric missing from a summary is NaN.
    """
    rows = []
    for name, summary in controllers.items():
        joints = summary.get("joints", {})
        for joint in JOINTS:
            if joint not in joints:
                continue
            rows.append({"controller": name, "joint": joint, **{m: _num(joints[joint].get(m)) for m in JOINT_METRICS}})
    return rows


def summary_table(controllers: Mapping[str, Mapping]) -> list[dict]:
    """One row per controller: ``{"controller", "rmse_total_deg", "effort_N2m2s", "J", "diverged"}``."""
    return [
        {
            "controller": name,
            "rmse_total_deg": _num(s.get("rmse_total_deg")),
            "effort_N2m2s": _num(s.get("effort_N2m2s")),
            "J": _num(s.get("J")),
            "diverged": bool(s.get("diverged", False)),
        }
        for name, s in controllers.items()
    ]


def _columns(rows: Sequence[Mapping], columns: Sequence[str] | None) -> list[str]:
    if columns is not None:
        return list(columns)
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    return cols


def write_csv(path: str | os.PathLike, rows: Sequence[Mapping], columns: Sequence[str] | None = None) -> Path:
    """Write ``rows`` (dicts) as CSV atomically; NaN/None become empty cells, floats keep full precision.

    Args:
        path: Target file.
        rows: Table rows.
        columns: Column order (default: keys in first-seen order).
    """
    cols = _columns(rows, columns)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)

    def cell(v):
        if _is_missing(v):
            return ""
        return repr(float(v)) if isinstance(v, (float, np.floating)) else v

    for r in rows:
        w.writerow([cell(r.get(c)) for c in cols])
    return write_text(path, buf.getvalue())


def format_value(v: Any, float_fmt: str = ".3f") -> str:
    """A cell for Markdown: ``n/a`` for NaN/inf/None, ``yes``/``no`` for bools, ``float_fmt`` for floats."""
    if _is_missing(v):
        return "n/a"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (float, np.floating)):
        return format(float(v), float_fmt)
    return str(v)


def markdown_table(
    rows: Sequence[Mapping],
    columns: Sequence[str] | None = None,
    float_fmt: str | Mapping[str, str] = ".3f",
    headers: Mapping[str, str] | None = None,
) -> str:
    """Render rows as a GitHub Markdown table.

    Args:
        rows: Table rows (dicts).
        columns: Column keys in order (default: keys in first-seen order).
        float_fmt: Format spec for floats, or a mapping column -> spec (missing columns use ``".3f"``).
        headers: Optional header text per column key (default: the key itself).

    Returns:
        The table, ending with a newline.
    """
    cols = _columns(rows, columns)
    headers = headers or {}
    fmt = (lambda c: float_fmt.get(c, ".3f")) if isinstance(float_fmt, Mapping) else (lambda c: float_fmt)
    lines = ["| " + " | ".join(headers.get(c, c) for c in cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(format_value(r.get(c), fmt(c)) for c in cols) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------- paper
def joint_type_value(summary: Mapping, metric: str, joint_type: str, side: str = "mean") -> float:
    """A summary's metric for one joint type: right (``"r"``), left (``"l"``) or their mean (``"mean"``).

    NaN when the value is missing; the mean is NaN if either side is NaN.
    """
    joints = summary.get("joints", {})
    sides = SIDES if side == "mean" else (side,)
    vals = [_num(joints.get(f"{joint_type}_{s}", {}).get(metric)) for s in sides]
    return float(np.mean(vals))


def paper_comparison(controllers: Mapping[str, Mapping]) -> list[dict]:
    """Our numbers next to every number of :data:`PAPER_RESULTS`.

    Returns:
        One row per paper number: ``{"metric", "controller", "joint", "paper", "sts_jax", "ratio"}``, with
        ``joint`` a joint type, ``sts_jax`` the mean of our right and left sides (NaN if the controller is
        absent) and ``ratio = sts_jax / paper``.
    """
    rows = []
    for metric, by_ctrl in PAPER_RESULTS.items():
        for ctrl, by_joint in by_ctrl.items():
            for jt, paper in by_joint.items():
                ours = joint_type_value(controllers[ctrl], metric, jt) if ctrl in controllers else float("nan")
                rows.append(
                    {
                        "metric": metric,
                        "controller": ctrl,
                        "joint": jt,
                        "paper": paper,
                        "sts_jax": ours,
                        "ratio": ours / paper,
                    }
                )
    return rows


def paper_comparison_markdown(
    rows: Sequence[Mapping], float_fmt: str = ".3g", sides: Mapping[str, Any] | None = None
) -> str:
    """Side-by-side Markdown table of :func:`paper_comparison` rows: one line per metric and joint type,
    ``paper``, ``sts_jax`` and ``ratio`` (sts_jax / paper) columns per controller (``—`` where the paper
    gives no number), and a note on how the sides are combined (:func:`side_note` of ``sides``, a
    :func:`sides_summary`)."""
    ctrls = [c for c in CONTROLLERS if any(r["controller"] == c for r in rows)]
    ctrls += sorted({r["controller"] for r in rows} - set(ctrls))
    cell = {(r["metric"], r["joint"], r["controller"]): r for r in rows}
    keys = list(dict.fromkeys((r["metric"], r["joint"]) for r in rows))
    header = ["metric", "joint"] + [f"{c} {w}" for c in ctrls for w in ("paper", "sts_jax", "ratio")]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for metric, jt in keys:
        cells = [METRIC_LABELS.get(metric, metric), jt]
        for c in ctrls:
            r = cell.get((metric, jt, c))
            cells += (
                ["—", "—", "—"] if r is None else [format_value(r[k], float_fmt) for k in ("paper", "sts_jax", "ratio")]
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n" + side_note(sides) + "\n"


def rmse_reduction(controllers: Mapping[str, Mapping], baseline: str, target: str = "Hybrid") -> float:
    """Largest RMSE reduction (%) of ``target`` below ``baseline`` over joint types (sides averaged),
    comparable with :data:`PAPER_RMSE_REDUCTION_PCT`."""
    red = [
        100.0
        * (
            1.0
            - joint_type_value(controllers[target], "rmse_deg", jt)
            / joint_type_value(controllers[baseline], "rmse_deg", jt)
        )
        for jt in JOINT_TYPES
    ]
    return float(np.nanmax(red)) if np.isfinite(red).any() else float("nan")
