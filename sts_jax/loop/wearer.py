"""Partial wearer effort: the wearer's own muscles supply a fraction of the torque the motion needs.

The plant's passive wearer (``effort_fraction = 0``, the default and the worst case) produces no torque, so
the exoskeleton carries the whole body. A wearer who can help contributes

    tau_wearer(t) = f x tau_ID(q_ref(t), q_ref'(t), q_ref''(t)),

a fraction ``f`` in [0, 1] of the inverse-dynamics torque along the reference (what a perfect tracker of the
reference would need), applied at the plant beside the exoskeleton's torque and not counted in its effort.
The exoskeleton supplies the rest: its LQR feed-forward holds (1 - f) of the operating pose's gravity torque
(:func:`exo_linearization`). The paper's plant, with its small gains, behaves like a wearer who does most of
the work; a sweep over ``f`` (``tuning/wearer_effort.toml``) shows how alpha* and the metrics move with it.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from sts_jax.controllers import linearize
from sts_jax.plant.model import PlantParams
from sts_jax.plant.simulator import Simulator


def check_fraction(fraction: float) -> float:
    """``fraction`` if it is a number in [0, 1], else ``ValueError`` naming it."""
    f = float(fraction)
    if not 0.0 <= f <= 1.0:
        raise ValueError(f"wearer effort fraction must lie in [0, 1], got {fraction}")
    return f


def wearer_torque(
    sim: Simulator, params: PlantParams, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike, fraction: ArrayLike
) -> Array:
    """tau_wearer = fraction x inverse dynamics along the reference (q rad, qd rad/s, qdd rad/s^2; (T, 6)),
    N m, (T, 6). Traceable in ``params`` and ``fraction`` (a population of wearers vmaps over both)."""
    return jnp.asarray(fraction) * linearize.inverse_dynamics(sim, params, q, qd, qdd)


def exo_linearization(lin: linearize.Linearization, fraction: ArrayLike) -> linearize.Linearization:
    """The linearisation the exoskeleton designs with when the wearer supplies ``fraction`` of the torque:
    A and B unchanged (the wearer's torque is a function of time, not of the state), the equilibrium input
    u_op scaled by (1 - fraction) (at the resting operating pose the wearer holds that fraction of gravity)."""
    return lin._replace(u_op=(1.0 - jnp.asarray(fraction)) * lin.u_op)
