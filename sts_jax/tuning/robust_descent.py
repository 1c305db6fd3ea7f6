"""Population-robust tuning: gradient descent on a risk measure of J over a population of wearers.

One controller serves every wearer (the exoskeleton does not know who wears it), so a point ``theta`` of
the gain space (:mod:`sts_jax.tuning.gain_space`) gives one set of Hybrid parameters and every member of the
population (:mod:`sts_jax.tuning.population`) is simulated with it in one vmapped batch. The objective is a risk
measure (:mod:`sts_jax.tuning.risk`: mean, CVaR_beta or worst) of the members' costs

    J_i = w1 RMSE_i + w2 effort_i + P x fell_i,

where a member who fell (a diverged rollout) keeps the RMSE and effort of its rollout frozen at the fall
(finite: the frozen pose lies in the range of motion) plus the finite fall penalty P (in units of J). So the
objective and its gradient stay finite when members fall, the gradient of a fallen member still points to
smaller tracking error before the fall, and a fall always costs more than any standing member (P is large
against the J of a standing one). Reports give the fall rate separately and J = +inf for a fall
(:class:`PopulationCosts`).

The gradient is exact through every rollout, forward or reverse mode by the parameter count
(:func:`sts_jax.tuning.descent.value_and_grad_fn` with ``has_aux``): one compile per (population size, risk,
level, parameter keys).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from sts_jax.loop import metrics
from sts_jax.tuning import descent, risk
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning.population import Members, cases


class PopulationCosts(NamedTuple):
    """Per-member outcome of one controller over a population (numpy, (N,)).

    Attributes:
        rmse_total: rad (of the rollout up to the fall, frozen after it, for a fallen member).
        effort: N^2 m^2 s.
        diverged: True where the member fell.
        invalid: True where the member's controller parameters are invalid (a traced lane no law accepts):
            neither a stand nor a fall; ``None``: no member is.
    """

    rmse_total: np.ndarray
    effort: np.ndarray
    diverged: np.ndarray
    invalid: np.ndarray | None = None

    @property
    def scored(self) -> np.ndarray:
        """Members whose outcome counts (not invalid), (N,) bool."""
        return np.ones(np.shape(self.diverged), bool) if self.invalid is None else ~np.asarray(self.invalid, bool)

    def J(self, w1: float, w2: float) -> np.ndarray:
        """Composite index per member; +inf where the member fell or is invalid."""
        return tuning.Costs(self.rmse_total, self.effort, self.diverged, self.invalid).J(w1, w2)

    def penalized(self, w1: float, w2: float, penalty: float) -> np.ndarray:
        """The tuner's finite J per member (see the module docstring; an invalid member is penalised like a
        fall)."""
        fell = np.asarray(self.diverged) | ~self.scored
        return np.asarray(metrics.composite_index(self.rmse_total, self.effort, w1, w2)) + penalty * fell

    @property
    def success_rate(self) -> float:
        """Fraction of the scored members who did not fall (NaN where none is scored)."""
        d = np.asarray(self.diverged)[self.scored]
        return float(1.0 - np.mean(d)) if d.size else float("nan")


def population_costs(
    ev: tuning.Evaluator,
    ctrl: Any,
    members: Members,
    progress: tuning.ProgressFn = tuning.no_progress,
    stage: str = "population",
) -> PopulationCosts:
    """Costs of one controller (parameters ``ctrl``) on every member (a batch of ``ev``'s chunk size)."""
    c = ev.costs(cases(ctrl, members), progress, stage)
    return PopulationCosts(c.rmse_total, c.effort, c.diverged, c.invalid)


class Objective(NamedTuple):
    """What the tuner minimises (traced: one compile serves every risk, level and penalty).

    Attributes:
        kind: ``"mean"``, ``"cvar"`` or ``"worst"`` (:func:`sts_jax.tuning.risk.risk`).
        level: CVaR level beta (the worst 1 - beta fraction); ignored by the others.
        penalty: Fall penalty P, in units of J.
    """

    kind: str
    level: float = 0.8
    penalty: float = 1.0


def member_cases(members: Members) -> tuning.Case:
    """A population's members as a batch of :class:`~sts_jax.tuning.evaluator.Case` without a controller
    (``ctrl`` None: :func:`tune` puts the point's parameters in): each member's plant and wearer torque."""
    return tuning.Case(None, plant=members.params, tau_wearer=members.tau_wearer)


@functools.partial(jax.jit, static_argnames=("static", "to_params", "mode"))
def _risk_value_and_grad(
    theta: Any,
    extra: Any,
    members: tuning.Case,
    w1: Any,
    w2: Any,
    risk_weights: Any,
    level: Any,
    penalty: Any,
    loop_params: Any,
    plant_params: Any,
    trajectory: Any,
    key: Any,
    *,
    static: tuning.Static,
    to_params: Callable[..., Any],
    mode: str,
) -> tuple[tuple[Array, tuple[Array, Array, Array]], Any]:
    """``((risk, (rmse, effort, fell)), d risk / d theta)`` of one parameter point over the members (a batch
    of cases without a controller): the risk of the penalised J (units of J; +inf where the point's controller
    parameters are invalid, so the step is rolled back), each member's RMSE (rad), effort (N^2 m^2 s) and fall
    flag, (N,)."""

    def value(th):
        ctrl = to_params(th, extra)

        def one(member: tuning.Case):
            r = tuning.rollout_case(static, member._replace(ctrl=ctrl), loop_params, plant_params, trajectory, key)
            return r.rmse_total, r.effort, r.diverged, r.invalid

        rmse, effort, fell, invalid = jax.vmap(one)(members)
        J = metrics.composite_index(rmse, effort, w1, w2) + penalty * fell
        return jnp.where(jnp.any(invalid), jnp.inf, risk.mixture(J, risk_weights, level)), (rmse, effort, fell)

    return descent.value_and_grad_fn(value, theta, mode, has_aux=True)(theta)


class RobustPath(NamedTuple):
    """One robust descent: every iterate (index 0 = the start).

    Attributes:
        theta: Iterates of the parameter point (leading axis: iterate), numpy.
        objective: The risk of the penalised J at each iterate.
        fall_rate: Fraction of the (training) population that fell at each iterate.
        accepted: Whether each iterate was kept (False: rolled back, see :func:`tune`).
    """

    theta: Any
    objective: np.ndarray
    fall_rate: np.ndarray
    accepted: np.ndarray

    @property
    def best_index(self) -> int:
        """The kept iterate with the lowest objective: the run's answer."""
        return int(np.argmin(np.where(self.accepted & np.isfinite(self.objective), self.objective, np.inf)))

    @property
    def best_theta(self) -> Any:
        """The parameter point of the best iterate."""
        return jax.tree.map(lambda x: x[self.best_index], self.theta)


def tune(
    ev: tuning.Evaluator,
    to_params: Callable[..., Any],
    theta0: Any,
    extra: Any,
    members: Members | tuning.Case,
    objective: Objective,
    w1: float,
    w2: float,
    learning_rate: float,
    steps: int,
    optimizer: str = "rprop",
    progress: tuning.ProgressFn = tuning.no_progress,
    mode: str = "auto",
    reject_new_falls: bool = True,
    stage: str = "robust descent",
    loop: Any = None,
) -> RobustPath:
    """Minimise ``objective`` over the population ``members`` by optax from one start ``theta0``.

    The controller parameters are ``to_params(theta, extra)`` (a module-level function, e.g.
    :func:`sts_jax.tuning.gain_space.to_params`
    with ``extra`` its :class:`~sts_jax.tuning.gain_space.GainBase`), the same
    for every member. ``ev`` supplies the simulator, controller, loop and scenario (its loop parameters and
    key; its own plant and reference torque are replaced by each member's). ``members`` may also be a batch of
    :class:`~sts_jax.tuning.evaluator.Case` without a controller (e.g. an evaluation ensemble's members,
    :func:`sts_jax.tuning.ensemble.member_cases`), whose loop parameters and noise keys then replace the
    scenario's too; ``loop`` is then the loop structure they need (default: the scenario's).

    A step to a non-finite value or gradient is rolled back and retried at half its size (as
    :func:`sts_jax.tuning.descent.gradient_descent` does); with ``reject_new_falls``, so is a step after which more
    members fall than at the last kept iterate. That is the population form of gradient_descent's rule (a
    step into a fall is not taken): the penalty P makes the objective jump where a member starts to fall,
    a jump its gradient does not see, and without the rule a descent can step across it and wander from
    there. Every evaluation counts against ``steps``; the answer is the best kept iterate.
    """
    sc = ev.scenario
    mode = descent.gradient_mode(theta0, mode)
    risk_weights = risk.one_hot(objective.kind)
    risk.check_level(objective.level)
    batch = member_cases(members) if isinstance(members, Members) else members
    static = ev.static if loop is None else ev.static._replace(loop=loop)

    def value_and_grad(theta):
        return _risk_value_and_grad(
            theta,
            extra,
            batch,
            w1,
            w2,
            risk_weights,
            objective.level,
            objective.penalty,
            sc.loop_params,
            sc.plant_params,
            sc.trajectory,
            sc.key,
            static=static,
            to_params=to_params,
            mode=mode,
        )

    opt = descent.make_optimizer(optimizer, learning_rate, steps)
    theta = theta0
    state = opt.init(theta)
    accepted_theta, last = theta, jax.tree.map(jnp.zeros_like, theta)
    thetas, values, falls, oks = [], [], [], []
    kept_falls = np.inf
    best = np.inf
    progress(stage, 0, steps)
    for k in range(steps + 1):
        (v, (_, _, fell)), g = value_and_grad(theta)
        v = float(v)
        n_fell = int(np.sum(np.asarray(fell)))
        ok = np.isfinite(v) and all(bool(np.all(np.isfinite(np.asarray(x)))) for x in jax.tree.leaves(g))
        ok = ok and not (reject_new_falls and n_fell > kept_falls)
        if ok:
            kept_falls = n_fell
        thetas.append(jax.tree.map(np.asarray, theta))
        values.append(v if np.isfinite(v) else np.inf)
        falls.append(n_fell / max(np.size(np.asarray(fell)), 1))
        oks.append(ok)
        best = tuning.lowest([v], best) if ok else best  # the tuner's objective (risk) at accepted iterates
        progress(stage, k, steps, best_J=best)
        if k == steps:
            break
        if ok:
            accepted_theta = theta
            updates, state = opt.update(g, state)
        else:
            updates = jax.tree.map(lambda u: 0.5 * u, last)
        theta = optax.apply_updates(accepted_theta, updates)
        last = updates
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *thetas)
    return RobustPath(stacked, np.array(values), np.array(falls), np.array(oks))
