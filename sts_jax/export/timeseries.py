"""A rollout's time series as files: ``rollouts/<controller>.sto`` (OpenSim storage) and ``.csv`` (tidy).

One row per 1 / :data:`RATE_HZ` s (every control sample at or below that rate; 100 Hz by default, a tenth of
the 1 kHz loop: motion analysis' usual rate, and files of ~0.1 MB), the same numbers in both files, written by
:func:`sts_jax.reference.io.write_table`
and read back by :func:`read` (through :func:`sts_jax.reference.io.read_table`, the package's reader; OpenSim's
``TimeSeriesTable`` reads the ``.sto``). Columns (``.sto`` name / ``.csv`` name, unit), per joint:

* ``time`` / ``time_s`` (s): time of the control sample;
* ``hip_flexion_r`` / ``hip_flexion_r_deg`` (deg): joint angle q;
* ``hip_flexion_r_speed`` / ``hip_flexion_r_speed_deg_s`` (deg/s): joint velocity qd;
* ``hip_flexion_r_torque`` / ``hip_flexion_r_torque_Nm`` (N m): the exoskeleton's torque, applied over
  [t, t + dt);
* ``hip_flexion_r_ref`` / ``hip_flexion_r_ref_deg`` (deg): the reference angle q_ref;
* ``com_x``, ``com_y``, ``com_z`` / ``com_x_m``, ... (m): the whole-plant centre of mass in the model's world
  frame (x forward, y left, z up; :func:`sts_jax.loop.outcomes.com_path`);

the joints are ``hip_flexion``, ``knee_flexion``, ``ankle_dorsiflexion`` of each side (``_r``, ``_l``): the
names state the sign, flexion and dorsiflexion positive, zero standing. The
``.sto`` says ``inDegrees=yes``: angles and speeds in degrees, as OpenSim's motion files (the package's
user-facing unit); torques and positions SI. Both files load as a reference trajectory (the angle columns are
names the reference reader accepts; the others it ignores).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from sts_jax import conventions
from sts_jax.loop import outcomes
from sts_jax.reference import io
from sts_jax.report.write import Renderer

if TYPE_CHECKING:
    from sts_jax.scenario import Scenario

COORDINATES: dict[str, str] = {"hip": "hip_flexion", "knee": "knee_flexion", "ankle": "ankle_dorsiflexion"}
"""The coordinate name of each joint type in the files (the sign convention in the name)."""

FORMAT = "%.10g"
"""Number format of both files: 10 significant digits."""

RATE_HZ = 100.0
"""Rows per second of the files: every ``round(1 / (RATE_HZ dt))``-th control sample (all of them when the
control rate is at or below it)."""


class Column(NamedTuple):
    """One column: the quantity it holds (``"t"``, ``"q"``, ``"qd"``, ``"tau"``, ``"q_ref"``, ``"com"``), its
    component (index in that quantity's last axis), its names in the two files, its unit in the files, and the
    factor from SI to that unit."""

    quantity: str
    component: int
    sto: str
    csv: str
    unit: str
    to_file: float


def columns() -> tuple[Column, ...]:
    """Every column, in file order (see the module docstring)."""
    deg = math.degrees(1.0)
    names = [f"{COORDINATES[conventions.joint_type(j)]}_{j.rsplit('_', 1)[1]}" for j in conventions.JOINTS]
    cols = [Column("t", 0, "time", "time_s", "s", 1.0)]
    cols += [Column("q", i, c, f"{c}_deg", "deg", deg) for i, c in enumerate(names)]
    cols += [Column("qd", i, f"{c}_speed", f"{c}_speed_deg_s", "deg/s", deg) for i, c in enumerate(names)]
    cols += [Column("tau", i, f"{c}_torque", f"{c}_torque_Nm", "N m", 1.0) for i, c in enumerate(names)]
    cols += [Column("q_ref", i, f"{c}_ref", f"{c}_ref_deg", "deg", deg) for i, c in enumerate(names)]
    cols += [Column("com", i, f"com_{a}", f"com_{a}_m", "m", 1.0) for i, a in enumerate("xyz")]
    return tuple(cols)


UNITS = "time s; angles deg; speeds deg/s; torques N m; centre of mass m (model world frame: x forward, y left, z up)"
SIGN = "flexion (hip, knee) and dorsiflexion (ankle) positive, zero standing; torque positive in that direction"


def table(series: Mapping[str, np.ndarray]) -> np.ndarray:
    """The rows of both files, in the files' units, from SI arrays ``t`` (N,), ``q``, ``qd``, ``tau``,
    ``q_ref`` (N, 6) and ``com`` (N, 3)."""
    arrays = {k: np.asarray(v, dtype=float) for k, v in series.items()}
    cols = [arrays[c.quantity] if c.quantity == "t" else arrays[c.quantity][:, c.component] for c in columns()]
    return np.column_stack([x * c.to_file for x, c in zip(cols, columns())])


def write(
    path: str | os.PathLike,
    series: Mapping[str, np.ndarray],
    name: str,
    about: Mapping[str, str],
    rows: list[str] | None = None,
) -> Path:
    """Write one rollout's series (SI arrays, see :func:`table`) as ``.sto`` or ``.csv`` (by extension).

    ``name``: the file's title line; ``about``: extra header entries (controller, study), ``key: value``;
    ``rows``: the series already formatted (:func:`formatted`), so two files format it once."""
    path = Path(path)
    storage = io.file_kind(path) == "storage"
    return io.write_table(
        path,
        [c.sto if storage else c.csv for c in columns()],
        formatted(series) if rows is None else rows,
        name=name,
        in_degrees=True if storage else None,
        metadata={"units": UNITS, "sign_convention": SIGN, **about},
    )


def formatted(series: Mapping[str, np.ndarray]) -> list[str]:
    """The rows of :func:`table` as text in :data:`FORMAT` (what both files hold)."""
    return io.format_rows(table(series), FORMAT)


def read(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a file :func:`write` wrote (either format) back into SI arrays ``t``, ``q``, ``qd``, ``tau``,
    ``q_ref``, ``com``; ``io.ReferenceFileError`` when a column is missing."""
    tab = io.read_table(path)
    storage = io.file_kind(path) == "storage"
    where = {c: i for i, c in enumerate(tab.columns)}
    sizes = {"t": 1, "q": 6, "qd": 6, "tau": 6, "q_ref": 6, "com": 3}
    out = {k: np.empty((tab.data.shape[0], n)) for k, n in sizes.items()}
    for c in columns():
        col = c.sto if storage else c.csv
        if col not in where:
            raise io.ReferenceFileError(f"{Path(path).name}: no column {col!r}; not a rollout file")
        out[c.quantity][:, c.component] = tab.data[:, where[col]] / c.to_file
    out["t"] = out["t"][:, 0]
    return out


def series_of(rollout: Any, com: np.ndarray) -> dict[str, np.ndarray]:
    """The SI arrays of a :class:`~sts_jax.loop.rollout.Rollout` (records of every control sample) and its
    centre-of-mass path ``com`` (m, (N, 3))."""
    return {
        "t": np.asarray(rollout.t),
        "q": np.asarray(rollout.q),
        "qd": np.asarray(rollout.qd),
        "tau": np.asarray(rollout.tau),
        "q_ref": np.asarray(rollout.q_ref),
        "com": np.asarray(com),
    }


def stride(t: Any, rate_hz: float = RATE_HZ) -> int:
    """Every how many samples of times ``t`` (s, uniform) a file keeps one row at ``rate_hz``."""
    t = np.asarray(t)
    if t.size < 2:
        return 1
    return max(1, int(round(1.0 / (rate_hz * float(t[1] - t[0])))))


def files(
    name: str, rollout: Any, scn: Scenario, folder: str = "rollouts", rate_hz: float = RATE_HZ
) -> dict[str, Renderer]:
    """``{folder/<name>.sto: renderer, folder/<name>.csv: renderer}`` for one controller's rollout on ``scn``
    at ``rate_hz`` rows per second (:func:`stride`; its centre of mass from
    :func:`sts_jax.loop.outcomes.com_path`, computed once for both files)."""
    k = stride(rollout.t, rate_hz)
    kept = type(rollout)(
        *(np.asarray(x)[::k] if np.ndim(x) and np.shape(x)[0] == np.shape(rollout.t)[0] else x for x in rollout)
    )
    # The CoM of every record, then kept like the rest: the same compiled program as the outcomes' CoM (one
    # shape), not a second one for the strided length.
    series = series_of(kept, outcomes.com_path(scn.plant, scn.plant_params, rollout.q)[::k])
    about = {"controller": name, "study": scn.config.scenario.name, "plant": scn.name}
    title = f"sts_jax rollout: {name} ({scn.config.scenario.name})"
    rows = functools.cache(lambda: formatted(series))  # formatted once, when the first file is written
    return {f"{folder}/{name}{ext}": (lambda p: write(p, series, title, about, rows())) for ext in (".sto", ".csv")}
