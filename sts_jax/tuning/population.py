"""A seeded population of wearers: plant parameters and wearer torques for one vmapped batch.

Each member is a wearer of the exoskeleton drawn independently from ``[population]`` (SI inside):

* body mass m ~ U(m_lo, m_hi) kg and stature h ~ U(h_lo, h_hi) m, independent. (Mass and stature correlate
  in real people, but the ranges are a design envelope the controller must cover, not a census; independent
  draws put members in the corners of the envelope too, e.g. short and heavy, where a controller is most
  likely to fail.)
* left/right asymmetry a ~ U(-A, A): every wearer segment of the right side is scaled by 1 + a/2 and of the
  left side by 1 - a/2 (``PlantParams.side_mass_scale``, right then left), so the right chain is heavier by a
  fraction a of a nominal side's mass and the **total mass is preserved** (the model's wearer is left/right
  symmetric; a test checks :func:`sts_jax.plant.model.plant_mass`);
* effort fraction f ~ U(f_lo, f_hi): the wearer supplies f of the inverse-dynamics torque along the
  reference (:func:`sts_jax.loop.wearer.wearer_torque`, computed with the member's own body).

A member is one :class:`~sts_jax.tuning.evaluator.Case` (controller, plant = its parameters, tau_wearer = its torque):
:func:`cases` stacks them, so one compiled batch simulates the whole population.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax.config.loader import Population as PopulationSpec
from sts_jax.loop import wearer as wearer_mod
from sts_jax.loop.rollout import Trajectory
from sts_jax.plant import anthropometry, model
from sts_jax.plant.model import Plant, PlantParams
from sts_jax.plant.simulator import Simulator
from sts_jax.tuning import evaluator as tuning


class Population(NamedTuple):
    """N wearers (every array has a leading axis N).

    Attributes:
        params: Stacked plant parameters, one row per member.
        effort_fraction: Share of the inverse-dynamics torque each wearer supplies, in [0, 1], (N,).
        body_mass_kg: Body mass, kg, (N,).
        height_m: Stature, m, (N,).
        asymmetry: a = (right - left) side mass scale, (N,): the right side carries 1 + a/2 of its nominal
            mass, the left 1 - a/2.
    """

    params: PlantParams
    effort_fraction: Array
    body_mass_kg: Array
    height_m: Array
    asymmetry: Array

    @property
    def size(self) -> int:
        """Number of members."""
        return int(self.body_mass_kg.shape[0])


def _uniform(key: Array, lo_hi: tuple[float, ...], n: int) -> Array:
    lo, hi = (float(x) for x in lo_hi)
    return jax.random.uniform(key, (n,), minval=lo, maxval=hi)


def members(base: PlantParams, body_mass_kg: Any, height_m: Any, asymmetry: Any, effort_fraction: Any) -> Population:
    """A population with the given wearers (kg, m, asymmetry a, effort fraction; each (N,)) on ``base``'s
    damping, motor limits, armature and segment scales."""
    m, h, a, f = (
        jnp.atleast_1d(jnp.asarray(x, dtype=float)) for x in (body_mass_kg, height_m, asymmetry, effort_fraction)
    )
    n = m.shape[0]
    stacked = tuning.broadcast(base, n)
    params = stacked._replace(
        body_mass=m,
        height_scale=h / anthropometry.SUBJECT_HEIGHT,
        side_mass_scale=jnp.stack([1.0 + a / 2, 1.0 - a / 2], axis=-1),
    )
    return Population(params, f, m, h, a)


def sample(plant: Plant, spec: PopulationSpec, key: Array, base: PlantParams | None = None) -> Population:
    """``spec.size`` wearers drawn from ``key`` (see the module docstring); ``base`` (default: the plant's
    nominal parameters) supplies every field the population does not vary."""
    base = model.default_params(plant) if base is None else base
    k_m, k_h, k_a, k_f = jax.random.split(key, 4)
    n = spec.size
    m = _uniform(k_m, spec.body_mass_kg, n)
    h = _uniform(k_h, spec.height_m, n)
    a = _uniform(k_a, (-spec.asymmetry, spec.asymmetry), n)
    f = _uniform(k_f, spec.effort_fraction, n)
    return members(base, m, h, a, f)


MEMBERS_PER_CALL = 1024
"""Most members one compiled call takes (a population's wearer torques, an ensemble's rollouts): a call keeps
every member's whole records (about 10 MB a member at 4000 steps in float64), and at 10^4 members the wearer
torques of all at once outgrew an 80 GB GPU."""


def member_calls(n: int, size: int) -> list[np.ndarray]:
    """The member rows of each call when ``n`` members go in calls of ``size`` (the last padded with the last
    member, so every call has one shape: one compile)."""
    return [np.minimum(np.arange(start, start + size), n - 1) for start in range(0, n, size)]


def wearer_torques(sim: Simulator, pop: Population, trajectory: Trajectory, qdd: Any) -> Array:
    """Each member's own torque along the reference (its effort fraction of its inverse dynamics), N m,
    (N, T, 6); ``qdd`` is the reference's acceleration, rad/s^2, (T, 6)."""
    batched = _member_torques(sim, trajectory.q, trajectory.qd, jnp.asarray(qdd))
    n = pop.effort_fraction.shape[0]
    rows = (pop.params, pop.effort_fraction)
    parts = [
        batched(*jax.tree.map(lambda x, idx=idx: x[idx], rows)) for idx in member_calls(n, min(n, MEMBERS_PER_CALL))
    ]
    return jnp.concatenate(parts)[:n]


_TORQUE_FNS: dict[tuple[Any, ...], Callable[..., Array]] = {}
"""The compiled wearer-torque function of each (simulator, reference) seen, by the reference's bytes."""


def _member_torques(sim: Simulator, q: Array, qd: Array, qdd: Array) -> Callable[..., Array]:
    """The jitted, vmapped ``(params, fraction) -> tau_wearer`` along this reference: one per simulator and
    reference (the training and test ensembles of a study share it). The reference stays a constant of the
    program, as it always was: as an argument XLA folds it differently and the torques change in their last
    bits, which a falling wearer amplifies."""
    key = (sim, *(hashlib.sha1(np.ascontiguousarray(np.asarray(x)).tobytes()).hexdigest() for x in (q, qd, qdd)))
    fn = _TORQUE_FNS.get(key)
    if fn is None:
        if len(_TORQUE_FNS) >= 16:
            _TORQUE_FNS.pop(next(iter(_TORQUE_FNS)))
        fn = _TORQUE_FNS[key] = jax.jit(jax.vmap(lambda p, f: wearer_mod.wearer_torque(sim, p, q, qd, qdd, f)))
    return fn


class Members(NamedTuple):
    """What a batch needs of a population: plant parameters (N rows) and wearer torques (N, T, 6), N m."""

    params: PlantParams
    tau_wearer: Array


def batch(sim: Simulator, pop: Population, trajectory: Trajectory, qdd: Any) -> Members:
    """The population as batch inputs (its plant parameters and its wearer torques along ``trajectory``)."""
    return Members(pop.params, wearer_torques(sim, pop, trajectory, qdd))


def cases(ctrl: Any, m: Members) -> tuning.Case:
    """One :class:`~sts_jax.tuning.evaluator.Case` per member with the same controller parameters ``ctrl``."""
    n = jax.tree.leaves(m.params)[0].shape[0]
    return tuning.Case(tuning.broadcast(ctrl, n), plant=m.params, tau_wearer=m.tau_wearer)


def table(pop: Population) -> list[dict[str, float]]:
    """One row per member in report units (kg, m, %, fraction), for CSV tables."""
    return [
        {
            "member": i,
            "body_mass_kg": float(m),
            "height_m": float(h),
            "asymmetry_pct": 100 * float(a),
            "effort_fraction": float(f),
        }
        for i, (m, h, a, f) in enumerate(
            zip(*(np.asarray(x) for x in (pop.body_mass_kg, pop.height_m, pop.asymmetry, pop.effort_fraction)))
        )
    ]
