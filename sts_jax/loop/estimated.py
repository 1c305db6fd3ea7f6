"""The contact plant's closed loop with what an exoskeleton measures, for a law that estimates the rest.

Per control sample (physics at the control rate, one :meth:`~sts_jax.plant.contact.ContactSimulator.step`):

* the exoskeleton measures y = [the 6 joint angles (encoders), the pelvis pitch and pitch rate (an IMU), the
  base x and z from the legs' kinematics about the heels], in MJCF coordinates (rad, rad/s, m), each angle
  and rate with white Gaussian noise (:class:`Sensors`); the base is
  :meth:`~sts_jax.plant.contact.ContactSimulator.base_from_heels` of the noisy angles with the heels where
  the law's nominal has them at that sample (so its error is the angles' noise times the legs' length plus
  the heels' departure from the nominal's: on this soft floor they sink by about a millimetre as the feet
  take the weight, which anchors fixed at the start would read as a base displacement);
* the law (:mod:`sts_jax.controllers.lqg_law`) turns y into a command, saturated at the torque limits;
* the command reaches the drive ``delay`` samples later and is delivered through a first-order lag
  ``tau_k = (1 - a) tau_{k-1} + a c_{k-delay}`` (the motor model of :mod:`sts_jax.loop.actuation` without
  its rate limit and rotor inertia), with the drive in steady state at the law's first torque before t = 0.

The plant's delay and lag are the loop's, given apart from the law's design, so that a law can be run
against a loop it was not designed for. Units SI; the noise levels are traced.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco.mjx as mjx
import numpy as np
from jax import Array

from sts_jax.controllers import lqg_law
from sts_jax.plant.contact import ContactObservation, ContactSimulator

N_MEASURED = 10
"""Length of y: 6 joint angles, pelvis pitch, pelvis pitch rate, base x, base z."""


class Sensors(NamedTuple):
    """Noise of the exoskeleton's sensors (standard deviations of white Gaussian noise per sample; traced).

    Attributes:
        encoder_rad: Joint angle, rad.
        pitch_rad: Pelvis pitch from the IMU, rad.
        gyro_rad_s: Pelvis pitch rate from the IMU's gyro, rad/s.
    """

    encoder_rad: Array
    pitch_rad: Array
    gyro_rad_s: Array


def _base(sim: ContactSimulator) -> np.ndarray:
    """qpos (= qvel) indices of the base's x, z and pitch."""
    if sim.contacts is None:
        raise ValueError("the estimated loop needs a contact plant (a floating base)")
    return sim.contacts.base


def noiseless() -> Sensors:
    """Sensors without noise."""
    return Sensors(jnp.asarray(0.0), jnp.asarray(0.0), jnp.asarray(0.0))


def measurement_matrix(sim: ContactSimulator, model: mjx.Model) -> np.ndarray:
    """C ((10, nq + nv)) with y = C x for x = [qpos, qvel]: which state each measurement reads."""
    nq, base, jq = model.nq, np.asarray(_base(sim)), np.asarray(sim.joints.qpos)
    C = np.zeros((N_MEASURED, nq + model.nv))
    C[np.arange(6), jq] = 1.0
    C[6, base[2]] = C[7, nq + base[2]] = 1.0
    C[8, base[0]] = C[9, base[1]] = 1.0
    return C


def measurement_covariance(sensors: Sensors, base_m: float | Array) -> Array:
    """Diagonal covariance ((10, 10)) of y for a Kalman filter: the sensors' and ``base_m`` (m) for the
    kinematic base (the propagated angle noise and the heels' movement, which :func:`measure` does not
    draw separately)."""
    std = jnp.concatenate(
        [jnp.full(6, sensors.encoder_rad), jnp.stack([sensors.pitch_rad, sensors.gyro_rad_s]), jnp.full(2, base_m)]
    )
    return jnp.diag(std**2)


def measure(sim: ContactSimulator, model: mjx.Model, state: mjx.Data, heels: Array, sensors: Sensors, key: Array):
    """y ((10,)) at ``state``: noisy angles and pitch rate, the base from their kinematics about ``heels``."""
    base, jq = _base(sim), sim.joints.qpos
    e = jax.random.normal(key, (8,), state.qpos.dtype)
    qpos = state.qpos.at[jq].add(sensors.encoder_rad * e[:6]).at[base[2]].add(sensors.pitch_rad * e[6])
    rate = state.qvel[base[2]] + sensors.gyro_rad_s * e[7]
    xz = sim.base_from_heels(model, qpos, heels)
    return jnp.concatenate([qpos[jq], qpos[base[2]][None], rate[None], xz])


class Records(NamedTuple):
    """Per control sample k of :func:`rollout`.

    Attributes:
        obs: The contact observation of the state at k (seat, feet, CoM, pitch).
        x: The state at k, [qpos, qvel], (nq + nv,).
        tau: The torque delivered over sample k, N m, (6,) canonical.
        estimate_error: The law's estimate of the state at k minus the state, (nq + nv,).
    """

    obs: ContactObservation
    x: Array
    tau: Array
    estimate_error: Array


def rollout(
    sim: ContactSimulator,
    model: mjx.Model,
    law: lqg_law.LQGParams,
    start: mjx.Data,
    *,
    tau_limit: Array,
    delay: int,
    a: Array,
    sensors: Sensors,
    key: Array,
    n: int | None = None,
) -> Records:
    """``n`` control samples (default: the law's) from the physics state ``start`` under ``law``, commands
    saturated at ``tau_limit`` (N m, (6,)), with the loop's command ``delay`` (samples, static) and lag
    coefficient ``a`` (:func:`~sts_jax.controllers.lqg.lag_coefficient`); before t = 0 the drive held
    ``law.U[0]`` and had received the law's nominal commands (traceable; one compile per delay and length)."""
    n = law.X.shape[0] if n is None else n
    last = law.X.shape[0] - 1
    heels = jax.vmap(lambda x: sim.heel_points(model, x[: model.nq]))(law.X)  # the nominal's, per sample
    a = jnp.broadcast_to(jnp.asarray(a, law.U.dtype), (6,))

    def body(carry, k):
        d, memory, held, tau_prev, key = carry
        key, sub = jax.random.split(key)
        x = jnp.concatenate([d.qpos, d.qvel])
        y = measure(sim, model, d, heels[jnp.minimum(k, last)], sensors, sub)
        command, memory = lqg_law.step(law, memory, k, y)
        queue = jnp.concatenate([held, jnp.clip(command, -tau_limit, tau_limit)[None]])
        tau = (1.0 - a) * tau_prev + a * queue[0]
        nxt = sim.step(model, d, tau)
        error = law.X[jnp.minimum(k, last)] + memory.estimate - x
        return (nxt, memory, queue[1:], tau, key), Records(sim.observe(model, nxt), x, tau, error)

    carry = (start, lqg_law.init(law), law.command[:delay], law.U[0], key)
    return jax.lax.scan(body, carry, jnp.arange(n))[1]
