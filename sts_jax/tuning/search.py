"""Full-gain tuning: J minimised over every Hybrid parameter jointly, by gradient descent and by CMA-ES.

The search space is :mod:`sts_jax.tuning.gain_space`'s ``theta`` (log multipliers of the PID gains and of the LQR's
Q and R diagonals on a base design, and ``logit_alpha``), so every gain stays positive and within
``[e^-b, e^b]`` of its base value whatever the optimiser proposes. Two tuners spend the same budget of
closed-loop rollouts on the same objective, J = w1 RMSE_total + w2 effort (+inf for a diverged rollout):

* :func:`tune_gradient`: optax (Adam or rprop) on ``jax.grad`` of J through the rollout and the
  differentiable Riccati solve (:func:`sts_jax.tuning.descent.gradient_descent`, reverse mode); one rollout is
  counted per gradient evaluation, so ``steps x starts = budget``. A gradient evaluation costs far more wall
  time than a forward rollout; the trace records both, so the comparison is made on each axis.
* :func:`tune_cmaes`: CMA-ES (evosax) with ``generations x population = budget``; each generation is one
  vmapped batch of forward rollouts (:meth:`sts_jax.tuning.evaluator.Evaluator.costs`).

Both return a :class:`Search` whose trace has (rollouts spent, wall time, best J so far) after every
iteration. Compilation is done before the clock starts and reported apart (``compile_s``). Every random draw
comes from the ``seed`` argument, so a run is reproducible.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np
import optax
from evosax.algorithms import CMA_ES
from jax import Array

from sts_jax.conventions import JOINT_TYPES, JOINTS
from sts_jax.tuning import descent, ensemble, gain_space
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning.gain_space import GainBase

Theta = dict[str, Array]
BatchFitness = Callable[[Theta], np.ndarray]
"""``J`` of a batch of points (every leaf with a leading population axis) -> (P,) numpy, +inf where diverged."""


class Search(NamedTuple):
    """One tuning run.

    Attributes:
        method: ``"gradient"``, ``"cmaes"`` or ``"alpha"`` (alpha-only gradient).
        theta: The best point found (no batch axis).
        J: Its J (+inf if nothing finite was found).
        rollouts: Rollouts spent after each iteration (cumulative), (I,).
        wall_s: Wall time after each iteration, s, cumulative from the first iteration's start, (I,).
        best_J: Best J found so far after each iteration, (I,).
        compile_s: Wall time of compilation (and, for the gradient, the one warm-up evaluation), s; not in
            ``wall_s``.
    """

    method: str
    theta: Theta
    J: float
    rollouts: np.ndarray
    wall_s: np.ndarray
    best_J: np.ndarray
    compile_s: float

    def trace(self) -> dict[str, list]:
        """The trace as lists for ``summary.json`` (best J ``None`` while nothing finite was found)."""
        return {
            "rollouts": self.rollouts.tolist(),
            "wall_s": np.round(self.wall_s, 4).tolist(),
            "best_J": [float(j) if np.isfinite(j) else None for j in self.best_J],
        }


def _point(theta: Any, index: Any = ()) -> Theta:
    """``theta``'s leaves (indexed by ``index``) as JAX arrays: one point of the gain space."""
    return {k: jnp.asarray(np.asarray(v)[index]) for k, v in theta.items()}


@jax.jit
def _params_batch(theta: Theta, base: GainBase) -> Any:
    return jax.vmap(gain_space.to_params, in_axes=(0, None))(theta, base)


def batch_objective(ev: tuning.Evaluator, base: GainBase, w1: float, w2: float) -> BatchFitness:
    """J of a batch of points of the gain space: one vmapped batch of closed-loop rollouts on ``ev``'s
    scenario (its controller must be :func:`sts_jax.controllers.pid_lqr.hybrid`)."""

    def fitness(theta: Theta) -> np.ndarray:
        return ev.costs(_params_batch(theta, base)).J(w1, w2)

    return fitness


class EnsembleFitness:
    """The training risk of a batch of points of the gain space, for CMA-ES on an ensemble.

    Each point's Hybrid parameters are scored on every member of ``ens`` (one vmapped batch per point, one
    compile for all: :func:`sts_jax.tuning.ensemble.grid`) by :func:`sts_jax.tuning.ensemble.training_risk`,
    CVaR_level of J + P x fell, the objective of every ensemble tuner. Every evaluated point is kept with its
    risk and its count of fallen (or invalid) members, so the answer can be chosen under the rule every
    ensemble tuner follows: never one that fells more training members than the start (:meth:`best`).

    Attributes:
        ev: The evaluator (its controller must be :func:`sts_jax.controllers.pid_lqr.hybrid`).
        base: The gain space's base design.
        ens: The training ensemble (the held-out test ensemble is never passed here).
        w1, w2: The weights of J (per rad, per N^2 m^2 s).
        level: CVaR level beta.
        penalty: Fall penalty P, units of J.
        seen: ``(point, risk, falls)`` of every point evaluated, in order.
    """

    def __init__(
        self,
        ev: tuning.Evaluator,
        base: GainBase,
        ens: ensemble.Ensemble,
        w1: float,
        w2: float,
        level: float,
        penalty: float,
    ) -> None:
        self.ev, self.base, self.ens = ev, base, ens
        self.w1, self.w2, self.level, self.penalty = w1, w2, level, penalty
        self.seen: list[tuple[Theta, float, int]] = []

    def __call__(self, theta: Theta) -> np.ndarray:
        costs = ensemble.grid(self.ev, self.ens, _params_batch(theta, self.base))
        out = []
        for i, c in enumerate(costs):
            r = ensemble.training_risk(c, self.w1, self.w2, self.level, self.penalty)
            self.seen.append((_point(theta, i), r, int(np.sum(c.diverged | c.invalid))))
            out.append(r)
        return np.asarray(out, float)

    def best(self, start_falls: int) -> tuple[Theta, float, int]:
        """The lowest-risk point seen that fells no more training members than ``start_falls``: ``(point,
        risk, falls)``; ``ValueError`` if none does (evaluate the start first: it always qualifies)."""
        ok = [s for s in self.seen if s[2] <= start_falls]
        if not ok:
            raise ValueError("no evaluated point fells at most the start's training members: evaluate the start")
        return min(ok, key=lambda s: s[1])


def ranking_fitness(J: np.ndarray, flat: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """The fitness CMA-ES ranks: J where finite; a diverged member (+inf) gets the largest finite J of the
    generation + 1 + its squared distance from the distribution mean.

    CMA-ES uses only the members' order, but evosax ranks ties by their average rank and truncates it, so
    several +inf members would share one recombination weight; the penalty keeps every diverged member
    behind every held one and orders them (the farther from the mean, the worse), with no ties.

    Args:
        J: J of each member, (P,).
        flat: The members as flat vectors, (P, n).
        mean: The distribution mean, (n,).
    """
    J = np.asarray(J, float)
    finite = np.isfinite(J)
    worst = float(J[finite].max()) if finite.any() else 0.0
    penalty = worst + 1.0 + np.sum((np.asarray(flat) - np.asarray(mean)) ** 2, axis=1)
    return np.where(finite, J, penalty)


def _flat(population: Theta) -> np.ndarray:
    """Members as flat vectors (P, n), in the order evosax ravels a solution (``ravel_pytree``)."""
    return np.asarray(jax.vmap(lambda m: jax.flatten_util.ravel_pytree(m)[0])(population))


def cmaes_minimize(
    fitness: BatchFitness,
    theta0: Theta,
    budget: int,
    population_size: int,
    sigma_init: float,
    seed: int,
    progress: tuning.ProgressFn = tuning.no_progress,
    method: str = "cmaes",
    warmup: int = 2,
) -> Search:
    """Minimise ``fitness`` by CMA-ES (evosax ``CMA_ES``) from the mean ``theta0`` with initial std
    ``sigma_init``; ``budget // population_size`` generations (at least one).

    The answer is the best member evaluated (the mean itself is never evaluated). ``ask``, ``tell`` and the
    fitness are compiled before the clock starts, by ``warmup`` throw-away generations from another key (not
    counted in the budget, not used; two, because the state's types settle after the first tell; 0 where the
    fitness is costly and already compiled, e.g. :class:`EnsembleFitness` after scoring the start).
    """
    es = CMA_ES(population_size=population_size, solution=theta0)
    dtype = jnp.result_type(*jax.tree.leaves(theta0))
    params = es.default_params.replace(std_init=jnp.asarray(sigma_init, dtype))
    generations = max(1, budget // population_size)
    key_warm, key = jax.random.split(jax.random.key(seed))

    t0 = time.perf_counter()
    state = es.init(key_warm, theta0, params)
    for _ in range(warmup):  # the state's types settle after the first tell: the second ask compiles again
        pop, state = es.ask(key_warm, state, params)
        fit = ranking_fitness(fitness(pop), _flat(pop), state.mean)
        state, _ = jax.block_until_ready(es.tell(key_warm, pop, jnp.asarray(fit, dtype), state, params))
    compile_s = time.perf_counter() - t0

    key_init, key = jax.random.split(key)
    t0 = time.perf_counter()
    state = es.init(key_init, theta0, params)
    best_J, best_theta = np.inf, _point(theta0)
    rollouts, wall, trace = [], [], []
    progress("CMA-ES", 0, generations)
    for g in range(generations):
        key, k_ask, k_tell = jax.random.split(key, 3)
        pop, state = es.ask(k_ask, state, params)
        J = np.asarray(fitness(pop), float)
        fit = ranking_fitness(J, _flat(pop), np.asarray(state.mean))
        state, _ = es.tell(k_tell, pop, jnp.asarray(fit, dtype), state, params)
        i = int(np.argmin(np.where(np.isfinite(J), J, np.inf)))
        if J[i] < best_J:
            best_J, best_theta = float(J[i]), _point(pop, i)
        rollouts.append((g + 1) * population_size)
        wall.append(time.perf_counter() - t0)
        trace.append(best_J)
        progress("CMA-ES", g + 1, generations, best_J=best_J)
    return Search(method, best_theta, best_J, np.asarray(rollouts), np.asarray(wall), np.asarray(trace), compile_s)


def start_points(theta0: Theta, starts: int, sigma: float, seed: int) -> Theta:
    """``starts`` points stacked on a leading axis: the first ``theta0``, the others ``theta0 + sigma N(0, I)``
    (seeded; the same spread as CMA-ES's first generation)."""
    keys = jax.random.split(jax.random.key(seed), len(theta0))
    out = {}
    for k, (name, v) in zip(keys, sorted(theta0.items())):
        noise = sigma * jax.random.normal(k, (starts,) + jnp.shape(v), jnp.result_type(v))
        out[name] = jnp.asarray(v)[None] + noise.at[0].set(0.0)
    return out


def _timed_descent(
    method: str,
    stage: str,
    descend: Callable[[int, tuning.ProgressFn], list[descent.GDPath]],
    steps: int,
    as_theta: Callable[[Any], Theta],
    progress: tuning.ProgressFn,
) -> Search:
    """The timed skeleton of a gradient search: compile, then run and trace it.

    ``descend(steps, progress)`` runs the descent from every start (one vmapped batch) and returns one
    :class:`~sts_jax.tuning.descent.GDPath` per start; ``descend(0, ...)`` (one evaluation at the starts)
    compiles it before the clock starts (``compile_s``). Then ``steps + 1`` evaluations per start, one rollout
    counted per start each, with the wall time after each. The answer is the lowest-J iterate of any start,
    ``as_theta(path.theta)`` (a pytree of iterates) indexed at it. ``progress`` gets ``stage``, done and
    total counted from 1, and the descent's best J so far.
    """
    t0 = time.perf_counter()
    descend(0, tuning.no_progress)
    compile_s = time.perf_counter() - t0
    marks: list[float] = []

    def record(_: str, done: int, total: int, best_J: float | None = None) -> None:
        marks.append(time.perf_counter() - t0)
        progress(stage, done + 1, total + 1, best_J=best_J)

    t0 = time.perf_counter()
    paths = descend(steps, record)
    J = np.stack([p.J for p in paths])  # (starts, steps + 1)
    s, k = np.unravel_index(int(np.argmin(J)), J.shape)
    theta = _point(as_theta(paths[s].theta), k)
    return Search(
        method,
        theta,
        float(J[s, k]),
        len(paths) * np.arange(1, steps + 2),
        np.asarray(marks),
        np.minimum.accumulate(J.min(axis=0)),
        compile_s,
    )


def tune_gradient(
    ev: tuning.Evaluator,
    base: GainBase,
    theta0: Theta,
    w1: float,
    w2: float,
    budget: int,
    learning_rate: float,
    optimizer: str = "adam",
    starts: int = 1,
    sigma_init: float = 0.5,
    seed: int = 0,
    progress: tuning.ProgressFn = tuning.no_progress,
) -> Search:
    """Minimise J over the gain space by optax on ``jax.grad`` of J through the rollouts
    (:func:`sts_jax.tuning.descent.gradient_descent`, ``to_params = gain_space.to_params``, ``extra = base``).

    ``budget // starts`` gradient evaluations per start (the first at the start point), one rollout counted
    each. Starts: see :func:`start_points`. Use an evaluator with ``checkpoint=True`` (less memory and, here,
    less time in reverse mode). One warm-up evaluation compiles the gradient before the clock starts.
    """
    evals = max(1, budget // starts)
    theta = start_points(theta0, starts, sigma_init, seed)

    def descend(n: int, record: tuning.ProgressFn) -> list[descent.GDPath]:
        return descent.gradient_descent(
            ev, gain_space.to_params, theta, w1, w2, learning_rate, n, optimizer, progress=record, extra=base
        )

    return _timed_descent("gradient", "full-gain gradient", descend, evals - 1, lambda th: th, progress)


def tune_cmaes(
    ev: tuning.Evaluator,
    base: GainBase,
    theta0: Theta,
    w1: float,
    w2: float,
    budget: int,
    population_size: int,
    sigma_init: float,
    seed: int,
    progress: tuning.ProgressFn = tuning.no_progress,
) -> Search:
    """Minimise J over the gain space by CMA-ES (:func:`cmaes_minimize` on :func:`batch_objective`)."""
    return cmaes_minimize(
        batch_objective(ev, base, w1, w2), theta0, budget, population_size, sigma_init, seed, progress
    )


def tune_alpha(
    ev: tuning.Evaluator,
    base: GainBase,
    starts: tuple[float, ...],
    w1: float,
    w2: float,
    learning_rate: float,
    steps: int,
    optimizer: str = "rprop",
    progress: tuning.ProgressFn = tuning.no_progress,
) -> Search:
    """alpha alone by gradient descent (:func:`sts_jax.tuning.descent.alpha_gradient_descent`, forward mode) with
    every other gain at the base design; ``len(starts) x (steps + 1)`` rollouts. Its ``theta`` is
    ``{"logit_alpha": ...}``, a point of the gain space."""
    fixed = gain_space.to_params({}, base)

    def descend(n: int, record: tuning.ProgressFn) -> list[descent.GDPath]:
        return descent.alpha_gradient_descent(ev, fixed, starts, w1, w2, learning_rate, n, optimizer, record)

    return _timed_descent("alpha", "alpha-only gradient", descend, steps, lambda th: {"logit_alpha": th}, progress)


def adam_minimize(
    value_and_grad: Callable[[Theta], tuple[Array, Theta]],
    theta0: Theta,
    learning_rate: float,
    steps: int,
    optimizer: str = "adam",
) -> Theta:
    """Plain optax descent of a differentiable function of a gain-space point (no rollouts; the optimiser of
    :func:`tune_gradient`, from :func:`sts_jax.tuning.descent.make_optimizer`). Returns the last iterate."""
    opt = descent.make_optimizer(optimizer, learning_rate, steps)
    theta, state = theta0, opt.init(theta0)
    for _ in range(steps):
        _, g = value_and_grad(theta)
        updates, state = opt.update(g, state)
        theta = optax.apply_updates(theta, updates)
    return theta


def at_log_bound(theta: dict[str, Any], base: GainBase, fraction: float = 0.99) -> list[str]:
    """The multipliers of a point within ``fraction`` of the log bound b (|log m| >= fraction b), named
    ``"kp[knee]"`` (per joint type) or ``"kp[knee_l]"`` (per joint): where the bound, not J, stopped the search."""
    b = float(base.log_bound)
    out = []
    for key, z in sorted(theta.items()):
        if key == "logit_alpha":
            continue
        log_m = b * np.tanh(np.asarray(z, float) / b)
        names = JOINT_TYPES if log_m.shape[-1] == len(JOINT_TYPES) else JOINTS
        out += [f"{key[4:]}[{n}]" for n, v in zip(names, log_m) if abs(v) >= fraction * b]
    return out


def bound_use(theta: dict[str, Any], base: GainBase) -> float:
    """max |log multiplier| / b over the point's multipliers (1: on the bound; 0: the base design)."""
    b = float(base.log_bound)
    logs = [np.abs(b * np.tanh(np.asarray(z, float) / b)) for k, z in theta.items() if k != "logit_alpha"]
    return float(max((x.max() for x in logs), default=0.0) / b)
