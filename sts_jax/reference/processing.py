"""Post-processing of joint trajectories exactly as the paper describes: 6 Hz 4th-order zero-lag
Butterworth, normalised to 3.0 s, 1 kHz.

Pipeline (``process``): time-normalise (stretch) to the target duration, resample on a uniform grid,
4th-order zero-lag Butterworth low-pass, then q' and q'' by finite differences of the filtered q, so the
three are consistent by construction.

Units: time in s, angles in whatever unit comes in (the pipeline is linear); ``fs`` in Hz.

"4th-order zero-lag" is read literally: ``scipy.signal.butter(4, cutoff)`` run forward and backward
(``sosfiltfilt``). The forward-backward pass doubles the attenuation, so the effective magnitude response is
that of an 8th-order filter with |H| = 0.5 (-6 dB) at the cutoff. (Some biomechanics papers call a 2nd-order
filter run twice "4th order"; at 6 Hz on a 3 s motion the difference is far below 0.01 deg.)
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline
from scipy.signal import butter, sosfiltfilt

from sts_jax.conventions import FS_HZ, MOTION_DURATION_S

FS = FS_HZ
"""Output sampling rate, Hz (the paper's 1 kHz; alias of ``conventions.FS_HZ``)."""

DURATION = MOTION_DURATION_S
"""Duration the motion is normalised to, s (the paper's 3.0 s; alias of ``conventions.MOTION_DURATION_S``)."""

CUTOFF_HZ = 6.0
"""Low-pass cutoff, Hz."""

ORDER = 4
"""Butterworth order (per pass)."""

PAD_S = 1.0
"""Seconds of constant hold padded before and after the motion before filtering."""


def uniform_grid(duration: float, fs: float = FS) -> np.ndarray:
    """Time stamps ``0, 1/fs, ...`` up to and including ``duration`` where it falls on the grid, s."""
    # floor (with a rounding guard) so the grid never runs past the data it is sampled from
    n = int(np.floor(duration * fs + 1e-6))
    return np.arange(n + 1) / fs


def stretch_resample(
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None = None,
    duration: float | None = DURATION,
    fs: float = FS,
) -> tuple[np.ndarray, np.ndarray]:
    """Time-normalise a trajectory to ``duration`` and resample it at ``fs``.

    Args:
        t: Strictly increasing time stamps, shape ``(N,)``, s.
        q: Values, shape ``(N, J)``.
        qd: Optional time derivatives of ``q`` at ``t``, shape ``(N, J)`` (per s). When given (a Moco
            solution has them) the interpolant is the cubic Hermite spline through ``q`` and ``qd``, the
            same interpolant as the Hermite-Simpson collocation; otherwise a not-a-knot cubic spline.
        duration: Target duration in s, or ``None`` to keep the original one.

    Returns:
        ``(t_out, q_out)``: ``t_out = 0, 1/fs, ..., duration`` and ``q`` on it.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    span = t[-1] - t[0]
    duration = span if duration is None else float(duration)
    # tau = (t - t0) * duration / span, written so that neither factor overflows for extreme spans
    tau = (t - t[0]) / span * duration
    if qd is not None:
        # d/dtau = (dt/dtau) d/dt: a motion stretched by duration / span is slower by the same factor.
        spline = CubicHermiteSpline(tau, q, np.asarray(qd, dtype=float) * (span / duration), axis=0)
    else:
        spline = CubicSpline(tau, q, axis=0)
    t_out = uniform_grid(duration, fs)
    return t_out, spline(t_out)


def lowpass(
    q: np.ndarray, fs: float = FS, cutoff_hz: float = CUTOFF_HZ, order: int = ORDER, pad_s: float = PAD_S
) -> np.ndarray:
    """Zero-lag Butterworth low-pass along axis 0.

    The signal is padded with ``pad_s`` seconds of its first and last value before filtering: a
    sit-to-stand starts and ends at rest (seated before, standing after), so a hold is the physical
    continuation. Unlike scipy's default odd padding it keeps the end values and gives no end transients.

    Args:
        q: Uniformly sampled values, shape ``(N,)`` or ``(N, J)``.
        fs: Sampling rate, Hz.
        cutoff_hz: -6 dB cutoff of the forward-backward filter, Hz.
        order: Butterworth order of each pass.
        pad_s: Hold padding at each end, s.
    """
    q = np.asarray(q, dtype=float)
    npad = int(round(pad_s * fs))
    padded = np.concatenate([np.repeat(q[:1], npad, axis=0), q, np.repeat(q[-1:], npad, axis=0)], axis=0)
    sos = butter(order, cutoff_hz, btype="low", fs=fs, output="sos")
    out = sosfiltfilt(sos, padded, axis=0)
    return out[npad : npad + q.shape[0]]


def derivatives(q: np.ndarray, fs: float = FS) -> tuple[np.ndarray, np.ndarray]:
    """First and second time derivatives of a uniformly sampled ``q`` (second-order central differences).

    Returns:
        ``(qd, qdd)`` in units of ``q`` per s and per s^2.
    """
    dt = 1.0 / fs
    qd = np.gradient(q, dt, axis=0, edge_order=2)
    qdd = np.gradient(qd, dt, axis=0, edge_order=2)
    return qd, qdd


def process(
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None = None,
    *,
    duration: float | None = DURATION,
    fs: float = FS,
    cutoff_hz: float | None = CUTOFF_HZ,
    order: int = ORDER,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The paper's post-processing: stretch to ``duration``, resample at ``fs``, low-pass, differentiate.

    Args:
        t: Strictly increasing time stamps, shape ``(N,)``, s.
        q: Joint angles, shape ``(N, J)`` (any angle unit; outputs are in the same unit).
        qd: Optional derivatives of ``q`` at ``t`` (unit per s), used only for interpolation.
        duration: Target duration, s; ``None`` keeps the original duration.
        fs: Output sampling rate, Hz.
        cutoff_hz: Low-pass cutoff, Hz; ``None`` skips the filter.
        order: Butterworth order per pass.

    Returns:
        ``(t, q, qd, qdd)`` on the grid ``0, 1/fs, ..., duration``.
    """
    t_out, q_out = stretch_resample(t, q, qd, duration=duration, fs=fs)
    if cutoff_hz is not None:
        q_out = lowpass(q_out, fs=fs, cutoff_hz=cutoff_hz, order=order)
    qd_out, qdd_out = derivatives(q_out, fs=fs)
    return t_out, q_out, qd_out, qdd_out
