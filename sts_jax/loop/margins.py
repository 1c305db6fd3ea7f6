"""Margins of a controller at an operating pose: the linearised plant sampled at the control rate.

The loop of :mod:`sts_jax.loop.rollout`, linearised about the operating point (q_op, q' = 0, u_op) of a
:class:`~sts_jax.controllers.linearize.Linearization` and sampled at the control period dt (s):

* plant: x' = A x + B u in deviation coordinates x = [q - q_op, q'] (12,), u = tau - u_op (6,), discretised
  exactly for a command held over each control period (zero-order hold, :func:`zoh`):
  x_{k+1} = Ad x_k + Bd u_k with Ad = exp(A dt), Bd = int_0^dt exp(A s) ds B;
* optional motor lag (:func:`with_motor_lag`): the delivered torque tau_m obeys T tau_m' = u - tau_m, one
  continuous state per joint folded into the plant before the discretisation;
* delay: the command computed at sample k acts on the plant from sample k + d (the rollout's delay buffer:
  ``tau_cmd = buf[(k - delay_steps) % ring]``), d extra command states (each (6,)) in a shift register;
* controller: the Hybrid law tau = alpha tau_LQR + (1 - alpha) tau_PID of :mod:`sts_jax.controllers.pid_lqr`
  with the reference held at the operating pose (q_ref = q_op, q'_ref = 0, regulation), so
  e = q_ref - q = -(q - q_op), and the PID integrator s = int e dt as a state,
  s_{k+1} = s_k + e_k dt (the torque at sample k uses s_k, as the rollout does). The feedback is then

      u_k = tau_k - u_op = -g (Kx x_k - Ki s_k),
      Kx = diag(alpha) K + diag(1 - alpha) [diag(kp), diag(kd)],  Ki = diag((1 - alpha) ki),

  with g = 1 nominally (:func:`feedback_gains`). PID is the Hybrid at alpha = 0, LQR at alpha = 1. The
  integrator's steady value (u_op / ki where the PID part must hold gravity) is a constant offset of the
  affine loop and does not change its stability. An integrator whose column of Ki is zero (alpha = 1 or
  ki = 0) feeds nothing back: it is left out of the loop (its self-coupling is set to 0, so it adds an
  eigenvalue 0 instead of the 1 of a free-running accumulator).

Linear regime: saturation and the anti-windup (conditional integration) are inactive; sensing is ideal (the
true state; the D term uses the measured velocity, not a difference). The rollout's physics uses MuJoCo's
semi-implicit Euler at the physics step, not the exact ZOH solution, so its stability boundary can differ
from the one reported here by terms of order of the physics step; the rollout's motor lag is the exact
lag of one physics step applied at its start (:func:`sts_jax.loop.actuation.motor`), which differs from the
continuous lag here by the same order.

Reported numbers (:func:`margins`):

* spectral radius rho = max |eig(Phi)| of the closed-loop matrix Phi; the loop is stable iff rho < 1;
* delay margin: the largest d in 0 .. d_max (control samples) such that every delay 0 .. d gives rho < 1;
  -1 if the loop is unstable without delay;
* gain margin: with the whole feedback tau - u_op scaled by g (u = -g (Kx x - Ki s)), the largest g >= 1
  such that every g' in [1, g] is stable (upper gain margin), and the smallest g_low <= 1 such that every
  g' in [g_low, 1] is stable (lower gain margin: 0 when the loop is stable for every g in (0, 1], > 0 when
  it needs a minimum gain, as on an open-loop unstable plant). Searched on [0, k_max] by a grid and
  bisection; NaN when the loop is unstable at g = 1.

:func:`sampled_loop` and :func:`spectral_radius` take ``xp=jax.numpy`` to run under ``jax.jit``/``jax.vmap``
(the delay and the presence of a motor lag are static: they set the matrix size); the margins themselves are
computed in numpy float64 (reported numbers).
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any, NamedTuple

import jax
import jax.scipy.linalg
import numpy as np
import scipy.linalg

from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, PIDParams

D_MAX = 50
"""Default largest delay searched by :func:`delay_margin`, control samples."""

K_MAX = 100.0
"""Default largest feedback scale searched by :func:`gain_margin` (dimensionless)."""

GAIN_RTOL = 1e-6
"""Default relative tolerance of the gain-margin bisection."""

GAIN_ATOL = 1e-12
"""Absolute tolerance of the gain-margin bisection: a lower margin within it of 0 is reported as 0."""


def _expm(xp: ModuleType) -> Any:
    return scipy.linalg.expm if xp is np else jax.scipy.linalg.expm


def zoh(A: Any, B: Any, dt: Any, xp: ModuleType = np) -> tuple[Any, Any]:
    """Exact zero-order-hold discretisation of x' = A x + B u at the period dt.

    ``expm([[A, B], [0, 0]] dt) = [[Ad, Bd], [0, I]]``, so Ad = exp(A dt) and Bd = int_0^dt exp(A s) ds B.

    Args:
        A: (n, n) continuous state matrix, 1/s (blocks 1/s and 1/s^2 for x = [q, q']).
        B: (n, m) continuous input matrix.
        dt: Sample period, s.
        xp: ``numpy`` (default, float64) or ``jax.numpy`` (traceable).

    Returns:
        (Ad (n, n), Bd (n, m)).
    """
    A, B = xp.asarray(A), xp.asarray(B)
    n, m = B.shape
    M = xp.concatenate([xp.concatenate([A, B], axis=1), xp.zeros((m, n + m), dtype=A.dtype)], axis=0)
    E = _expm(xp)(M * dt)
    return E[:n, :n], E[:n, n:]


def with_motor_lag(A: Any, B: Any, motor_tau: Any, xp: ModuleType = np) -> tuple[Any, Any]:
    """The plant behind a first-order motor lag T tau_m' = u - tau_m, per input.

    The state grows to [x, tau_m] (n + m); the command u drives the lag and the lag's output drives the plant:
    ``[x; tau_m]' = [[A, B], [0, -diag(1/T)]] [x; tau_m] + [0; diag(1/T)] u``.

    Args:
        A: (n, n) continuous state matrix.
        B: (n, m) continuous input matrix.
        motor_tau: Time constant T, s, scalar or (m,), every entry > 0.
        xp: ``numpy`` or ``jax.numpy``.

    Returns:
        (A_aug (n + m, n + m), B_aug (n + m, m)).

    Raises:
        ValueError: A concrete time constant that is not finite and > 0.
    """
    A, B = xp.asarray(A), xp.asarray(B)
    n, m = B.shape
    if xp is np or not _is_traced(motor_tau):
        t = np.broadcast_to(np.asarray(motor_tau, dtype=float), (m,))
        if not np.all(np.isfinite(t) & (t > 0)):
            raise ValueError(f"motor_tau must be finite and > 0 (s), got {t.tolist()}; pass None for no lag")
    inv = xp.broadcast_to(1.0 / xp.asarray(motor_tau, dtype=A.dtype), (m,))
    top = xp.concatenate([A, B], axis=1)
    bottom = xp.concatenate([xp.zeros((m, n), dtype=A.dtype), -xp.diag(inv)], axis=1)
    return xp.concatenate([top, bottom], axis=0), xp.concatenate([xp.zeros((n, m), dtype=A.dtype), xp.diag(inv)])


def _is_traced(x: Any) -> bool:
    return isinstance(x, jax.core.Tracer)


def feedback_gains(ctrl_params: PIDParams | LQRParams | HybridParams, xp: ModuleType = np) -> tuple[Any, Any]:
    """The linear feedback of a controller about its operating point: u = tau - u_op = -(Kx x - Ki s).

    x = [q - q_op, q'] (12,), s = int e dt (6,) the PID integrator (rad s), e = q_ref - q.

    * :class:`PIDParams`: Kx = [diag(kp), diag(kd)], Ki = diag(ki) (the Hybrid at alpha = 0);
    * :class:`LQRParams`: Kx = K, Ki = 0 (the Hybrid at alpha = 1);
    * :class:`HybridParams`: Kx = diag(alpha) K + diag(1 - alpha) [diag(kp), diag(kd)],
      Ki = diag((1 - alpha) ki), alpha scalar or per joint (6,).

    Args:
        ctrl_params: The controller's parameters.
        xp: ``numpy`` (float64) or ``jax.numpy`` (traceable gains).

    Returns:
        (Kx (6, 12): N m/rad | N m s/rad, Ki (6, 6): N m/(rad s)).
    """
    if isinstance(ctrl_params, HybridParams):
        p, lq = ctrl_params.pid, ctrl_params.lqr
        K = xp.asarray(lq.K, dtype=float)
        m = K.shape[0]
        alpha = xp.broadcast_to(xp.asarray(ctrl_params.alpha, dtype=float), (m,))
        beta = 1.0 - alpha
        pd = _pd_gain(p, xp)
        return alpha[:, None] * K + beta[:, None] * pd, xp.diag(beta * xp.asarray(p.ki, dtype=float))
    if isinstance(ctrl_params, LQRParams):
        K = xp.asarray(ctrl_params.K, dtype=float)
        return K, xp.zeros((K.shape[0], K.shape[0]), dtype=float)
    if isinstance(ctrl_params, PIDParams):
        return _pd_gain(ctrl_params, xp), xp.diag(xp.asarray(ctrl_params.ki, dtype=float))
    raise TypeError(f"expected PIDParams, LQRParams or HybridParams, got {type(ctrl_params).__name__}")


def _pd_gain(p: PIDParams, xp: ModuleType) -> Any:
    return xp.concatenate([xp.diag(xp.asarray(p.kp, dtype=float)), xp.diag(xp.asarray(p.kd, dtype=float))], axis=1)


def closed_loop(
    Ad: Any,
    Bd: Any,
    Kx: Any,
    Ki: Any | None = None,
    *,
    dt: Any,
    delay_samples: int = 0,
    gain: Any = 1.0,
    C_int: Any | None = None,
    xp: ModuleType = np,
) -> Any:
    """Closed-loop matrix Phi of a sampled plant under the (scaled, delayed) feedback, z_{k+1} = Phi z_k.

    Plant x_{k+1} = Ad x_k + Bd v_k, where v_k = u_{k-d} is the command computed d samples earlier; the
    command u_k = -gain (Kx x_k - Ki s_k); the integrator s_{k+1} = G s_k - dt C_int x_k (s = int e dt with
    e = -C_int x), G = diag(1 where a column of Ki is nonzero else 0): an integrator feeding nothing back is
    left out of the loop. State z = [x (n), s (p), u_{k-1}, ..., u_{k-d} (m each)], size n + p + d m.

    Args:
        Ad: (n, n) sampled state matrix.
        Bd: (n, m) sampled input matrix.
        Kx: (m, n) state feedback.
        Ki: (m, p) integral gain; ``None`` for no integrator (p = 0).
        dt: Control period, s (the integrator's step).
        delay_samples: d >= 0, whole control samples (static).
        gain: Scale g of the whole feedback (dimensionless; 1 nominally).
        C_int: (p, n) the integrated deviation (e = -C_int x); default the first p states (the angles).
        xp: ``numpy`` or ``jax.numpy``.

    Returns:
        Phi, (n + p + d m, n + p + d m).
    """
    d = int(delay_samples)
    if d < 0:
        raise ValueError(f"delay_samples must be >= 0, got {delay_samples}")
    Ad, Bd, Kx = xp.asarray(Ad), xp.asarray(Bd), xp.asarray(Kx)
    n, m = Bd.shape
    dtype = Ad.dtype
    if Ki is None:
        Ki = xp.zeros((m, 0), dtype=dtype)
    Ki = xp.asarray(Ki, dtype=dtype)
    p = Ki.shape[1]
    if C_int is None:
        C_int = xp.eye(p, n, dtype=dtype)
    C_int = xp.asarray(C_int, dtype=dtype)
    G = xp.diag(xp.any(Ki != 0, axis=0).astype(dtype))
    gK, gKi = gain * Kx, gain * Ki
    zeros = lambda r, c: xp.zeros((r, c), dtype=dtype)  # noqa: E731
    if d == 0:
        rows = [xp.concatenate([Ad - Bd @ gK, Bd @ gKi], axis=1), xp.concatenate([-dt * C_int, G], axis=1)]
        return xp.concatenate(rows, axis=0)
    dm = d * m
    rows = [
        xp.concatenate([Ad, zeros(n, p), zeros(n, dm - m), Bd], axis=1),  # x_{k+1} = Ad x_k + Bd u_{k-d}
        xp.concatenate([-dt * C_int, G, zeros(p, dm)], axis=1),  # s_{k+1} = s_k + e_k dt
        xp.concatenate([-gK, gKi, zeros(m, dm)], axis=1),  # slot 1 <- u_k
    ]
    if d > 1:  # slot i + 1 <- slot i
        rows.append(xp.concatenate([zeros(dm - m, n + p), xp.eye(dm - m, dm, dtype=dtype)], axis=1))
    return xp.concatenate(rows, axis=0)


class SampledPlant(NamedTuple):
    """The plant sampled at the control period, with any motor lag folded in, and the feedback sized to it.

    Attributes:
        Ad: (n', n') sampled state matrix (n' = n, or n + m with a motor lag).
        Bd: (n', m) sampled input matrix.
        Kx: (m, n') state feedback (zero on the lag states: they are not measured).
        C_int: (p, n') the integrated deviation (e = -C_int x), or ``None`` for the default (the first p states).
    """

    Ad: Any
    Bd: Any
    Kx: Any
    C_int: Any | None


def sampled_plant(
    A: Any,
    B: Any,
    dt: Any,
    Kx: Any,
    Ki: Any | None = None,
    *,
    motor_tau: Any | None = None,
    C_int: Any | None = None,
    xp: ModuleType = np,
) -> SampledPlant:
    """:func:`with_motor_lag` (if ``motor_tau``), then :func:`zoh`; the feedback and the integrator see the
    plant states only.

    Args:
        A: (n, n) continuous state matrix (for the exoskeleton, ``Linearization.A``, 12 x 12).
        B: (n, m) continuous input matrix (``Linearization.B``, 12 x 6).
        dt: Control period, s.
        Kx: (m, n) state feedback, e.g. from :func:`feedback_gains`.
        Ki: (m, p) integral gain (``None``: none).
        motor_tau: First-order motor lag time constant, s, scalar or (m,) (``None``: no lag; static).
        C_int: (p, n) integrated deviation, default the first p states.
        xp: ``numpy`` or ``jax.numpy``.

    Returns:
        A :class:`SampledPlant`.
    """
    A, B, Kx = xp.asarray(A), xp.asarray(B), xp.asarray(Kx)
    n, m = B.shape
    if motor_tau is not None:
        A, B = with_motor_lag(A, B, motor_tau, xp)
        Kx = xp.concatenate([Kx, xp.zeros((Kx.shape[0], m), dtype=Kx.dtype)], axis=1)
        if Ki is not None:
            p = xp.asarray(Ki).shape[1]
            C = xp.eye(p, n, dtype=A.dtype) if C_int is None else xp.asarray(C_int, dtype=A.dtype)
            C_int = xp.concatenate([C, xp.zeros((p, m), dtype=A.dtype)], axis=1)
    Ad, Bd = zoh(A, B, dt, xp)
    return SampledPlant(Ad, Bd, Kx, C_int)


def sampled_loop(
    A: Any,
    B: Any,
    dt: Any,
    Kx: Any,
    Ki: Any | None = None,
    *,
    delay_samples: int = 0,
    motor_tau: Any | None = None,
    gain: Any = 1.0,
    C_int: Any | None = None,
    xp: ModuleType = np,
) -> Any:
    """Closed-loop matrix of the continuous plant (A, B) sampled with a ZOH at dt under the delayed feedback:
    :func:`sampled_plant`, then :func:`closed_loop`.

    Args:
        A: (n, n) continuous state matrix (for the exoskeleton, ``Linearization.A``, 12 x 12).
        B: (n, m) continuous input matrix (``Linearization.B``, 12 x 6).
        dt: Control period, s.
        Kx: (m, n) state feedback, e.g. from :func:`feedback_gains`.
        Ki: (m, p) integral gain (``None``: none).
        delay_samples: Command delay d, whole control samples (static).
        motor_tau: First-order motor lag time constant, s, scalar or (m,) (``None``: no lag; static).
        gain: Feedback scale g.
        C_int: (p, n) integrated deviation, default the first p states.
        xp: ``numpy`` or ``jax.numpy``.

    Returns:
        Phi, square of size n + p + d m (+ m with a lag); state [x, (tau_m,) s, u_{k-1} .. u_{k-d}].
    """
    sp = sampled_plant(A, B, dt, Kx, Ki, motor_tau=motor_tau, C_int=C_int, xp=xp)
    return closed_loop(sp.Ad, sp.Bd, sp.Kx, Ki, dt=dt, delay_samples=delay_samples, gain=gain, C_int=sp.C_int, xp=xp)


def spectral_radius(Phi: Any, xp: ModuleType = np) -> Any:
    """rho(Phi) = max |lambda_i(Phi)|, dimensionless; the sampled loop is stable iff rho < 1.

    numpy: a float (float64). ``jax.numpy``: a traced scalar (``jnp.linalg.eigvals``, CPU only).
    """
    if xp is np:
        return float(np.max(np.abs(np.linalg.eigvals(np.asarray(Phi, dtype=float)))))
    return xp.max(xp.abs(xp.linalg.eigvals(Phi)))


def delay_margin(
    Ad: Any,
    Bd: Any,
    Kx: Any,
    Ki: Any | None = None,
    *,
    dt: float,
    d_max: int = D_MAX,
    gain: float = 1.0,
    C_int: Any | None = None,
) -> tuple[int, list[float]]:
    """The largest delay d in 0 .. d_max (control samples) with rho < 1 for every delay 0 .. d.

    Args:
        Ad: The sampled plant's state matrix (:func:`zoh`, with any motor lag folded in).
        Bd: Its input matrix.
        Kx: State feedback gain (:func:`closed_loop`).
        Ki: Integral gain, or ``None`` without an integrator.
        dt: Control period, s.
        d_max: Largest delay tried, samples; a returned ``d_max`` means "at least d_max".
        gain: Scale of the feedback.
        C_int: The integrator's output matrix (:func:`closed_loop`).

    Returns:
        (margin, radii): margin = -1 if unstable at d = 0; radii = rho at d = 0, 1, ... up to the first
        unstable delay (or d_max).
    """
    radii: list[float] = []
    for d in range(int(d_max) + 1):
        rho = spectral_radius(closed_loop(Ad, Bd, Kx, Ki, dt=dt, delay_samples=d, gain=gain, C_int=C_int))
        radii.append(rho)
        if not rho < 1.0:
            return d - 1, radii
    return int(d_max), radii


class GainMargin(NamedTuple):
    """Stable interval of the feedback scale g about the nominal g = 1 (dimensionless).

    Attributes:
        high: Upper gain margin: every g in [1, high] is stable (``k_max`` if stable up to it; NaN if unstable
            at g = 1).
        low: Lower gain margin: every g in [low, 1] is stable (0 if stable down to g = 0; NaN if unstable at
            g = 1).
        nominal_stable: rho < 1 at g = 1.
        k_max: The search's upper end.
    """

    high: float
    low: float
    nominal_stable: bool
    k_max: float


def gain_margin(
    Ad: Any,
    Bd: Any,
    Kx: Any,
    Ki: Any | None = None,
    *,
    dt: float,
    delay_samples: int = 0,
    k_max: float = K_MAX,
    rtol: float = GAIN_RTOL,
    n_grid: int = 48,
    C_int: Any | None = None,
) -> GainMargin:
    """Upper and lower gain margins of the scaled feedback u = -g (Kx x - Ki s), g in [0, k_max].

    A geometric grid of ``n_grid`` points on each side of g = 1 (on [1, k_max] and on [1e-6, 1], plus g = 0)
    brackets the first loss of stability walking away from g = 1; bisection refines the bracket to a
    relative width ``rtol`` (plus :data:`GAIN_ATOL` absolute; a lower margin within it of 0, e.g. an
    integrator loop stable for every g in (0, 1], is reported as 0, the infimum). The margins bound the
    connected stable interval that contains g = 1, under the assumption that stability is not lost and
    regained between two grid points (a stable interval narrower than a grid step is not resolved).

    Args:
        Ad: The sampled plant's state matrix.
        Bd: Its input matrix.
        Kx: State feedback gain (:func:`closed_loop`).
        Ki: Integral gain, or ``None`` without an integrator.
        C_int: The integrator's output matrix.
        dt: Control period, s.
        delay_samples: Command delay, samples.
        k_max: Largest scale searched (> 1).
        rtol: Relative tolerance of the bisection.
        n_grid: Grid points per side.

    Returns:
        A :class:`GainMargin`.
    """
    if not k_max > 1.0:
        raise ValueError(f"k_max must be > 1, got {k_max}")

    def stable(g: float) -> bool:
        Phi = closed_loop(Ad, Bd, Kx, Ki, dt=dt, delay_samples=delay_samples, gain=g, C_int=C_int)
        return bool(spectral_radius(Phi) < 1.0)

    def bisect(good: float, bad: float) -> float:
        while abs(bad - good) > rtol * max(abs(good), abs(bad)) + GAIN_ATOL:
            mid = 0.5 * (good + bad)
            if stable(mid):
                good = mid
            else:
                bad = mid
        return good

    if not stable(1.0):
        return GainMargin(math.nan, math.nan, False, float(k_max))
    high = float(k_max)
    prev = 1.0
    for g in np.geomspace(1.0, k_max, n_grid)[1:]:
        if not stable(float(g)):
            high = bisect(prev, float(g))
            break
        prev = float(g)
    low = 0.0
    prev = 1.0
    for g in [*np.geomspace(1.0, 1e-6, n_grid)[1:], 0.0]:
        if not stable(float(g)):
            low = bisect(prev, float(g))
            low = 0.0 if low <= GAIN_ATOL else low
            break
        prev = float(g)
    return GainMargin(high, low, True, float(k_max))


class Margins(NamedTuple):
    """Margins of a controller at an operating pose (see the module docstring for the definitions).

    Attributes:
        spectral_radius: rho of the closed loop at the given delay and g = 1 (dimensionless; stable iff < 1).
        delay_margin_samples: Largest d in 0 .. d_max with every delay 0 .. d stable, control samples; -1 if
            unstable without delay; d_max means "at least d_max" (see ``note``).
        gain_margin: Upper gain margin (dimensionless scale of tau - u_op) at the given delay; NaN if unstable.
        gain_margin_low: Lower gain margin (0: stable down to no feedback); NaN if unstable.
        dt: Control period, s.
        note: The settings and any bound hit, in words.
    """

    spectral_radius: float
    delay_margin_samples: int
    gain_margin: float
    gain_margin_low: float
    dt: float
    note: str

    @property
    def stable(self) -> bool:
        """rho < 1."""
        return self.spectral_radius < 1.0

    def to_dict(self) -> dict[str, float | int | str]:
        """Plain numbers for summaries: ``spectral_radius`` (1), ``delay_margin_samples`` (control samples),
        ``delay_margin_s`` (s; NaN if unstable), ``gain_margin`` and ``gain_margin_low`` (1, scale of
        tau - u_op; gain_margin_dB = 20 log10 gain_margin), ``dt_s`` (s), ``note``."""
        dm = int(self.delay_margin_samples)
        gm = float(self.gain_margin)
        return {
            "spectral_radius": float(self.spectral_radius),
            "delay_margin_samples": dm,
            "delay_margin_s": dm * float(self.dt) if dm >= 0 else math.nan,
            "gain_margin": gm,
            "gain_margin_dB": 20.0 * math.log10(gm) if gm > 0 else math.nan,
            "gain_margin_low": float(self.gain_margin_low),
            "dt_s": float(self.dt),
            "note": self.note,
        }


def margins(
    lin: Any,
    ctrl_params: PIDParams | LQRParams | HybridParams,
    dt: float,
    delay_samples: int = 0,
    motor_tau: Any | None = None,
    *,
    d_max: int = D_MAX,
    k_max: float = K_MAX,
    rtol: float = GAIN_RTOL,
) -> Margins:
    """:class:`Margins` of a controller on a linearisation sampled at dt.

    Args:
        lin: A :class:`~sts_jax.controllers.linearize.Linearization` (A (12, 12), B (12, 6) used; u_op and the
            controller's u_op are the equilibrium and do not enter the margins).
        ctrl_params: :class:`PIDParams`, :class:`LQRParams` or :class:`HybridParams` (:func:`feedback_gains`).
        dt: Control period, s (``sim.dt * physics_substeps``).
        delay_samples: Command delay of the loop, control samples (the spectral radius and the gain margin
            are at this delay; the delay margin counts from 0).
        motor_tau: First-order motor lag, s, scalar or (6,), ``None`` for none.
        d_max: Largest delay searched, samples.
        k_max: Largest feedback scale searched.
        rtol: Relative tolerance of the gain-margin bisection.

    Returns:
        A :class:`Margins`.
    """
    Kx, Ki = feedback_gains(ctrl_params)
    Ad, Bd, Kx, C_int = sampled_plant(
        np.asarray(lin.A, dtype=float), np.asarray(lin.B, dtype=float), dt, Kx, Ki, motor_tau=motor_tau
    )
    rho = spectral_radius(closed_loop(Ad, Bd, Kx, Ki, dt=dt, delay_samples=delay_samples, C_int=C_int))
    dm, _ = delay_margin(Ad, Bd, Kx, Ki, dt=dt, d_max=d_max, C_int=C_int)
    gm = gain_margin(Ad, Bd, Kx, Ki, dt=dt, delay_samples=delay_samples, k_max=k_max, rtol=rtol, C_int=C_int)
    n_int = int(np.count_nonzero(np.any(Ki != 0, axis=0)))
    lag = "none" if motor_tau is None else f"{np.asarray(motor_tau).tolist()} s"
    parts = [
        f"ZOH at dt = {dt:g} s; delay {int(delay_samples)} samples; motor lag {lag}; "
        f"{n_int} integrator state(s); delays searched 0..{int(d_max)}, gains [0, {k_max:g}]"
    ]
    if not rho < 1.0:
        parts.append("unstable at the nominal gain and delay")
    if dm == int(d_max):
        parts.append(f"delay margin >= {int(d_max)} (search bound)")
    if gm.nominal_stable and gm.high >= k_max:
        parts.append(f"gain margin >= {k_max:g} (search bound)")
    return Margins(rho, int(dm), gm.high, gm.low, float(dt), "; ".join(parts))
