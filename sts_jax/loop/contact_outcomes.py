"""Sit-to-stand outcomes from the contact plant's physics: seat-off, a fall, and a cost that knows about both.

The records come from :func:`sts_jax.loop.rollout.rollout_observed` on the contact plant
(:class:`~sts_jax.plant.contact.ContactObservation` per control sample: seat and ground reaction forces, the
centre of pressure, the CoM, the base pitch). Thresholds are fractions of the body weight W (the whole
plant's: wearer + exoskeleton, N) and durations in s:

* **Seat-off**: the first sample at which the seat's normal force falls below :data:`SEAT_OFF_FRACTION` x W
  (1 %) and stays below it for :data:`SEAT_OFF_HOLD_S` (or to the end of the records). The hold is needed:
  MuJoCo's soft contact carries load right up to zero penetration (its impedance there is solimp's 0.9, not
  0), so a pelvis sphere that barely touches flickers between ~100 N and exactly 0 from one step to the next.
  A rollout whose seat force starts below it starts standing (seat-off at its first sample).
* **Fall** (after seat-off, or from the start for a standing start): the first sample at which any of
  (a) a foot's normal force has stayed below :data:`FOOT_LIFT_FRACTION` x W for more than
  :data:`FOOT_LIFT_S` (the foot lifted off), (b) the CoM's forward coordinate has stayed outside the heel-toe
  support for more than :data:`COM_OUTSIDE_S`, (c) the floor pushes on any other body (pelvis, knee, shoulder,
  head) with more than :data:`BODY_ON_FLOOR_FRACTION` x W, or (d) the base pitch leaves
  :data:`PITCH_LIMITS_DEG`. Beside these, a rollout the closed loop flagged ``diverged`` (a joint out of its
  range, a velocity bound, non-finite numbers: the welded plant's fall criterion) counts as a fall too.
* **Re-seated**: after seat-off the seat's normal force comes back above the seat-off threshold for more than
  :data:`RESEAT_S` (the wearer sat back down). **Stood**: seat-off happened, and the wearer neither fell nor
  sat back down.

Every function is JAX (usable inside ``jit``/``vmap``: :func:`contact_cost` is J with +inf for a fall, the
contact plant's counterpart of :func:`~sts_jax.loop.rollout.composite_cost`) and takes numpy records too;
:func:`summary` gives plain floats for reports.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

from sts_jax.loop.rollout import Rollout, composite_cost, rollout_observed
from sts_jax.plant import anthropometry as anth
from sts_jax.plant.contact import ContactObservation
from sts_jax.plant.model import PlantParams, plant_mass
from sts_jax.plant.simulator import Simulator

SEAT_OFF_FRACTION = 0.01
"""Seat-off: the seat's normal force below this fraction of body weight."""
SEAT_OFF_HOLD_S = 0.05
"""Seat-off needs the seat's force below the threshold for this long, s (see the module docstring)."""
FOOT_LIFT_FRACTION = 0.01
"""A foot counts as lifted while its normal force is below this fraction of body weight."""
FOOT_LIFT_S = 0.1
"""A foot lifted for longer than this (s) after seat-off is a fall."""
COM_OUTSIDE_S = 0.2
"""The CoM outside the heel-toe support for longer than this (s) after seat-off is a fall."""
BODY_ON_FLOOR_FRACTION = 0.01
"""The floor pushing on a body other than the feet with more than this fraction of body weight is a fall."""
PITCH_LIMITS_DEG = (-30.0, 60.0)
"""Base (pelvis) pitch outside this range (deg, positive leaning forward) is a fall; the shipped reference's
trunk pitch stays within -1 .. 15 deg."""
RESEAT_S = 0.1
"""The seat carrying load again for longer than this (s) after seat-off: the wearer sat back down."""


class ContactOutcome(NamedTuple):
    """Seat-off and fall of one rollout (JAX scalars; NaN times where the event never happens).

    Attributes:
        seat_off_s: Seat-off time, s (the first sample's time for a standing start).
        fell: The fall criterion fired (or the rollout diverged).
        fall_s: When the fall criterion first fired, s (NaN if it never did; NaN too for a fall known only
            from ``diverged``).
        foot_lift: Criterion (a) fired.
        com_outside: Criterion (b) fired.
        body_on_floor: Criterion (c) fired.
        pitch_out: Criterion (d) fired.
        diverged: The closed loop flagged the rollout ``diverged``.
        reseated: The wearer sat back down after seat-off.
        stood: Seat-off, no fall, not re-seated.
        min_com_margin_m: Smallest signed CoM margin over the heel-toe support after seat-off, m (positive
            inside; NaN without seat-off).
    """

    seat_off_s: Array
    fell: Array
    fall_s: Array
    foot_lift: Array
    com_outside: Array
    body_on_floor: Array
    pitch_out: Array
    diverged: Array
    reseated: Array
    stood: Array
    min_com_margin_m: Array


def com_margin(obs: ContactObservation) -> Array:
    """Signed forward margin of the CoM inside the heel-toe support, m, per sample: min(x - heel, toe - x)."""
    x = obs.com_m[..., 0]
    return jnp.minimum(x - obs.support_m[..., 0], obs.support_m[..., 1] - x)


def _run_length(flag: Array) -> Array:
    """Per sample, how many samples in a row (this one included) ``flag`` has held; (T,) integers."""

    def step(run: Array, f: Array) -> tuple[Array, Array]:
        run = jnp.where(f, run + 1, 0)
        return run, run

    return jax.lax.scan(step, jnp.zeros((), jnp.int32), flag)[1]


def _first_time(t: Array, flag: Array) -> Array:
    return jnp.where(jnp.any(flag), t[jnp.argmax(flag)], jnp.nan)


def outcome(t: ArrayLike, obs: ContactObservation, weight_N: ArrayLike, diverged: ArrayLike = False) -> ContactOutcome:
    """Seat-off and the fall criterion (module docstring) of one rollout's records.

    Args:
        t: Record times, s, (T,), uniformly spaced.
        obs: The rollout's contact records (leaves with a leading (T,) axis).
        weight_N: Body weight, N (:meth:`~sts_jax.plant.contact.ContactSimulator.weight`).
        diverged: The rollout's ``diverged`` flag.
    """
    t = jnp.asarray(t)
    obs = jax.tree.map(jnp.asarray, obs)
    W = jnp.asarray(weight_N)
    dt = t[1] - t[0]
    seat_on = obs.seat_normal_N >= SEAT_OFF_FRACTION * W
    ahead = _run_length((~seat_on)[::-1])[::-1]  # samples from each one on that the seat stays off
    lasts = (ahead * dt >= SEAT_OFF_HOLD_S - 1e-9) | (ahead == t.shape[0] - jnp.arange(t.shape[0]))
    seat_off = _first_time(t, (~seat_on) & lasts)
    after = jnp.isfinite(seat_off) & (t >= seat_off)

    def lasting(flag: Array, seconds: float) -> Array:
        return (_run_length(flag & after) * dt > seconds) & after

    lifted = jnp.any(obs.foot_normal_N < FOOT_LIFT_FRACTION * W, axis=-1)
    foot_lift = lasting(lifted, FOOT_LIFT_S)
    com_outside = lasting(com_margin(obs) < 0.0, COM_OUTSIDE_S)
    on_floor = obs.other_floor_N > BODY_ON_FLOOR_FRACTION * W
    lo, hi = np.deg2rad(PITCH_LIMITS_DEG)
    pitch_out = (obs.base_pitch_rad < lo) | (obs.base_pitch_rad > hi)
    fired = foot_lift | com_outside | on_floor | pitch_out
    reseated = jnp.any(lasting(seat_on, RESEAT_S))
    div = jnp.asarray(diverged)
    fell = jnp.any(fired) | div
    margin = jnp.where(after, com_margin(obs), jnp.inf)
    return ContactOutcome(
        seat_off_s=seat_off,
        fell=fell,
        fall_s=_first_time(t, fired),
        foot_lift=jnp.any(foot_lift),
        com_outside=jnp.any(com_outside),
        body_on_floor=jnp.any(on_floor),
        pitch_out=jnp.any(pitch_out),
        diverged=div,
        reseated=reseated,
        stood=jnp.isfinite(seat_off) & ~fell & ~reseated,
        min_com_margin_m=jnp.where(jnp.any(after), jnp.min(margin), jnp.nan),
    )


def contact_cost(rollout: Rollout, obs: ContactObservation, weight_N: ArrayLike, w1: ArrayLike, w2: ArrayLike) -> Array:
    """J = w1 RMSE_total + w2 effort (:func:`~sts_jax.loop.rollout.composite_cost`), +inf where the wearer fell
    on the contact plant (:func:`outcome`) as well as where the rollout diverged or is invalid."""
    fell = outcome(rollout.t, obs, weight_N, rollout.diverged).fell
    J = composite_cost(rollout, w1, w2)
    return jnp.where(fell, jnp.inf, J)


def summary(t: Any, obs: ContactObservation, weight_N: float, diverged: bool = False) -> dict[str, Any]:
    """:func:`outcome` as plain Python values (bools and floats, NaN where an event never happened), plus the
    seated support at the first sample: ``seat_N``, ``feet_N`` and ``support_over_weight`` (their sum over W)."""
    o = outcome(t, obs, weight_N, diverged)
    out: dict[str, Any] = {k: (bool(v) if np.asarray(v).dtype == bool else float(v)) for k, v in o._asdict().items()}
    seat0, feet0 = float(np.asarray(obs.seat_normal_N)[0]), float(np.sum(np.asarray(obs.foot_normal_N)[0]))
    out.update(seat_N=seat0, feet_N=feet0, support_over_weight=(seat0 + feet0) / float(weight_N))
    return out


def weight(sim: Simulator, params: PlantParams) -> Array:
    """Body weight of the plant for these parameters, N (wearer + exoskeleton, g = 9.81 m/s^2)."""
    return plant_mass(sim.plant, params) * anth.G


def rollout_with_falls(
    sim: Simulator, controller: Any, ctrl_params: Any, plant_params: PlantParams, ref: Any, **kwargs: Any
) -> Rollout:
    """The closed loop on the contact plant (:func:`~sts_jax.loop.rollout.rollout_observed`, same keyword
    arguments) with a fall (:func:`outcome`) marked ``diverged``, so every tuner's J is +inf for it and every
    stand rate counts it; an ``invalid`` lane stays only invalid. Unlike a diverged welded rollout, a fallen
    one's records run on past the fall (its state is not frozen)."""
    roll, obs = rollout_observed(sim, controller, ctrl_params, plant_params, ref, **kwargs)
    fell = outcome(roll.t, obs, weight(sim, plant_params), roll.diverged).fell
    return roll._replace(diverged=roll.diverged | (fell & ~roll.invalid))
