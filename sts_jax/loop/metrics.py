"""Tracking and effort metrics for sit-to-stand rollouts.

Definitions (each function's docstring states its own): per joint over the motion window, RMSE, MAE and
peak |error|; overshoot, rise time and settling time in the MATLAB ``stepinfo`` sense on the joint's
excursion from its initial value to its final reference value (rise 10 % -> 90 %, overshoot past the final
value, settling into a 2 % band counted from the end of the motion); effort int ||tau||^2 dt; peak torque;
the composite index J = w1 RMSE_total + w2 effort (paper Eq. 5).

All functions are pure ``jax.numpy``: static shapes, no Python control flow on
traced values, so they work under ``jax.jit`` and ``jax.vmap``. Units are SI
throughout: time in s, joint angles in rad, torques in N m.

Signal layout (one rollout; ``vmap`` over batches):

* ``t``: shape ``(T,)``, uniformly sampled time stamps in s.
* ``q``, ``q_ref``: shape ``(T, J)`` joint angles in rad.
* ``tau``: shape ``(T, J)`` joint torques in N m.

The record holds the reference motion (``t <= t_motion_end``, 3.0 s by default)
followed by a hold at the final pose. Error convention: ``e = q_ref - q``.

Masks may have shape ``(T,)`` (applied to all joints) or ``(T, J)``. A masked
statistic over an empty mask is NaN.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from sts_jax import conventions

T_MOTION_END = conventions.MOTION_DURATION_S
"""Default end of the reference motion, s (pass the reference's own ``t_motion_end``)."""


def motion_mask(t: ArrayLike, t_motion_end: ArrayLike = T_MOTION_END) -> Array:
    """Boolean mask of the motion window ``t <= t_motion_end``.

    (:func:`sts_jax.conventions.motion_mask`.) A tolerance of ``1e-3 * dt`` absorbs floating-point error in the time
    stamps, so the sample nominally at ``t_motion_end`` is always included.

    Args:
        t: Time stamps, shape ``(T,)``, s, uniformly sampled.
        t_motion_end: End of the reference motion, s.

    Returns:
        Boolean array of shape ``(T,)``.
    """
    return conventions.motion_mask(jnp.asarray(t), t_motion_end)


def _weights(x: Array, mask: ArrayLike | None) -> Array:
    """Broadcast a ``(T,)`` / ``(T, J)`` mask (or None = all) to float weights shaped like x."""
    if mask is None:
        return jnp.ones_like(x)
    m = jnp.asarray(mask)
    if m.ndim == 1 and x.ndim == 2:
        m = m[:, None]
    return jnp.broadcast_to(m, x.shape).astype(x.dtype)


def _resolve_mask(mask: ArrayLike | None, t: ArrayLike | None, t_motion_end: ArrayLike) -> ArrayLike | None:
    """Explicit mask wins; else the motion window if ``t`` is given; else all samples."""
    if mask is None and t is not None:
        return motion_mask(t, t_motion_end)
    return mask


def _masked_mean(x: Array, w: Array, axis: int | None) -> Array:
    n = jnp.sum(w, axis=axis)
    return jnp.where(n > 0, jnp.sum(w * x, axis=axis) / jnp.maximum(n, 1), jnp.nan)


def _safe_sqrt(x: Array) -> Array:
    """sqrt with a zero (not NaN) gradient at 0."""
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), jnp.where(jnp.isnan(x), jnp.nan, 0.0))


def rmse(
    q: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    t: ArrayLike | None = None,
    t_motion_end: ArrayLike = T_MOTION_END,
) -> Array:
    """Per-joint root-mean-square tracking error, rad.

    ``rmse_j = sqrt(mean_{k in mask} (q_ref[k, j] - q[k, j])**2)``.

    Args:
        q: Measured angles, ``(T, J)``, rad.
        q_ref: Reference angles, ``(T, J)``, rad.
        mask: Samples to include, ``(T,)`` or ``(T, J)``. If None and ``t`` is
            given, the motion window ``motion_mask(t, t_motion_end)``; if both
            are None, all samples.
        t: Optional time stamps ``(T,)``, s, used only to build the default mask.
        t_motion_end: End of the motion window, s.

    Returns:
        Shape ``(J,)``, rad. Differentiable (zero gradient at zero error).
    """
    e = jnp.asarray(q_ref) - jnp.asarray(q)
    w = _weights(e, _resolve_mask(mask, t, t_motion_end))
    return _safe_sqrt(_masked_mean(e**2, w, axis=0))


def mae(
    q: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    t: ArrayLike | None = None,
    t_motion_end: ArrayLike = T_MOTION_END,
) -> Array:
    """Per-joint mean absolute tracking error ``mean_{k in mask} |q_ref - q|``, rad, shape ``(J,)``.

    Arguments as in :func:`rmse`.
    """
    e = jnp.asarray(q_ref) - jnp.asarray(q)
    w = _weights(e, _resolve_mask(mask, t, t_motion_end))
    return _masked_mean(jnp.abs(e), w, axis=0)


def peak_abs_error(
    q: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    t: ArrayLike | None = None,
    t_motion_end: ArrayLike = T_MOTION_END,
) -> Array:
    """Per-joint peak absolute tracking error ``max_{k in mask} |q_ref - q|``, rad, shape ``(J,)``.

    Arguments as in :func:`rmse`.
    """
    e = jnp.abs(jnp.asarray(q_ref) - jnp.asarray(q))
    w = _weights(e, _resolve_mask(mask, t, t_motion_end))
    return jnp.where(jnp.sum(w, axis=0) > 0, jnp.max(jnp.where(w > 0, e, -jnp.inf), axis=0), jnp.nan)


def rmse_total(
    q: ArrayLike,
    q_ref: ArrayLike,
    mask: ArrayLike | None = None,
    *,
    t: ArrayLike | None = None,
    t_motion_end: ArrayLike = T_MOTION_END,
) -> Array:
    """Pooled RMS tracking error over all joints and masked samples, rad (scalar).

    ``sqrt(mean_{k in mask, j} (q_ref[k, j] - q[k, j])**2)``. With a ``(T,)``
    mask this equals ``sqrt(mean_j rmse_j**2)``. This is the error term of the
    composite index J_c (:func:`composite_index`). Arguments as in :func:`rmse`.
    """
    e = jnp.asarray(q_ref) - jnp.asarray(q)
    w = _weights(e, _resolve_mask(mask, t, t_motion_end))
    return _safe_sqrt(_masked_mean(e**2, w, axis=None))


class StepInfo(NamedTuple):
    """Step-response characteristics; each field has shape ``(J,)`` (or scalar for 1-D input)."""

    rise_time: Array  #: s
    overshoot_pct: Array  #: percent of |yf - y0|
    settling_time: Array  #: s, counted from ``t_from``


def _first_crossing_time(t: Array, s: Array, level: float) -> tuple[Array, Array]:
    """Linearly interpolated time of the first ``s >= level`` per column; also whether it occurs."""
    hit = s >= level
    reached = jnp.any(hit, axis=0)
    k = jnp.argmax(hit, axis=0)
    km1 = jnp.maximum(k - 1, 0)
    s_a = jnp.take_along_axis(s, km1[None], axis=0)[0]
    s_b = jnp.take_along_axis(s, k[None], axis=0)[0]
    ok = (k > 0) & (s_b != s_a)
    frac = jnp.where(ok, (level - s_a) / jnp.where(ok, s_b - s_a, 1.0), 0.0)
    return t[km1] + frac * (t[k] - t[km1]), reached


def step_info(
    t: ArrayLike,
    y: ArrayLike,
    y0: ArrayLike | None = None,
    yf: ArrayLike | None = None,
    t_from: ArrayLike | None = T_MOTION_END,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
    min_excursion: float = 1e-9,
) -> StepInfo:
    """Step-response metrics in the MATLAB ``stepinfo`` sense, per joint.

    With amplitude ``A = yf - y0`` and normalised excursion
    ``s(t) = (y(t) - y0) / A`` (signed, so negative-going steps are handled
    like their mirror image):

    * ``rise_time``: ``t_hi - t_lo`` where ``t_lo`` / ``t_hi`` are the first
      instants with ``s >= rise_limits[0]`` / ``s >= rise_limits[1]``, each
      linearly interpolated between the bracketing samples. NaN if the upper
      limit is never reached.
    * ``overshoot_pct``: ``100 * max(0, max_t s(t) - 1)``.
    * ``settling_time``: let ``L`` be the last sample over the whole record with
      ``|y - yf| > settling_threshold * |A|``; the settling instant ``t_s`` is
      the linearly interpolated crossing back into the band between samples
      ``L`` and ``L + 1`` (``t[0]`` if never outside). Result
      ``max(0, t_s - t_from)``; NaN if ``L`` is the last sample (never settles).

    All three are NaN for a degenerate excursion ``|A| <= min_excursion``.

    Args:
        t: Time stamps, ``(T,)``, s.
        y: Signal, ``(T, J)`` or ``(T,)``, rad (any unit consistent with y0/yf).
        y0: Initial value, ``(J,)``; default ``y[0]``.
        yf: Final (target) value, ``(J,)``; default ``y[-1]``.
        t_from: Origin of the settling time, s; default 3.0 s (end of motion).
            None means ``t[0]`` (classic ``stepinfo`` settling time).
        settling_threshold: Band half-width as a fraction of ``|A|``.
        rise_limits: Lower and upper rise-time fractions of ``A``.
        min_excursion: Amplitudes at or below this are degenerate.

    Returns:
        :class:`StepInfo` with fields of shape ``(J,)``, or scalars for 1-D ``y``.
    """
    t = jnp.asarray(t)
    y = jnp.asarray(y)
    squeeze = y.ndim == 1
    if squeeze:
        y = y[:, None]
    y0 = y[0] if y0 is None else jnp.broadcast_to(jnp.asarray(y0, y.dtype), y.shape[1:])
    yf = y[-1] if yf is None else jnp.broadcast_to(jnp.asarray(yf, y.dtype), y.shape[1:])
    t_from = t[0] if t_from is None else t_from

    amp = yf - y0
    degenerate = jnp.abs(amp) <= min_excursion
    amp_safe = jnp.where(degenerate, 1.0, amp)
    s = (y - y0) / amp_safe

    t_lo, _ = _first_crossing_time(t, s, rise_limits[0])
    t_hi, hi_reached = _first_crossing_time(t, s, rise_limits[1])
    rise = jnp.where(hi_reached, t_hi - t_lo, jnp.nan)

    overshoot = 100.0 * jnp.maximum(0.0, jnp.max(s, axis=0) - 1.0)

    d = y - yf
    band = settling_threshold * jnp.abs(amp_safe)
    outside = jnp.abs(d) > band
    n = y.shape[0]
    last = n - 1 - jnp.argmax(outside[::-1], axis=0)
    ever_out = jnp.any(outside, axis=0)
    nxt = jnp.minimum(last + 1, n - 1)
    d_a = jnp.take_along_axis(d, last[None], axis=0)[0]
    d_b = jnp.take_along_axis(d, nxt[None], axis=0)[0]
    level = jnp.sign(d_a) * band
    den = d_a - d_b
    frac = jnp.where(den != 0, (d_a - level) / jnp.where(den != 0, den, 1.0), 1.0)
    t_cross = t[last] + jnp.clip(frac, 0.0, 1.0) * (t[nxt] - t[last])
    t_settle = jnp.where(ever_out, t_cross, t[0])
    settle = jnp.where(ever_out & (last == n - 1), jnp.nan, jnp.maximum(0.0, t_settle - t_from))

    out = [jnp.where(degenerate, jnp.nan, v) for v in (rise, overshoot, settle)]
    if squeeze:
        out = [v[0] for v in out]
    return StepInfo(*out)


def effort(t: ArrayLike, tau: ArrayLike, mask: ArrayLike | None = None) -> Array:
    """Control effort ``integral ||tau||^2 dt``, N^2 m^2 s (scalar).

    Rectangle rule: ``sum_{k in mask} sum_j tau[k, j]**2 * dt`` with
    ``dt = t[1] - t[0]``. Default: the full record (all samples).

    Args:
        t: Time stamps, ``(T,)``, s, uniformly sampled.
        tau: Joint torques, ``(T, J)``, N m.
        mask: Optional samples to include, ``(T,)`` or ``(T, J)``.
    """
    t = jnp.asarray(t)
    tau = jnp.asarray(tau)
    return jnp.sum(_weights(tau, mask) * tau**2) * (t[1] - t[0])


def peak_torque(tau: ArrayLike, mask: ArrayLike | None = None) -> Array:
    """Per-joint peak absolute torque ``max_{k in mask} |tau[k, j]|``, N m, shape ``(J,)``."""
    a = jnp.abs(jnp.asarray(tau))
    w = _weights(a, mask)
    return jnp.where(jnp.sum(w, axis=0) > 0, jnp.max(jnp.where(w > 0, a, -jnp.inf), axis=0), jnp.nan)


def composite_index(rmse_total: ArrayLike, effort: ArrayLike, w1: ArrayLike, w2: ArrayLike) -> Array:
    """Composite performance index ``J_c = w1 * rmse_total + w2 * effort`` (paper Eq. 5).

    Args:
        rmse_total: Pooled RMS tracking error, rad (:func:`rmse_total`).
        effort: Control effort, N^2 m^2 s (:func:`effort`).
        w1: Error weight, 1/rad.
        w2: Effort weight, 1/(N^2 m^2 s).

    Returns:
        Dimensionless scalar ``J_c``.
    """
    return jnp.asarray(w1 * jnp.asarray(rmse_total) + w2 * jnp.asarray(effort))


class TrackingMetrics(NamedTuple):
    """All metrics of one rollout. Per-joint fields have shape ``(J,)``; the last two are scalars."""

    rmse: Array  #: rad, motion window
    mae: Array  #: rad, motion window
    peak_error: Array  #: rad, motion window
    rise_time: Array  #: s
    overshoot_pct: Array  #: percent
    settling_time: Array  #: s, from t_motion_end
    peak_torque: Array  #: N m, full record
    rmse_total: Array  #: rad, pooled over joints and motion window
    effort: Array  #: N^2 m^2 s, full record


def tracking_metrics(
    t: ArrayLike, q: ArrayLike, q_ref: ArrayLike, tau: ArrayLike, t_motion_end: ArrayLike = T_MOTION_END
) -> TrackingMetrics:
    """Compute every metric of this module for one rollout.

    Error metrics use the motion window ``t <= t_motion_end``; step metrics use
    ``y0 = q[0]``, ``yf = q_ref[-1]`` and settling measured from
    ``t_motion_end`` (see :func:`step_info`); effort and peak torque use the
    full record.

    Args:
        t: Time stamps, ``(T,)``, s.
        q: Measured angles, ``(T, J)``, rad.
        q_ref: Reference angles, ``(T, J)``, rad.
        tau: Joint torques, ``(T, J)``, N m.
        t_motion_end: End of the reference motion, s.

    Returns:
        :class:`TrackingMetrics`.
    """
    q = jnp.asarray(q)
    q_ref = jnp.asarray(q_ref)
    m = motion_mask(t, t_motion_end)
    si = step_info(t, q, y0=q[0], yf=q_ref[-1], t_from=t_motion_end)
    return TrackingMetrics(
        rmse=rmse(q, q_ref, m),
        mae=mae(q, q_ref, m),
        peak_error=peak_abs_error(q, q_ref, m),
        rise_time=si.rise_time,
        overshoot_pct=si.overshoot_pct,
        settling_time=si.settling_time,
        peak_torque=peak_torque(tau),
        rmse_total=rmse_total(q, q_ref, m),
        effort=effort(t, tau),
    )
