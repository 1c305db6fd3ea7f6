"""Time-varying LQR (TVLQR) along the reference, with inverse-dynamics feed-forward.

The fixed LQR (:mod:`sts_jax.controllers.linearize`) linearises once, at the standing pose, and feeds forward the torque
that holds that pose. Sit-to-stand leaves that pose far behind: the seated start is ~90 deg away. TVLQR
linearises along the whole reference instead:

1. Feed-forward: u_ff(t) = inverse dynamics at (q_ref(t), q_ref'(t), q_ref''(t)) (:func:`feedforward`),
   the torque a perfect tracker of the reference would deliver; minus the wearer's own torque when the
   wearer helps (:mod:`sts_jax.loop.wearer`).
2. Linearisation: A(t) = df/dx, B(t) = df/du of the continuous dynamics x' = f(x, u) by ``jax.jacfwd``,
   vmapped over the samples, at (x_ref(t), u_ID(t)) (:func:`linearize_along`).
3. Riccati differential equation, backwards in time from P(T) (default: the CARE solution at the last
   sample, so that TVLQR becomes the fixed LQR at the end of the hold)::

       -dP/dt = A(t)' P + P A(t) - P B(t) R^-1 B(t)' P + Q

   integrated by diffrax (Tsit5, PID step-size control; A and B linearly interpolated between samples) and
   saved at the control samples (:func:`riccati_backward`); K(t) = R^-1 B(t)' P(t).
4. Control law: u_k = u_ff[k] - K[k] (x_k - x_ref,k) at control sample k (:func:`tvlqr`), and its blend with
   PID, tau = alpha tau_TVLQR + (1 - alpha) tau_PID (:func:`tvlqr_hybrid`). Both reuse the saturation and
   anti-windup of :mod:`sts_jax.controllers.base` operation for operation, so with K(t) = K and u_ff(t) = u_op
   they give bit for bit the torques of :func:`~sts_jax.controllers.pid_lqr.lqr` and
   :func:`~sts_jax.controllers.pid_lqr.hybrid`.

Every step is JAX: the design is differentiable with respect to Q, R and the plant parameters in reverse
mode (``jax.grad``: diffrax's default adjoint differentiates through the solver's steps; the terminal CARE
has its implicit-function rule in :mod:`sts_jax.controllers.riccati`; a test checks a gradient against a central
difference). The adaptive step sizes are not differentiated (they are piecewise constant in the
parameters), as is usual for ODE solvers; forward mode (``jax.jvp``) through the solve is not supported.

Linearisation grid: every control sample. Measured on this project's 2-core CPU (float64, jitted, warm), the
feed-forward and jacfwd of all 4000 samples of the 3 s + 1 s reference take ~0.05 s on the planar backend and
~2 s on MJX; the Riccati solve takes 0.1-0.3 s (1000-3300 Tsit5 steps at rtol = atol = 1e-10). A coarser
linearisation grid with interpolation would buy nothing worth its error, so there is none; the experiment
(:mod:`sts_jax.studies.tvlqr`) reports the times of its own run.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NamedTuple

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from sts_jax.controllers import linearize, pid_lqr
from sts_jax.controllers.base import Controller, Observation, PIDState
from sts_jax.controllers.pid_lqr import LQRParams, PIDParams
from sts_jax.controllers.riccati import solve_continuous_are
from sts_jax.plant.model import PlantParams
from sts_jax.plant.simulator import Simulator

if TYPE_CHECKING:
    from sts_jax.loop.rollout import Trajectory

FINAL_COSTS: tuple[str, ...] = ("care",)
"""Terminal conditions P(T) the design knows: ``"care"``, the stabilising CARE solution at the last sample."""


class TVLQRParams(NamedTuple):
    """TVLQR tracking law u_k = u_ff[k] - K[k] (x_k - x_ref,k), x = [q, q'], at control sample k.

    Attributes:
        K: Gains at the N control samples, (N, 6, 12): N m/rad (first 6 columns), N m s/rad (last 6).
        u_ff: Feed-forward torque at the control samples, N m, (N, 6).
    """

    K: Array
    u_ff: Array


class TVLQRHybridParams(NamedTuple):
    """tau = alpha tau_TVLQR + (1 - alpha) tau_PID (the Hybrid of paper Eq. 4 with a TVLQR part).

    Attributes:
        alpha: Blend weight in [0, 1], scalar or per joint (6,).
        pid: Gains of the PID part.
        tvlqr: The TVLQR part.
    """

    alpha: Array
    pid: PIDParams
    tvlqr: TVLQRParams


class TVLQRDesign(NamedTuple):
    """A TVLQR design and what it was made from, at the N control samples (SI).

    Attributes:
        t: Control-sample times, s, (N,).
        A: df/dx along the reference, (N, 12, 12). B: df/du, (N, 12, 6).
        P: Riccati solution, (N, 12, 12), symmetric.
        params: The controller parameters (K, u_ff).
        u_id: Inverse-dynamics torque along the reference (wearer's share included), N m, (N, 6).
        ode_steps: Accepted steps of the Riccati solve (scalar).
    """

    t: Array
    A: Array
    B: Array
    P: Array
    params: TVLQRParams
    u_id: Array
    ode_steps: Array


def _sym(M: Array) -> Array:
    return 0.5 * (M + jnp.swapaxes(M, -1, -2))


def _at(params: TVLQRParams, step: Array) -> LQRParams:
    """The LQR law of control sample ``step`` (clipped to the last sample beyond the horizon)."""
    k = jnp.clip(step, 0, params.K.shape[0] - 1)
    return LQRParams(params.K[k], params.u_ff[k])


@functools.cache
def tvlqr() -> Controller[TVLQRParams, tuple[()]]:
    """TVLQR tracking law u = u_ff[k] - K[k] (x - x_ref), k = ``obs.step``, saturated; stateless."""

    def init(params: TVLQRParams) -> tuple[()]:
        del params
        return ()

    def torque(params: TVLQRParams, state: tuple[()], obs: Observation) -> tuple[Array, tuple[()]]:
        return pid_lqr.lqr().torque(_at(params, obs.step), state, obs)

    return Controller(init, torque)


@functools.cache
def tvlqr_hybrid() -> Controller[TVLQRHybridParams, PIDState]:
    """tau = alpha tau_TVLQR + (1 - alpha) tau_PID, then saturation and PID's conditional-integration
    anti-windup, exactly as :func:`sts_jax.controllers.pid_lqr.hybrid`."""

    def init(params: TVLQRHybridParams) -> PIDState:
        return PIDState(jnp.zeros_like(params.pid.ki))

    def torque(params: TVLQRHybridParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return pid_lqr.blend(params.alpha, _at(params.tvlqr, obs.step), params.pid, state, obs)

    return Controller(init, torque)


def constant(lqr: LQRParams, n: int) -> TVLQRParams:
    """The fixed LQR as a TVLQR of ``n`` control samples: K(t) = K, u_ff(t) = u_op."""
    return TVLQRParams(jnp.broadcast_to(lqr.K, (n,) + lqr.K.shape), jnp.broadcast_to(lqr.u_op, (n,) + lqr.u_op.shape))


# ---- design -------------------------------------------------------------------------------------------


@functools.partial(jax.jit, static_argnums=0)
def feedforward(sim: Simulator, params: PlantParams, q: Array, qd: Array, qdd: Array) -> Array:
    """Inverse-dynamics torque along a reference, N m, (T, 6): tau = M(q) q'' + gravity, Coriolis and damping
    torques (:func:`sts_jax.controllers.linearize.inverse_dynamics`; q rad, qd rad/s, qdd rad/s^2, each (T, 6))."""
    return linearize.inverse_dynamics(sim, params, q, qd, qdd)


@functools.partial(jax.jit, static_argnums=0)
def linearize_along(sim: Simulator, params: PlantParams, q: Array, qd: Array, u: Array) -> tuple[Array, Array]:
    """A(t) = df/dx (T, 12, 12) and B(t) = df/du (T, 12, 6) of x' = f(x, u) at every sample (q, qd, u) of a
    trajectory (rad, rad/s, N m; each (T, 6)): ``jax.jacfwd`` vmapped over the samples."""
    f = linearize.continuous_dynamics(sim, params)
    x = jnp.concatenate([q, qd], axis=-1)
    return jax.vmap(jax.jacfwd(f, argnums=(0, 1)))(x, u)


def _interp(t0: Array, h: Array, Y: Array, s: Array) -> Array:
    """Piecewise-linear interpolation of samples Y (N, ...) on the uniform grid t0 + k h at time s."""
    n = Y.shape[0]
    x = jnp.clip((s - t0) / h, 0.0, n - 1.0)
    i = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, n - 2)
    w = x - i
    return (1.0 - w) * Y[i] + w * Y[i + 1]


@functools.partial(jax.jit, static_argnames=("max_steps",))
def riccati_backward(
    t: Array,
    A: Array,
    B: Array,
    Q: Array,
    R: Array,
    P_final: Array,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 100_000,
) -> tuple[Array, Array]:
    """Solve -dP/dt = A'P + PA - P B R^-1 B' P + Q backwards from P(t[-1]) = P_final.

    Args:
        t: Uniform sample times, s, (N,) (N >= 2); the solution is saved at them.
        A: df/dx at those times, (N, n, n), linearly interpolated in between.
        B: df/du at those times, (N, n, m), likewise.
        Q: State weight, (n, n), symmetric PSD (its symmetric part is used).
        R: Input weight, (m, m), symmetric PD (its symmetric part is used).
        P_final: Terminal value (n, n), symmetric PSD.
        rtol: diffrax PID step-size controller relative tolerance.
        atol: Its absolute tolerance, in units of P.
        max_steps: Step cap (static); an exhausted cap gives NaN (the solve's throw is off so jit keeps going).

    Returns:
        ``(P, steps)``: P at every t, (N, n, n), symmetrised; the number of accepted steps.
    """
    t = jnp.asarray(t)
    Q, R = _sym(jnp.asarray(Q, t.dtype)), _sym(jnp.asarray(R, t.dtype))
    t0, h = t[0], t[1] - t[0]
    R_inv_Bt = jnp.linalg.solve(R, jnp.swapaxes(B, -1, -2))  # (N, m, n): interpolating it is interpolating B

    def field(s, P, args):
        del args
        A_s, B_s, RB_s = _interp(t0, h, A, s), _interp(t0, h, B, s), _interp(t0, h, R_inv_Bt, s)
        AtP = A_s.T @ P
        return -_sym(AtP + AtP.T - P @ B_s @ (RB_s @ P) + Q)

    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Tsit5(),
        t0=t[-1],
        t1=t[0],
        dt0=-h,
        y0=_sym(jnp.asarray(P_final, t.dtype)),
        saveat=diffrax.SaveAt(ts=t[::-1]),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        throw=False,
    )
    P = jnp.where(sol.result == diffrax.RESULTS.successful, sol.ys, jnp.nan)
    return _sym(P[::-1]), sol.stats["num_accepted_steps"]


def gains(B: Array, R: Array, P: Array) -> Array:
    """K(t) = R^-1 B(t)' P(t), (N, m, n), from B (N, n, m), R (m, m) and P (N, n, n)."""
    return jnp.linalg.solve(_sym(jnp.asarray(R)), jnp.swapaxes(B, -1, -2) @ P)


def final_cost(kind: str, A: Array, B: Array, Q: Array, R: Array) -> Array:
    """P(T) by name (:data:`FINAL_COSTS`) from the last sample's A (n, n), B (n, m) and the weights."""
    if kind == "care":
        return solve_continuous_are(A, B, Q, R)
    raise ValueError(f"unknown TVLQR final cost {kind!r}; final costs are {', '.join(FINAL_COSTS)}")


def design_from(
    t: Array,
    A: Array,
    B: Array,
    u_ff: Array,
    q11: ArrayLike,
    q22: ArrayLike,
    r: ArrayLike,
    *,
    final: str = "care",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 100_000,
) -> tuple[TVLQRParams, Array, Array]:
    """TVLQR gains from a linearisation along the control samples (A (N,12,12), B (N,12,6), u_ff (N,6) N m)
    and per-joint weights (Q = diag(q11, q22), R = diag(r), each (6,)). Returns (params, P, ODE steps)."""
    Q, R = linearize.lqr_weights(jnp.asarray(q11), jnp.asarray(q22), jnp.asarray(r))
    P_T = final_cost(final, A[-1], B[-1], Q, R)
    P, steps = riccati_backward(t, A, B, Q, R, P_T, rtol=rtol, atol=atol, max_steps=max_steps)
    return TVLQRParams(gains(B, R, P), jnp.asarray(u_ff)), P, steps


def design_full(
    sim: Simulator,
    plant_params: PlantParams,
    trajectory: Trajectory,
    qdd: ArrayLike,
    q11: ArrayLike,
    q22: ArrayLike,
    r: ArrayLike,
    *,
    physics_substeps: int,
    final: str = "care",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 100_000,
) -> TVLQRDesign:
    """TVLQR along a trajectory: feed-forward, linearisation and Riccati solve at its control samples.

    The plant is linearised at the total inverse-dynamics torque u_ID (what moves the body along the
    reference); the exoskeleton's feed-forward is u_ID minus the wearer's own torque
    ``trajectory.tau_wearer`` where the wearer helps (the plant receives their sum). Control sample k is
    physics sample k x ``physics_substeps``, where the loop reads the reference.

    Args:
        sim: The simulator (static in the jitted parts).
        plant_params: Plant parameters of the wearer the design is for.
        trajectory: The reference at the physics rate (t s, q rad, qd rad/s, each (T, ...); optional
            ``tau_wearer`` N m, (T, 6)), as the closed loop tracks it.
        qdd: Reference joint accelerations at the trajectory's physics samples, rad/s^2, (T, 6) or longer
            (only the first T rows are read; a scenario's ``reference_qdd()``).
        q11: Per-joint angle weights, (6,), 1/rad^2: Q = diag(q11, q22).
        q22: Per-joint velocity weights, (6,), s^2/rad^2.
        r: Per-joint torque weights, (6,), 1/(N m)^2: R = diag(r).
        physics_substeps: Physics steps per control sample (the loop's ``physics_substeps``).
        final: Terminal condition P(T) (:data:`FINAL_COSTS`).
        rtol: The Riccati solve's relative tolerance (:func:`riccati_backward`).
        atol: Its absolute tolerance.
        max_steps: Its step cap.

    Returns:
        The design at the N = ceil(T / physics_substeps) control samples.
    """
    traj, n_sub = trajectory, int(physics_substeps)
    n = traj.q.shape[0]
    if n_sub < 1:
        raise ValueError(f"physics_substeps must be >= 1, got {physics_substeps}")
    if np.shape(qdd)[0] < n:
        raise ValueError(
            f"qdd has {np.shape(qdd)[0]} samples, the trajectory {n}: q'' must be given at every "
            "physics sample of the trajectory"
        )
    q, qd = traj.q[::n_sub], traj.qd[::n_sub]
    qdd = jnp.asarray(qdd)[:n:n_sub]
    u_id = feedforward(sim, plant_params, q, qd, qdd)
    u_ff = u_id if traj.tau_wearer is None else u_id - traj.tau_wearer[::n_sub]
    A, B = linearize_along(sim, plant_params, q, qd, u_id)
    t = traj.t[::n_sub]
    params, P, steps = design_from(t, A, B, u_ff, q11, q22, r, final=final, rtol=rtol, atol=atol, max_steps=max_steps)
    return TVLQRDesign(t, A, B, P, params, u_id, steps)


def design(
    sim: Simulator,
    plant_params: PlantParams,
    trajectory: Trajectory,
    qdd: ArrayLike,
    q11: ArrayLike,
    q22: ArrayLike,
    r: ArrayLike,
    *,
    physics_substeps: int,
    **options,
) -> TVLQRParams:
    """TVLQR parameters along a trajectory for per-joint weights (Q11 on angles, Q22 on velocities, R on
    torques; each (6,)); the arguments and ``options`` (``final``, ``rtol``, ``atol``, ``max_steps``) as
    :func:`design_full`. ``ValueError`` when the concrete design is not finite."""
    params = design_full(
        sim, plant_params, trajectory, qdd, q11, q22, r, physics_substeps=physics_substeps, **options
    ).params
    if not isinstance(params.K, jax.core.Tracer) and not np.all(np.isfinite(np.asarray(params.K))):
        raise ValueError(
            "TVLQR design failed: K(t) is not finite (the Riccati solve did not converge: raise "
            "tvlqr.max_steps or check the weights)"
        )
    return params
