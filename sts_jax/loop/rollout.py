"""Closed-loop rollouts: one ``lax.scan`` over control samples, each in explicit stages.

At control sample k (time t_k = k dt_c)::

    plant state x_k --sensing--> measured (q, q') --controller--> tau_cmd --delay--> --actuation--> tau --physics

* sensing (:mod:`sts_jax.loop.sensing`): what the controller measures (ideal: the true state);
* controller (:mod:`sts_jax.controllers`): any :class:`~sts_jax.controllers.base.Controller`;
* delay: the command reaches the motors ``delay_steps`` control samples later (ideal: 0);
* actuation (:mod:`sts_jax.loop.actuation`): what the motors deliver, once per physics step (ideal: the command);
* physics (:mod:`sts_jax.plant.simulator`): ``physics_substeps`` steps of the simulator's ``dt`` per control
  sample, the command held over them (zero-order hold), so dt_c = physics_substeps x dt.

The static structure of the loop (which sensing and actuation models, substeps, delay-buffer length) is a
:class:`Loop`; its traced parameters are :class:`LoopParams`; the scan carry is a :class:`LoopCarry` with
the PRNG key, the delay buffer and every stage's state. With the ideal stages (the default) the loop is
exactly the one of a plain controller + ``mjx.step`` scan.

Controller and plant parameters are traced pytrees: wrap :func:`rollout_closed_loop` in ``jax.vmap`` over
either (or both) and ``jax.jit`` it; a new batch shape compiles once. ``jax.grad`` of a scalar of the result
(e.g. :func:`composite_cost`) differentiates through every step.

Records hold (t_k, x_k, tau_k) at the control samples k = 0 .. N-1 (tau_k is the torque delivered at the
first physics step of the sample), starting from the reference's initial state. The cost terms use every
physics step: the squared error over the motion window (``t <= ref.t_motion_end``) and the effort.

A rollout that leaves the physically meaningful range (a non-finite state, a joint outside the plant's range
of motion ``sim.joint_range`` — the wearer fell — or |q'| > ``qd_bound``), or that starts from non-physical
plant parameters (:func:`~sts_jax.plant.model.params_valid`), is flagged ``diverged`` and its state frozen from that
step on, so its numbers stay finite and its lane of a vmapped batch cannot poison
the others (or their gradients).

Controller parameters that no law accepts (a non-finite value, a negative PID gain, a blend outside [0, 1]:
:func:`~sts_jax.controllers.base.check_params`) raise ``ValueError`` when they are concrete. Traced ones (a lane
of a vmapped sweep inside ``jit``) cannot raise: such a lane is flagged ``invalid`` instead
(:func:`~sts_jax.controllers.base.params_valid`), never ``diverged`` — it is neither a stand nor a fall. Its
parameters never move the plant (its state stays at the initial pose; its numbers are finite but mean
nothing; its gradient is not defined and may be NaN) and its J is +inf, like a fall's, so no search ever
picks it (the tuners drop a lane whose J is not finite, gradient included); reports exclude it and count it
apart. Every other lane is bit for bit what it is without it.

The reference's sample interval is checked against the simulator's ``dt`` where the rollout is traced, from
the trajectory's static ``sample_dt`` (see :class:`Trajectory`), so a reference at the wrong rate is refused
under ``jit`` too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from sts_jax import conventions
from sts_jax.controllers.base import Controller, Observation
from sts_jax.controllers.base import check_params as check_controller_params
from sts_jax.controllers.base import params_valid as controller_params_valid
from sts_jax.loop import actuation as act
from sts_jax.loop import metrics
from sts_jax.loop import sensing as sen
from sts_jax.plant.model import PlantParams, check_params, default_params, params_valid
from sts_jax.plant.simulator import Simulator


class _TrajectoryFields(NamedTuple):
    t: Array
    q: Array
    qd: Array
    t_motion_end: Array
    tau_wearer: Array | None = None
    sample_dt: float | None = None


class Trajectory(_TrajectoryFields):
    """Reference as a pytree of arrays, sampled at the simulator's physics rate.

    A pytree whose leaves are the arrays; ``sample_dt`` is static metadata (the pytree's auxiliary data, so
    it survives ``jit``, ``vmap`` and ``tree.map``): the rollout compares it with the simulator's ``dt`` at
    trace time, where ``t`` itself is traced.

    Attributes:
        t: Time, s, (T,), uniform step equal to the simulator's time step.
        q: Reference angles, rad, (T, 6) canonical order.
        qd: Reference velocities, rad/s, (T, 6).
        t_motion_end: End of the reference motion, s (scalar): the scoring window is ``t <= t_motion_end``.
        tau_wearer: Torque the wearer's own muscles apply at every physics step, N m, (T, 6), added to the
            exoskeleton's at the plant and not counted in its effort; ``None`` (the default): a passive wearer
            (see :func:`sts_jax.loop.wearer.wearer_torque`).
        sample_dt: Sample interval of ``t``, s, a static Python float; left ``None``, it is read from ``t``
            when ``t`` is concrete (a trajectory built from traced times inside ``jit`` has none and its rate
            is not checked).
    """

    __slots__ = ()

    def __new__(
        cls,
        t: Any,
        q: Any,
        qd: Any,
        t_motion_end: Any,
        tau_wearer: Any = None,
        sample_dt: float | None = None,
    ) -> Trajectory:
        if sample_dt is None and not isinstance(t, jax.core.Tracer) and np.shape(t)[0] > 1:
            t01 = np.asarray(t, dtype=float)[:2]
            sample_dt = float(t01[1] - t01[0])
        return super().__new__(cls, t, q, qd, t_motion_end, tau_wearer, None if sample_dt is None else float(sample_dt))

    def _replace(self, **changes: Any) -> Trajectory:
        """A copy with ``changes``; new times ``t`` without a ``sample_dt`` get theirs read anew."""
        if "t" in changes and "sample_dt" not in changes:
            changes["sample_dt"] = None
        fields = {**self._asdict(), **changes}
        return Trajectory(**fields)

    @classmethod
    def from_reference(cls, ref: Any) -> Trajectory:
        """From any object with ``t``, ``q``, ``qd`` arrays and ``t_motion_end`` (e.g. ``reference.load()``)."""
        t = jnp.asarray(ref.t)
        return cls(t, jnp.asarray(ref.q), jnp.asarray(ref.qd), jnp.asarray(ref.t_motion_end, dtype=t.dtype))

    @property
    def dt(self) -> Array:
        """Sample interval, s."""
        return self.t[1] - self.t[0]


_TRAJECTORY_LEAVES = ("t", "q", "qd", "t_motion_end", "tau_wearer")


def _flatten_trajectory(tr: Trajectory) -> tuple[tuple[tuple[Any, Any], ...], float | None]:
    return tuple((jax.tree_util.GetAttrKey(k), getattr(tr, k)) for k in _TRAJECTORY_LEAVES), tr.sample_dt


def _unflatten_trajectory(sample_dt: float | None, leaves: Any) -> Trajectory:
    # tuple.__new__: unflattening (also with tracers or placeholder leaves) must not read ``t``.
    return tuple.__new__(Trajectory, (*leaves, sample_dt))


jax.tree_util.register_pytree_with_keys(Trajectory, _flatten_trajectory, _unflatten_trajectory)


def check_sample_rate(ref: Trajectory, sim_dt: float) -> None:
    """Raise ``ValueError`` if the reference is not sampled at the simulator's step ``sim_dt`` (s): from its
    concrete ``t`` or, traced, from its static ``sample_dt`` (a relative tolerance of 1e-6)."""
    if not isinstance(ref.t, jax.core.Tracer):
        t01 = np.asarray(ref.t, dtype=float)[:2]
        ref_dt: float | None = float(t01[1] - t01[0]) if t01.size > 1 else None
    else:
        ref_dt = ref.sample_dt
    if ref_dt is not None and abs(ref_dt - sim_dt) > 1e-6 * sim_dt:
        raise ValueError(
            f"reference sampled every {ref_dt:g} s but the simulator steps {sim_dt:g} s; "
            "resample the reference to the physics rate (reference.resample)"
        )


class Rollout(NamedTuple):
    """Result of one closed-loop rollout (every ``decimation``-th control sample recorded).

    Attributes:
        t: Time, s, (N,).
        q, qd: True joint angles (rad) and velocities (rad/s), (N, 6).
        tau: Delivered (saturated) torques, N m, (N, 6).
        q_ref: Reference angles, rad, (N, 6).
        diverged: True if the rollout left the valid range (its state froze there): the wearer fell, or the
            plant parameters are non-physical.
        sq_error_sum: Sum over motion-window physics steps and joints of (q_ref - q)^2, rad^2.
        n_error: Number of (step, joint) samples in that sum.
        effort: Integral of ||tau||^2 dt over the whole rollout, N^2 m^2 s (every physics step).
        invalid: True if the controller parameters break a rule of
            :func:`~sts_jax.controllers.base.check_params` (a traced lane: concrete ones raise). Such a lane is
            never simulated (its records hold the initial pose) and never ``diverged``.
    """

    t: Array
    q: Array
    qd: Array
    tau: Array
    q_ref: Array
    diverged: Array
    sq_error_sum: Array
    n_error: Array
    effort: Array
    invalid: Array

    @property
    def rmse_total(self) -> Array:
        """Pooled RMS tracking error over the motion window and all joints, rad (every physics step)."""
        return jnp.sqrt(self.sq_error_sum / self.n_error)


@dataclasses.dataclass(frozen=True)
class Loop:
    """Static structure of the closed loop (a static argument: a new ``Loop`` compiles anew).

    Attributes:
        sensing: Sensing model (:func:`sts_jax.loop.sensing.ideal` or :func:`~sts_jax.loop.sensing.encoder`).
        actuation: Actuation model (:func:`sts_jax.loop.actuation.ideal` or :func:`~sts_jax.loop.actuation.motor`).
        physics_substeps: Physics steps per control sample (>= 1).
        max_delay: Length - 1 of the command delay buffer: the largest ``LoopParams.delay_steps`` (>= 0).
    """

    sensing: sen.Sensing = sen.IDEAL
    actuation: act.Actuation = act.IDEAL
    physics_substeps: int = 1
    max_delay: int = 0

    def __post_init__(self) -> None:
        if self.physics_substeps < 1:
            raise ValueError(f"physics_substeps must be >= 1, got {self.physics_substeps}")
        if self.max_delay < 0:
            raise ValueError(f"max_delay must be >= 0, got {self.max_delay}")


IDEAL_LOOP = Loop()
"""Ideal sensing and actuation, one physics step per control sample, no delay."""


class LoopParams(NamedTuple):
    """Traced parameters of the loop's stages.

    Attributes:
        sensor: The sensing model's parameters (``()`` for ideal sensing).
        actuator: The actuation model's parameters (``()`` for ideal actuation).
        delay_steps: Command delay in whole control samples, integer in [0, ``Loop.max_delay``].
    """

    sensor: Any = ()
    actuator: Any = ()
    delay_steps: Any = 0


class LoopCarry(NamedTuple):
    """The scan carry: every stage's state, the PRNG key and the running cost terms.

    Attributes:
        sim: Physics state (backend-specific pytree).
        controller: Controller state.
        sensor: Sensing state.
        actuator: Actuation state.
        delay: Command buffer, (max_delay + 1, 6), N m: the command of sample k sits in row k mod length.
        key: PRNG key (split once per control sample by stochastic sensing).
        ok: Not diverged so far.
        sq_error: Running sum of squared motion-window errors, rad^2.
        effort: Running integral of ||tau||^2 dt, N^2 m^2 s.
    """

    sim: Any
    controller: Any
    sensor: Any
    actuator: Any
    delay: Array
    key: Array
    ok: Array
    sq_error: Array
    effort: Array


def _where_tree(pred: Array, a: Any, b: Any) -> Any:
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def rollout_closed_loop(
    sim: Simulator,
    controller: Controller[Any, Any],
    ctrl_params: Any,
    plant_params: PlantParams,
    ref: Trajectory,
    *,
    loop: Loop = IDEAL_LOOP,
    loop_params: LoopParams | None = None,
    key: Array | None = None,
    decimation: int = 1,
    checkpoint: bool = False,
    qd_bound: float = 50.0,
) -> Rollout:
    """Simulate the closed loop over the reference.

    Args:
        sim: The simulator (static).
        controller: Any controller (static); its params are traced.
        ctrl_params: The controller's parameter pytree.
        plant_params: Traced plant parameters (wearer, damping, torque limits, armature).
        ref: Reference at the simulator's time step; its length (a multiple of ``loop.physics_substeps``)
            sets the number of steps, its ``t_motion_end`` the scoring window.
        loop: Static loop structure (sensing and actuation models, substeps, delay buffer).
        loop_params: Traced parameters of the loop's stages (default: none, no delay).
        key: PRNG key for stochastic sensing (default ``jax.random.key(0)``).
        decimation: Record every n-th control sample (cost terms always use every physics step).
        checkpoint: Rematerialise each control sample in reverse mode (``jax.checkpoint``): far less memory
            for ``jax.grad`` at some extra compute.
        qd_bound: Divergence threshold on |q'|, rad/s.

    Returns:
        A :class:`Rollout`.
    """
    return _closed_loop(
        sim,
        controller,
        ctrl_params,
        plant_params,
        ref,
        loop,
        loop_params,
        key,
        decimation,
        checkpoint,
        qd_bound,
        None,
    )[0]


def rollout_observed(
    sim: Simulator,
    controller: Controller[Any, Any],
    ctrl_params: Any,
    plant_params: PlantParams,
    ref: Trajectory,
    *,
    loop: Loop = IDEAL_LOOP,
    loop_params: LoopParams | None = None,
    key: Array | None = None,
    decimation: int = 1,
    checkpoint: bool = False,
    qd_bound: float = 50.0,
) -> tuple[Rollout, Any]:
    """:func:`rollout_closed_loop` that also records the simulator's ``observe(model, state)`` per control sample.

    For a simulator with an ``observe`` method (the contact plant's,
    :meth:`sts_jax.plant.contact.ContactSimulator.observe`: contact forces, centre of pressure, CoM, base pitch).
    The record of sample k is read off the state after the sample's first physics step, whose forward pass ran
    at x_k, so it pairs with the :class:`Rollout`'s record k. The :class:`Rollout` is the one
    :func:`rollout_closed_loop` returns for the same arguments (same loop, same numbers).

    Returns:
        ``(rollout, observations)``: the observations a pytree of the simulator's records, each with a leading
        axis of the rollout's recorded samples.

    Raises:
        ValueError: the simulator has no ``observe`` (a welded plant: nothing to observe beyond the joints).
    """
    observe = getattr(sim, "observe", None)
    if observe is None:
        raise ValueError(f"simulator {type(sim).__name__} has no observe(); only the contact plant's has one")
    roll, obs = _closed_loop(
        sim,
        controller,
        ctrl_params,
        plant_params,
        ref,
        loop,
        loop_params,
        key,
        decimation,
        checkpoint,
        qd_bound,
        observe,
    )
    return roll, obs


def _closed_loop(
    sim: Simulator,
    controller: Controller[Any, Any],
    ctrl_params: Any,
    plant_params: PlantParams,
    ref: Trajectory,
    loop: Loop,
    loop_params: LoopParams | None,
    key: Array | None,
    decimation: int,
    checkpoint: bool,
    qd_bound: float,
    observe: Callable[[Any, Any], Any] | None,
) -> tuple[Rollout, Any]:
    # The loop of rollout_closed_loop; with ``observe`` the scan also records observe(model, state) after each
    # control sample's first physics step. Without it, the traced program is the one it always was.
    lp = LoopParams() if loop_params is None else loop_params
    check_params(plant_params)  # concrete values: a clear error now; traced ones: params_valid flags the lane
    check_controller_params(ctrl_params)
    n_sub = loop.physics_substeps
    n_steps, n_joints = ref.q.shape
    if n_steps % n_sub:
        raise ValueError(f"reference length {n_steps} is not a multiple of physics_substeps = {n_sub}")
    check_sample_rate(ref, sim.dt)
    # Controller parameters no law accepts (a traced lane: concrete ones raised above): the lane is flagged
    # invalid and frozen from the start, so every record and cost term is the initial pose's (finite). The
    # parameters are left as they are: substituting values there (a select on every gain) made XLA fuse the
    # valid lanes' arithmetic differently, a last-bit change of their results.
    ctrl_ok = controller_params_valid(ctrl_params)
    # A non-physical lane is flagged (ok = False from the start) and simulated on the nominal parameters, so
    # nothing downstream sees a NaN: its J is +inf and its gradient exactly zero, not NaN.
    valid = params_valid(plant_params)
    plant_params = jax.tree.map(lambda x, d: jnp.where(valid, x, d), plant_params, default_params(sim.plant))
    if loop.actuation.armature is not None:
        plant_params = plant_params._replace(armature=plant_params.armature + loop.actuation.armature(lp.actuator))
    model = sim.prepare(plant_params)
    dtype = ref.t.dtype
    dt = jnp.asarray(sim.dt, dtype=dtype)
    dt_c = jnp.asarray(sim.dt * n_sub, dtype=dtype)
    tau_limit = plant_params.torque_limit
    q_lo, q_hi = jnp.asarray(sim.joint_range[:, 0]), jnp.asarray(sim.joint_range[:, 1])
    in_motion = conventions.motion_mask(ref.t, ref.t_motion_end)
    key = jax.random.key(0) if key is None else key
    ring = loop.max_delay + 1

    wearer = ref.tau_wearer is not None

    def physics_step(state, inputs):
        d, a_state, ok, sq_err, eff, tau_cmd = state
        q_ref, counts, tau_w = inputs
        q, qd = sim.joint_state(d)
        tau, a_next = loop.actuation.apply(lp.actuator, a_state, tau_cmd, tau_limit, dt)
        d_next = sim.step(model, d, tau + tau_w if wearer else tau)
        q_next, qd_next = sim.joint_state(d_next)
        ok_next = ok & jnp.all(jnp.isfinite(q_next) & jnp.isfinite(qd_next))
        ok_next &= jnp.all((q_next > q_lo) & (q_next < q_hi)) & jnp.all(jnp.abs(qd_next) < qd_bound)
        # Freeze a diverged lane: keep its last valid state.
        d_next = _where_tree(ok_next, d_next, d)
        a_next = _where_tree(ok_next, a_next, a_state)
        tau = jnp.where(ok, tau, 0.0)
        sq_err = sq_err + counts * jnp.sum((q_ref - q) ** 2)
        eff = eff + jnp.sum(tau**2) * dt
        rec = (q, qd, tau) if observe is None else (q, qd, tau, observe(model, d_next))
        return (d_next, a_next, ok_next, sq_err, eff, tau_cmd), rec

    def control_step(c: LoopCarry, inputs):
        k, t_k, q_ref, qd_ref, counts, tau_w = inputs  # q_ref, qd_ref, counts, tau_w: (n_sub, ...) blocks
        q, qd = sim.joint_state(c.sim)
        key, sample_key = jax.random.split(c.key) if loop.sensing.stochastic else (c.key, c.key)
        q_m, qd_m, s_next = loop.sensing.measure(lp.sensor, c.sensor, q, qd, sample_key, dt_c)
        obs = Observation(t_k, k, q_m, qd_m, q_ref[0], qd_ref[0], tau_limit, dt_c)
        tau_cmd, c_next = controller.torque(ctrl_params, c.controller, obs)
        buf = c.delay
        if loop.max_delay:
            buf = buf.at[k % ring].set(tau_cmd)
            tau_cmd = buf[(k - lp.delay_steps) % ring]
        state = (c.sim, c.actuator, c.ok, c.sq_error, c.effort, tau_cmd)
        if n_sub == 1:
            state, rec = physics_step(state, (q_ref[0], counts[0], tau_w[0] if wearer else None))
        else:
            state, recs = jax.lax.scan(physics_step, state, (q_ref, counts, tau_w))
            rec = jax.tree.map(lambda x: x[0], recs)
        d_next, a_next, ok_next, sq_err, eff, _ = state
        c_next = _where_tree(ok_next, c_next, c.controller)
        s_next = _where_tree(ok_next, s_next, c.sensor)
        return LoopCarry(d_next, c_next, s_next, a_next, buf, key, ok_next, sq_err, eff), rec

    if checkpoint:
        control_step = jax.checkpoint(control_step)

    q0, qd0 = ref.q[0], ref.qd[0]
    c_state0 = controller.init(ctrl_params)
    s_state0 = loop.sensing.init(lp.sensor, q0, qd0)
    n_ctrl = n_steps // n_sub
    t_ctrl = ref.t[::n_sub]
    if loop.max_delay or loop.actuation is not act.IDEAL:
        # Before t = 0 the loop is taken to be running at its first command (drive and delay line in
        # steady state), found by one controller call on the first measurement.
        q_m0, qd_m0, _ = loop.sensing.measure(lp.sensor, s_state0, q0, qd0, key, dt_c)
        obs0 = Observation(t_ctrl[0], jnp.asarray(0), q_m0, qd_m0, ref.q[0], ref.qd[0], tau_limit, dt_c)
        tau_first, _ = controller.torque(ctrl_params, c_state0, obs0)
    else:
        tau_first = jnp.zeros(n_joints, dtype)
    zero = jnp.zeros((), dtype)
    carry0 = LoopCarry(
        sim=sim.init(model, q0, qd0),
        controller=c_state0,
        sensor=s_state0,
        actuator=loop.actuation.init(lp.actuator, tau_first),
        delay=jnp.broadcast_to(tau_first, (ring, n_joints)),
        key=key,
        ok=valid & ctrl_ok,
        sq_error=zero,
        effort=zero,
    )
    blocks = (
        ref.q.reshape(n_ctrl, n_sub, n_joints),
        ref.qd.reshape(n_ctrl, n_sub, n_joints),
        in_motion.astype(dtype).reshape(n_ctrl, n_sub),
        None if ref.tau_wearer is None else ref.tau_wearer.reshape(n_ctrl, n_sub, n_joints),
    )
    carry, recs = jax.lax.scan(control_step, carry0, (jnp.arange(n_ctrl), t_ctrl, *blocks))
    q, qd, tau = recs[:3]
    n_err = jnp.sum(in_motion) * n_joints
    s = slice(None, None, decimation)
    observed = None if observe is None else jax.tree.map(lambda x: x[s], recs[3])
    roll = Rollout(
        t_ctrl[s],
        q[s],
        qd[s],
        tau[s],
        ref.q[::n_sub][s],
        ~carry.ok & ctrl_ok,
        carry.sq_error,
        n_err.astype(dtype),
        carry.effort,
        ~ctrl_ok,
    )
    return roll, observed


def composite_cost(rollout: Rollout, w1: ArrayLike, w2: ArrayLike) -> Array:
    """Paper Eq. 5: J = w1 RMSE_total + w2 int ||tau||^2 dt (w1 in 1/rad, w2 in 1/(N^2 m^2 s)).

    +inf for a diverged rollout (the wearer fell, or non-physical parameters) and for an invalid one (controller
    parameters no law accepts), so no search or gradient step ever prefers it; its gradient is zero (the value
    does not depend on the parameters).
    """
    J = metrics.composite_index(rollout.rmse_total, rollout.effort, w1, w2)
    return jnp.where(rollout.diverged | rollout.invalid, jnp.inf, J)
