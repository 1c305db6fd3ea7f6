"""The reference trajectory the controllers track: loading the shipped file or a user's, and the hold.

Everything returned is SI (s, rad, rad/s, rad/s^2) and flexion / dorsiflexion positive, which is also the
sign of the MuJoCo models' ``qpos``. Joint order: ``JOINT_NAMES``.

Time grid: samples ``t_k = k / fs``, ``k = 0 .. T-1`` with ``T = round((t_motion_end + hold_s) fs)``. Samples
with ``t <= t_motion_end`` (3001 for the default: 0 .. 3.000 s) are the motion; the rest (999 for a 1 s
hold: 3.001 .. 3.999 s) hold the final pose with ``q' = q'' = 0``. A rollout of ``T`` steps at ``1/fs``
therefore covers ``[0, t_motion_end + hold_s)``; the default has ``T = 4000``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from .. import conventions
from ..conventions import HOLD_S, PHASE_FRACTIONS, PHASE_NAMES  # noqa: F401  (re-exported)
from ..conventions import JOINTS as JOINT_NAMES
from . import processing
from .io import ReferenceFileError, angles_from_table, read_reference, read_table

DATA_DIR = Path(__file__).parent / "data"
"""Where the shipped references live: ``<name>.csv`` + ``<name>.json``."""

MAX_DURATION_S = 60.0
"""Longest motion a user's file may give (after any stretching), s: a sit-to-stand takes a few seconds, so a
longer time column is in ms or % (pass ``duration=`` to stretch such a file)."""

MIN_MOTION_SAMPLES = 4
"""Fewest samples of the motion on the output grid (the derivatives need three)."""

MAX_SAMPLES = 10_000_000
"""Most samples (motion + hold) of a reference: 1000 s at 10 kHz."""

# JOINT_NAMES (column order of ``Reference.q``: conventions.JOINTS), PHASE_FRACTIONS, PHASE_NAMES and HOLD_S
# are taken from sts_jax.conventions and re-exported by sts_jax.reference.


@dataclass(frozen=True, eq=False)
class Reference:
    """A sampled joint reference: motion followed by a hold at the final pose.

    Attributes:
        t: Time stamps, shape ``(T,)``, s, uniform at ``fs``, starting at 0.
        q: Joint angles, shape ``(T, 6)``, rad, flexion positive, order ``joint_names``.
        qd: Joint velocities, shape ``(T, 6)``, rad/s.
        qdd: Joint accelerations, shape ``(T, 6)``, rad/s^2.
        t_motion_end: End of the motion, s (3.0 for the shipped reference); the hold follows.
        phase_times: Phase boundaries, s: ``PHASE_FRACTIONS * t_motion_end``.
        name: ``"default"`` or the user file's stem.
        meta: Provenance (the shipped file's sidecar, or the user file and processing applied).
        joint_names: Names of the columns of ``q``.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    t_motion_end: float
    phase_times: tuple[float, float]
    name: str
    meta: Mapping[str, Any] = field(default_factory=dict)
    joint_names: tuple[str, ...] = JOINT_NAMES

    @property
    def dt(self) -> float:
        """Sample interval, s."""
        return float(self.t[1] - self.t[0])

    @property
    def fs(self) -> float:
        """Sampling rate, Hz."""
        return 1.0 / self.dt

    @property
    def motion(self) -> np.ndarray:
        """Boolean mask, shape ``(T,)``, of the motion samples (``t <= t_motion_end``)."""
        return conventions.motion_mask(self.t, self.t_motion_end)

    @property
    def percent(self) -> np.ndarray:
        """Time as % of the motion, shape ``(T,)`` (above 100 during the hold)."""
        return 100.0 * self.t / self.t_motion_end

    @property
    def q_deg(self) -> np.ndarray:
        """Joint angles in degrees, shape ``(T, 6)``."""
        return np.degrees(self.q)

    def index(self, joint: str) -> int:
        """Column of ``joint`` (e.g. ``"knee_l"``) in ``q``."""
        return self.joint_names.index(joint)

    @property
    def symmetric(self) -> bool:
        """Whether every joint's right and left angles agree (to 1e-12 rad) at every sample: a reference read
        from one side, or from two equal ones. A file with ``_r`` and ``_l`` columns that differ is not."""
        q = np.asarray(self.q)
        right = [self.index(f"{jt}_r") for jt in conventions.JOINT_TYPES]
        left = [self.index(f"{jt}_l") for jt in conventions.JOINT_TYPES]
        return bool(np.allclose(q[:, right], q[:, left], rtol=0.0, atol=1e-12))


def available() -> tuple[str, ...]:
    """Names of the shipped references."""
    return tuple(sorted(p.stem for p in DATA_DIR.glob("*.csv")))


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.flags.writeable = False
    return a


def _check_hold(hold_s: float) -> float:
    hold_s = float(hold_s)
    if not math.isfinite(hold_s) or hold_s < 0.0:
        raise ValueError(f"hold_s must be a finite number >= 0 s, got {hold_s!r}")
    return hold_s


def _check_positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


def _check_samples(n: int, fs: float, what: str) -> None:
    if n > MAX_SAMPLES:
        raise ValueError(f"{what}: {n} samples at {fs:g} Hz; at most {MAX_SAMPLES} (shorten the hold or lower fs)")


def assemble(
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    *,
    hold_s: float,
    name: str,
    meta: Mapping[str, Any],
) -> Reference:
    """Build a ``Reference`` from a processed motion on a uniform grid starting at 0 and append the hold.

    Args:
        t: Motion time stamps ``0, dt, ..., t_motion_end``, shape ``(N,)``, s.
        q: Joint angles, shape ``(N, 6)``, rad, in ``JOINT_NAMES`` order.
        qd: Joint velocities, shape ``(N, 6)``, rad/s.
        qdd: Joint accelerations, shape ``(N, 6)``, rad/s^2.
        hold_s: Hold at the final pose, s (>= 0).
        name: Reference name.
        meta: Provenance.
    """
    hold_s = _check_hold(hold_s)
    dt = float(t[1] - t[0])
    fs = 1.0 / dt
    t_end = float(t[-1])
    n_total = int(round((t_end + hold_s) * fs))
    _check_samples(n_total, fs, f"reference {name!r} with a {hold_s:g} s hold")
    n_motion = min(t.size, n_total)
    n_hold = n_total - n_motion
    q_final = np.repeat(q[-1:], n_hold, axis=0)
    zeros = np.zeros((n_hold, q.shape[1]))
    t_all = np.arange(n_total) / fs
    phase_times = conventions.phase_times(t_end)
    meta = dict(meta, hold_s=hold_s)
    return Reference(
        t=_readonly(t_all),
        q=_readonly(np.concatenate([q[:n_motion], q_final])),
        qd=_readonly(np.concatenate([qd[:n_motion], zeros])),
        qdd=_readonly(np.concatenate([qdd[:n_motion], zeros])),
        t_motion_end=t_end,
        phase_times=phase_times,
        name=name,
        meta=MappingProxyType(meta),
    )


def _both_sides(a: np.ndarray) -> np.ndarray:
    """One side's (N, 3) hip/knee/ankle to (N, 6) in ``JOINT_NAMES`` order (symmetric motion)."""
    return np.concatenate([a, a], axis=1)


def load(
    name: str = "default", hold_s: float = HOLD_S, *, path: str | os.PathLike | None = None, **file_options: Any
) -> Reference:
    """Load a shipped reference by name, or a user's trajectory file with ``path=``.

    Args:
        name: A shipped reference (see ``available()``). Ignored when ``path`` is given.
        hold_s: Seconds of hold at the final pose appended after the motion (>= 0).
        path: A user's CSV / .sto / .mot file; processed by ``load_file`` with ``file_options``.
        **file_options: Passed to ``load_file`` (``duration``, ``cutoff_hz``, ``in_degrees``, ``signs``,
            ``fs``).

    Returns:
        The ``Reference`` (SI units, flexion positive, ``JOINT_NAMES`` order).

    Raises:
        ValueError: unknown name (the message lists the available ones), bad ``hold_s``, or a bad file
            (``ReferenceFileError``, a ``ValueError``).
    """
    if path is not None:
        return load_file(path, hold_s=hold_s, **file_options)
    if file_options:
        raise TypeError(f"options {sorted(file_options)} apply only to load(path=...)")
    names = available()
    if name not in names:
        raise ValueError(f"unknown reference {name!r}; available: {', '.join(names) or '(none)'}")
    _check_hold(hold_s)
    t, q, qd, qdd, meta = read_reference(DATA_DIR / f"{name}.csv")
    return assemble(t, _both_sides(q), _both_sides(qd), _both_sides(qdd), hold_s=hold_s, name=name, meta=meta)


def load_file(
    path: str | os.PathLike,
    *,
    hold_s: float = HOLD_S,
    duration: float | None = None,
    cutoff_hz: float | None = processing.CUTOFF_HZ,
    in_degrees: bool | None = None,
    signs: Mapping[str, float] | None = None,
    fs: float = conventions.FS_HZ,
) -> Reference:
    """Load a user's hip/knee/ankle trajectory and post-process it like the shipped one.

    The file's accepted formats (``.csv``, ``.txt``, ``.sto``, ``.mot``, any case), column names, units and
    sign convention are listed in ``sts_jax.reference.io``. Processing: time shifted to start at 0 (and
    stretched to ``duration`` if one is given), resampled at ``fs`` by a not-a-knot cubic spline,
    ``cutoff_hz`` zero-lag Butterworth (4th order per pass, hold-padded), q' and q'' by central differences,
    then the hold.

    The motion keeps the file's own duration by default: it ends at the last sample ``k / fs`` not after the
    file's last time stamp (so within one sample of it). ``meta["processing"]`` records ``duration_s``,
    ``original_duration_s``, ``stretched`` and ``stretch_factor``.

    Args:
        path: CSV (.csv / .txt), .sto or .mot file.
        hold_s: Hold at the final pose, s (>= 0).
        duration: Motion duration, s, to stretch (or compress) the file's time to, e.g. the paper's
            ``conventions.MOTION_DURATION_S`` (3.0 s); ``None`` (default) keeps the file's own.
        cutoff_hz: Low-pass cutoff, Hz (below ``fs / 2``); ``None`` skips filtering.
        in_degrees: Units of angle columns without a ``_deg``/``_rad`` suffix (``None``: the file's
            ``inDegrees`` header).
        signs: Per-joint multipliers (``{"knee": -1}``) for files that are not flexion positive.
        fs: Output sampling rate, Hz (default ``conventions.FS_HZ``). To run the reference on a simulator
            with another time step, use ``resample`` (or load at that rate).

    Raises:
        ReferenceFileError: a bad file (not found, unknown extension, not text, missing column, NaN,
            non-monotonic time, suspicious units or sign, a motion too short or too long).
        ValueError: bad arguments (``hold_s``, ``duration``, ``fs``, ``cutoff_hz``, ``signs``).
    """
    _check_hold(hold_s)
    fs = _check_positive("fs", fs)
    if duration is not None:
        duration = _check_positive("duration", duration)
    if cutoff_hz is not None:
        cutoff_hz = _check_positive("cutoff_hz", cutoff_hz)
        if cutoff_hz >= fs / 2.0:
            raise ValueError(f"cutoff_hz = {cutoff_hz:g} Hz must be below fs / 2 = {fs / 2.0:g} Hz")
    path = Path(path)
    name = path.name
    t, q = angles_from_table(read_table(path), in_degrees=in_degrees, signs=signs)
    span = float(t[-1] - t[0])
    target = span if duration is None else duration
    if target > MAX_DURATION_S:
        raise ReferenceFileError(
            f"{name}: the motion lasts {span:g} s (time {t[0]:g} to {t[-1]:g}); a sit-to-stand takes a few "
            f"seconds (at most {MAX_DURATION_S:g} s here): is the time column in ms or %? pass duration= to "
            "stretch the file to a duration in s"
        )
    if target * fs < MIN_MOTION_SAMPLES - 1:
        raise ReferenceFileError(
            f"{name}: the motion lasts {target:g} s: fewer than {MIN_MOTION_SAMPLES} samples at {fs:g} Hz"
            + ("" if duration is not None else "; is the time column in s? pass duration= to stretch it")
        )
    _check_samples(int(round((target + hold_s) * fs)), fs, f"{name} with a {hold_s:g} s hold")
    try:
        with np.errstate(all="ignore"):
            t_m, q_m, qd_m, qdd_m = processing.process(t, q, duration=duration, fs=fs, cutoff_hz=cutoff_hz)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        raise ReferenceFileError(f"{name}: cannot process the trajectory: {e}") from None
    if not all(np.isfinite(a).all() for a in (q_m, qd_m, qdd_m)):
        raise ReferenceFileError(
            f"{name}: processing gave non-finite angles or derivatives (time stamps too close together for the spline?)"
        )
    stretched = duration is not None and not math.isclose(duration, span, rel_tol=1e-9)
    meta = {
        "source": str(path),
        "processing": {
            "duration_s": float(t_m[-1]),
            "original_duration_s": span,
            "stretched": stretched,
            "stretch_factor": target / span,
            "fs_hz": fs,
            "interpolation": "not-a-knot cubic spline (scipy CubicSpline) on the uniform grid",
            "filter": None
            if cutoff_hz is None
            else f"{processing.ORDER}th-order Butterworth low-pass {cutoff_hz} Hz, forward-backward (sosfiltfilt)",
            "derivatives": "second-order central differences (np.gradient) of the filtered q, then of q'",
            "signs": dict(signs or {}),
        },
    }
    return assemble(t_m, q_m, qd_m, qdd_m, hold_s=hold_s, name=path.stem, meta=meta)


RESAMPLE_INTERPOLATION = (
    "cubic Hermite spline through the motion's (t, q, q') (scipy CubicHermiteSpline); q' is the spline's "
    "derivative; q'' by second-order central differences of the new q' (np.gradient); the hold is re-sampled "
    "as the final pose with q' = q'' = 0"
)
"""What ``resample`` does, as recorded in ``meta["resampling"]``."""


def resample(ref: Reference, fs: float) -> Reference:
    """The reference on another uniform grid, ``t_k = k / fs``, e.g. a 1 kHz reference for a 10 kHz physics step.

    Interpolation: the motion (``t <= t_motion_end``) by the cubic Hermite spline through its samples of
    ``q`` and ``q'``, so the new ``q'`` is the exact derivative of the new ``q`` and both pass through the
    old samples; ``q''`` by central differences of the new ``q'`` (as ``load_file`` computes it). The hold
    is the final pose with ``q' = q'' = 0``. No anti-alias filter: the references are low-passed at 6 Hz,
    far below the Nyquist rate of any rate this is meant for. The record keeps its length in time
    (``T / fs_old`` s, rounded to the new grid).

    Args:
        ref: The reference.
        fs: New sampling rate, Hz; ``t_motion_end * fs`` must be a whole number (to within
            ``conventions.MOTION_TOLERANCE`` of a sample) so that the new grid has a sample at the end of
            the motion.

    Returns:
        A ``Reference`` with the same ``t_motion_end``, ``phase_times``, ``name`` and ``joint_names``; its
        ``meta`` is the old one plus a ``"resampling"`` record ``{"from_fs_hz", "to_fs_hz", "interpolation"}``
        (appended to any earlier ones).

    Raises:
        ValueError: a bad ``fs``, or a grid that misses ``t_motion_end`` (the message names the nearest
            sample and rates that work).
    """
    fs = _check_positive("fs", fs)
    fs_old = ref.fs
    t_end = float(ref.t_motion_end)
    n_end_exact = t_end * fs
    n_end = int(round(n_end_exact))
    tol = conventions.MOTION_TOLERANCE
    if abs(n_end_exact - n_end) > tol:
        raise ValueError(
            f"cannot resample reference {ref.name!r} to {fs:g} Hz: its motion ends at t_motion_end = {t_end:g} s "
            f"= sample {n_end_exact:.4f} of the new grid, not a grid point (tolerance {tol:g} of a sample); the "
            f"end of the motion would fall between samples. Use a rate where t_motion_end * fs is whole, "
            f"e.g. a multiple of {fs_old:g} Hz"
        )
    m = ref.motion
    t_m = np.asarray(ref.t)[m]
    if t_m.size < 2:
        raise ValueError(f"cannot resample reference {ref.name!r}: its motion has {t_m.size} sample(s)")
    n_total = int(round(ref.t.size / fs_old * fs))
    _check_samples(n_total, fs, f"reference {ref.name!r} resampled")
    n_motion = min(n_end + 1, n_total)
    if n_motion < 3:
        raise ValueError(
            f"cannot resample reference {ref.name!r} to {fs:g} Hz: {n_motion} motion sample(s); at least 3 are needed"
        )
    t_new = np.arange(n_total) / fs
    spline = CubicHermiteSpline(t_m, np.asarray(ref.q)[m], np.asarray(ref.qd)[m], axis=0)
    t_eval = np.minimum(t_new[:n_motion], t_end)
    q_m = spline(t_eval)
    qd_m = spline.derivative()(t_eval)
    qdd_m = np.gradient(qd_m, 1.0 / fs, axis=0, edge_order=2)
    n_hold = n_total - n_motion
    q_final = np.repeat(np.asarray(ref.q)[-1:], n_hold, axis=0)
    zeros = np.zeros((n_hold, ref.q.shape[1]))
    record = {"from_fs_hz": fs_old, "to_fs_hz": fs, "interpolation": RESAMPLE_INTERPOLATION}
    meta = dict(ref.meta)
    meta["resampling"] = [*meta.get("resampling", ()), record]
    return Reference(
        t=_readonly(t_new),
        q=_readonly(np.concatenate([q_m, q_final])),
        qd=_readonly(np.concatenate([qd_m, zeros])),
        qdd=_readonly(np.concatenate([qdd_m, zeros])),
        t_motion_end=ref.t_motion_end,
        phase_times=ref.phase_times,
        name=ref.name,
        meta=MappingProxyType(meta),
        joint_names=ref.joint_names,
    )


def check_ranges(ref: Reference, joint_range_rad: Any) -> None:
    """Check that every reference angle lies in the plant's joint ranges.

    Args:
        ref: The reference.
        joint_range_rad: Lower and upper limit per joint, shape ``(6, 2)``, rad, in ``JOINT_NAMES``
            (``ref.joint_names``) order, e.g. the MuJoCo model's ``jnt_range`` of the actuated joints.

    Raises:
        ReferenceFileError: an angle outside its range; the message names the joint, the first value outside
            (deg), its time, the allowed range (deg) and the farthest excursion, and, where the joint is mostly
            negative and its negated motion fits the range, says it looks sign-flipped and names the
            ``scenario.reference_flip`` setting that fixes it.
        ValueError: a malformed ``joint_range_rad``.
    """
    rng = np.asarray(joint_range_rad, dtype=float)
    n = len(ref.joint_names)
    if rng.shape != (n, 2):
        raise ValueError(
            f"joint_range_rad must have shape ({n}, 2) (rad, order {', '.join(ref.joint_names)}), got {rng.shape}"
        )
    if not np.isfinite(rng).all() or (rng[:, 0] > rng[:, 1]).any():
        raise ValueError(f"joint_range_rad must be finite with lower <= upper per joint, got {rng.tolist()}")
    q = np.asarray(ref.q)
    lo, hi = rng[:, 0], rng[:, 1]
    outside = (q < lo) | (q > hi)
    if not outside.any():
        return
    rows = np.where(outside.any(axis=0), np.argmax(outside, axis=0), q.shape[0])
    j = int(np.argmin(rows))  # the joint that leaves its range first
    k = int(rows[j])
    over = np.maximum(q[:, j] - hi[j], lo[j] - q[:, j])
    k_far = int(np.argmax(over))
    raise ReferenceFileError(
        f"reference {ref.name!r}: {ref.joint_names[j]} = {math.degrees(q[k, j]):.2f} deg at t = {ref.t[k]:.4g} s "
        f"is outside the joint range [{math.degrees(lo[j]):.2f}, {math.degrees(hi[j]):.2f}] deg "
        f"(farthest: {math.degrees(q[k_far, j]):.2f} deg at t = {ref.t[k_far]:.4g} s)"
        + _sign_flip_hint(ref, j, lo[j], hi[j])
    )


def _sign_flip_hint(ref: Reference, j: int, lo: float, hi: float) -> str:
    """``"; it looks sign-flipped ..."`` where joint ``j`` is mostly negative and its negation stays inside
    ``[lo, hi]`` (rad): the file is then most likely extension-positive (gait2392's knee), else ``""``."""
    qj = np.asarray(ref.q)[:, j]
    if not (np.median(qj) < 0.0 and np.all((-qj >= lo) & (-qj <= hi))):
        return ""
    joint = ref.joint_names[j].rsplit("_", 1)[0]  # "knee_r" -> "knee": reference_flip names joint types
    negative = float(np.mean(qj < 0.0))
    share = "all values negative" if negative == 1.0 else f"{negative:.0%} of its values negative"
    signs = dict(ref.meta.get("processing", {}).get("signs", {}))
    if signs.get(joint, 1.0) < 0:
        fix = f'remove "{joint}" from scenario.reference_flip (signs={{{joint!r}: -1}} was applied)'
    else:
        fix = f'set scenario.reference_flip = ["{joint}"] in the config (signs={{{joint!r}: -1}} in the library)'
    return f"; it looks sign-flipped ({share}, and the negated motion fits the range): {fix}"
