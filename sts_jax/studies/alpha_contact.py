"""What the contact plant adds to an alpha study (``[scenario] contact = true``): outcomes from the physics.

On the contact plant (:mod:`sts_jax.plant.contact`: a floating base on a floor and a seat) the study's
controllers, still designed on the welded plant, are rolled out once more with the contact observations
recorded (:func:`sts_jax.loop.rollout.rollout_observed`), and per controller the report gets
(:func:`sts_jax.loop.contact_outcomes.summary`): seat-off as the instant the seat is unloaded, whether and
when the wearer fell and by which criterion, whether they sat back down, the smallest CoM margin over the
heel-toe support after seat-off, and the seated support at t = 0 (seat + feet against the weight). The time
series behind the figure: the seat's normal force, the ground reaction force of both feet and the CoM's
margin over the support, each per control sample.

The alpha gradient is checked against central differences at the grid's alpha* and at each gradient-descent
answer (:func:`sts_jax.tuning.gradient_check.check_gradient`): through contacts that make and break the
autodiff gradient can blow up, and where it does the study says so and the grid's alpha* is the answer to
trust.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax.controllers.pid_lqr import HybridParams
from sts_jax.loop import contact_outcomes
from sts_jax.loop.rollout import rollout_observed
from sts_jax.scenario import Scenario
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning import gradient_check


class ContactPart(NamedTuple):
    """The contact plant's outcomes of one alpha study.

    Attributes:
        weight_N: The whole plant's weight W (wearer + exoskeleton), N.
        outcomes: Per controller, :func:`sts_jax.loop.contact_outcomes.summary` (plain floats and bools).
        series: Per controller, ``{"t_s", "seat_N", "feet_N", "com_margin_m"}`` arrays per control sample
            (seat normal force, both feet's vertical ground reaction force together, CoM margin over the
            heel-toe support: positive inside).
        gradient: Per checked alpha (``"grid alpha*"``, ``"gradient start <i>"``), the check's alpha, J,
            autodiff and central-difference slopes, and whether the gradient is reliable (with the reason).
    """

    weight_N: float
    outcomes: dict[str, dict[str, Any]]
    series: dict[str, dict[str, np.ndarray]]
    gradient: dict[str, dict[str, Any]]


def observe(scn: Scenario, ev: tuning.Evaluator, params: HybridParams) -> tuple[Any, Any]:
    """One rollout of ``params`` on the scenario's contact plant with its observations (numpy); one compile
    serves every controller of the same evaluator."""
    out = _observed(params, scn.plant_params, scn.trajectory, scn.loop_params, scn.key, static=ev.static)
    roll, obs = jax.tree.map(np.asarray, out)
    return roll, obs


@functools.partial(jax.jit, static_argnames=("static",))
def _observed(
    params: HybridParams, plant_params: Any, trajectory: Any, loop_params: Any, key: Any, *, static: tuning.Static
) -> tuple[Any, Any]:
    return rollout_observed(
        static.sim,
        static.controller,
        params,
        plant_params,
        trajectory,
        loop=static.loop,
        loop_params=loop_params,
        key=key,
    )


def _series(roll: Any, obs: Any) -> dict[str, np.ndarray]:
    return {
        "t_s": np.asarray(roll.t),
        "seat_N": np.asarray(obs.seat_normal_N),
        "feet_N": np.asarray(obs.foot_normal_N).sum(axis=-1),
        "com_margin_m": np.asarray(contact_outcomes.com_margin(obs)),
    }


def check_alpha_gradient(ev: tuning.Evaluator, base: HybridParams, alpha: float, w1: float, w2: float) -> dict:
    """The alpha gradient of J on the contact plant at ``alpha``, against central differences."""
    dtype = base.lqr.K.dtype
    sc = ev.scenario
    scene = (sc.plant_params, sc.trajectory, sc.loop_params, sc.key)

    def J(a: jax.Array) -> jax.Array:
        return _alpha_cost(a, base, w1, w2, *scene, static=ev.static)

    return gradient_row(alpha, gradient_check.check_gradient(J, jnp.asarray([alpha], dtype), mode="forward"))


def gradient_row(alpha: float, chk: gradient_check.GradientCheck) -> dict[str, Any]:
    """A summary's record of an alpha-gradient check at ``alpha``: J, the autodiff and central-difference
    slopes, and whether the gradient is reliable (with the reason)."""
    return {
        "alpha": float(alpha),
        "J": float(chk.value),
        "dJ_dalpha_autodiff": float(chk.ad[0]),
        "dJ_dalpha_central": float(chk.fd[0]),
        "dJ_dalpha_central_half_step": float(chk.fd_half[0]),
        "reliable": bool(chk.reliable),
        "reason": chk.reason,
    }


@functools.partial(jax.jit, static_argnames=("static",))
def _alpha_cost(
    a: jax.Array,
    base: HybridParams,
    w1: Any,
    w2: Any,
    plant_params: Any,
    trajectory: Any,
    loop_params: Any,
    key: Any,
    *,
    static: tuning.Static,
) -> jax.Array:
    """J(alpha) on the contact plant (+inf where the wearer fell), ``a`` of shape (1,): the evaluator's rollout
    (:func:`~sts_jax.tuning.evaluator.rollout_case`), compiled once for every evaluator with equal statics,
    whatever the blend, the point or the scenario's traced values."""
    case = tuning.Case(base._replace(alpha=a[0].astype(base.lqr.K.dtype)))
    roll = tuning.rollout_case(static, case, loop_params, plant_params, trajectory, key)
    return jnp.where(roll.diverged, jnp.inf, w1 * roll.rmse_total + w2 * roll.effort)


def compute(
    scn: Scenario,
    ev: tuning.Evaluator,
    controllers: dict[str, HybridParams],
    base: HybridParams,
    alpha_grid: float,
    alpha_gd: list[float],
    progress: tuning.ProgressFn = tuning.no_progress,
) -> ContactPart:
    """Every named controller's contact outcomes and time series, and the alpha gradient checked at the grid's
    alpha* and at each gradient-descent answer (finite ones)."""
    w1, w2 = scn.weights
    weight = float(contact_outcomes.weight(scn.rollout_sim, scn.plant_params))
    outcomes, series = {}, {}
    progress("contact outcomes", 0, len(controllers))
    for i, (name, params) in enumerate(controllers.items()):
        roll, obs = observe(scn, ev, params)
        outcomes[name] = contact_outcomes.summary(roll.t, obs, weight, bool(roll.diverged))
        series[name] = _series(roll, obs)
        progress("contact outcomes", i + 1, len(controllers))
    points = {"grid alpha*": alpha_grid, **{f"gradient start {i}": a for i, a in enumerate(alpha_gd)}}
    points = {k: float(a) for k, a in points.items() if np.isfinite(a) and 0.0 < a < 1.0}
    gradient = {}
    progress("contact gradient checks", 0, len(points))
    for i, (label, a) in enumerate(points.items()):
        gradient[label] = check_alpha_gradient(ev, base, a, w1, w2)
        progress("contact gradient checks", i + 1, len(points))
    return ContactPart(weight, outcomes, series, gradient)


def summary(part: ContactPart) -> dict[str, Any]:
    """The ``"contact"`` section of the study's summary."""
    return {
        "plant": "floating base on a floor and a rigid seat (mjcf/human_exo_contact.xml); controllers designed "
        "on the welded plant",
        "weight_N": part.weight_N,
        "criteria": {
            "seat_off": f"seat normal force below {contact_outcomes.SEAT_OFF_FRACTION:g} x weight for "
            f"{contact_outcomes.SEAT_OFF_HOLD_S:g} s",
            "fall": f"a foot unloaded (< {contact_outcomes.FOOT_LIFT_FRACTION:g} x weight) for more than "
            f"{contact_outcomes.FOOT_LIFT_S:g} s after seat-off, the CoM outside the heel-toe support for more "
            f"than {contact_outcomes.COM_OUTSIDE_S:g} s, the floor pushing another body with more than "
            f"{contact_outcomes.BODY_ON_FLOOR_FRACTION:g} x weight, the pelvis pitch outside "
            f"{contact_outcomes.PITCH_LIMITS_DEG} deg, or the welded criterion (joint range, speed)",
        },
        "outcomes": part.outcomes,
        "gradient_check": part.gradient,
        "gradient_reliable": all(g["reliable"] for g in part.gradient.values()) if part.gradient else None,
    }
