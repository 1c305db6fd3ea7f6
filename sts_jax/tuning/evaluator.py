"""Tuning on the composite index J (paper Eq. 5): any controller's parameters, by grid and by gradient.

An :class:`Evaluator` is one compiled, vmapped closed-loop batch function for one scenario and one
controller (any :class:`~sts_jax.controllers.base.Controller`). Batches are padded to a fixed chunk size, so it
compiles once whatever the grid sizes. The main job evaluates PID, LQR and Hybrid all through the Hybrid
law (PID is ``alpha = 0``, LQR ``alpha = 1``, which reproduce :func:`~sts_jax.controllers.pid_lqr.pid` and
:func:`~sts_jax.controllers.pid_lqr.lqr` bit for bit), so one compile serves every search.

Generic tools: :func:`grid_search` (costs of a batch of parameter pytrees) here, and gradient descent (optax on
the exact gradient of J through the full rollout, over any parameterisation ``theta -> params``) in
:mod:`sts_jax.tuning.descent`.
The paper's steps, in the order the main job runs them:

1. :func:`tune_pid`: per joint type, a vmapped grid over multipliers of the paper's PID gains, repeated
   (coordinate-wise "iterative simulation").
2. :func:`lqr_weights_by_rule` and :func:`tune_lqr_scale`: Q, R from a stated rule, then a common
   Q multiplier chosen on J.
3. :func:`alpha_grid_search` and :func:`sts_jax.tuning.descent.alpha_gradient_descent`: alpha* by a vmapped
   grid and by optax (rprop by default, or Adam) on the gradient of J, alpha = sigmoid(theta).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax.controllers import linearize, presets
from sts_jax.controllers.base import Controller
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, PIDParams
from sts_jax.conventions import JOINT_TYPES, SIDES
from sts_jax.loop import contact_outcomes, metrics
from sts_jax.loop.rollout import Rollout, rollout_closed_loop
from sts_jax.scenario import Scenario
from sts_jax.tuning import distributed


class ProgressFn(Protocol):
    """``progress(stage, done, total, best_J=None)``: called as long steps advance (``done`` of ``total``).

    ``best_J`` is the lowest objective found so far in a search stage: J (dimensionless) for the grids,
    gradient descents and CMA-ES, the training risk for the robust and ensemble tuners; ``inf`` while every
    candidate so far fell. It is ``None`` where a stage scores nothing (an evaluation, a sweep of another
    parameter, or a batch whose weights the evaluator was not given). The CLI shows it beside each bar.
    """

    def __call__(self, stage: str, done: int, total: int, /, best_J: float | None = None) -> None: ...


def no_progress(stage: str, done: int, total: int, best_J: float | None = None) -> None:
    """A :class:`ProgressFn` that reports nothing."""
    del stage, done, total, best_J


def lowest(values: Any, best: float = math.inf) -> float:
    """The lowest finite value among ``values`` and ``best`` (``inf`` when none is finite): a search's best
    objective so far, as :class:`ProgressFn` reports it."""
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    return float(min(best, float(v.min()))) if v.size else float(best)


class Costs(NamedTuple):
    """Scalar outcome of each rollout of a batch (numpy, shape (B,)).

    Attributes:
        rmse_total: rad. effort: N^2 m^2 s.
        diverged: bool: the rollout fell (or its plant parameters are non-physical).
        invalid: bool: its controller parameters break a rule of
            :func:`~sts_jax.controllers.base.check_params` (a lane of a traced sweep): neither a stand nor a
            fall, never simulated; ``None`` (a hand-built ``Costs``): no lane is.
    """

    rmse_total: np.ndarray
    effort: np.ndarray
    diverged: np.ndarray
    invalid: np.ndarray | None = None

    def J(self, w1: float, w2: float) -> np.ndarray:
        """Composite index per rollout; +inf for a diverged or an invalid rollout, so neither is ever chosen
        (``diverged`` and ``invalid`` tell the two apart)."""
        J = np.asarray(metrics.composite_index(self.rmse_total, self.effort, w1, w2))
        return np.where(self.unusable, np.inf, J)

    @property
    def unusable(self) -> np.ndarray:
        """Lanes with no usable J: diverged or invalid, (B,) bool."""
        d = np.asarray(self.diverged, dtype=bool)
        return d if self.invalid is None else d | np.asarray(self.invalid, dtype=bool)


@functools.lru_cache(maxsize=1)
def batch_sharding() -> jax.sharding.NamedSharding:
    """How batches are laid out: their leading axis split over every device of the run.

    One CPU, a machine with ``XLA_FLAGS=--xla_force_host_platform_device_count=N``, one GPU or eight: the same
    code; ``jax.jit`` partitions the vmapped rollouts along the batch axis and results come back in order.
    In a multi-process run (``jax.distributed``, :func:`sts_jax.tuning.distributed.initialize`) the mesh is
    every process's devices (``jax.devices()``), else this process's own (``jax.local_devices()``). Built once,
    at the first batch: start ``jax.distributed`` before it.
    """
    mesh = jax.sharding.Mesh(np.asarray(distributed.batch_devices()), ("batch",))
    return jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))


class Static(NamedTuple):
    """The static part of a batch evaluation: compiled functions are shared by every evaluator with equal
    statics (simulators and controllers are cached, so two studies of one plant share their compiles)."""

    sim: Any
    controller: Any
    loop: Any
    checkpoint: bool


class Case(NamedTuple):
    """One batch element that varies more than the controller: fields left ``None`` are the scenario's.

    A batch of cases (every non-``None`` field stacked along a leading axis) sweeps controllers, loops and
    wearers together in one compile: e.g. one controller over a population of wearers
    (:mod:`sts_jax.tuning.population`).

    Attributes:
        ctrl: Controller parameters.
        loop: Loop parameters (:class:`~sts_jax.loop.rollout.LoopParams`).
        plant: Plant parameters (:class:`~sts_jax.plant.model.PlantParams`): a wearer.
        tau_wearer: The wearer's own torque along the reference, N m, (T, 6) (see :mod:`sts_jax.loop.wearer`).
        key: PRNG key of the case's sensing noise (a member of an ensemble with its own noise seed).
    """

    ctrl: Any
    loop: Any = None
    plant: Any = None
    tau_wearer: Any = None
    key: Any = None


def rollout_costs(rollout: Rollout) -> tuple[Array, Array, Array, Array]:
    """What :class:`Costs` keeps of a rollout: (rmse_total rad, effort N^2 m^2 s, diverged, invalid), traceable.

    The three come from the scan's running sums, not from the per-step records, so a compiled function that
    returns only these never stores the records (they are dead code): e.g.
    :func:`sts_jax.bench.problem.batch_costs_fn`.
    """
    return rollout.rmse_total, rollout.effort, rollout.diverged, rollout.invalid


def _rollout(
    static: Static, ctrl_params: Any, loop_params: Any, plant_params: Any, trajectory: Any, key: Any
) -> Rollout:
    # The contact plant (a simulator that observes its contacts): a fall counts as diverged.
    contact = getattr(static.sim, "observe", None) is not None
    run = contact_outcomes.rollout_with_falls if contact else rollout_closed_loop
    return run(
        static.sim,
        static.controller,
        ctrl_params,
        plant_params,
        trajectory,
        loop=static.loop,
        loop_params=loop_params,
        key=key,
        checkpoint=static.checkpoint,
    )


def rollout_case(static: Static, case: Case, loop_params: Any, plant_params: Any, trajectory: Any, key: Any) -> Rollout:
    """One rollout of a :class:`Case`, the scenario's values where the case leaves a field ``None``."""
    lp = loop_params if case.loop is None else case.loop
    pp = plant_params if case.plant is None else case.plant
    traj = trajectory if case.tau_wearer is None else trajectory._replace(tau_wearer=case.tau_wearer)
    return _rollout(static, case.ctrl, lp, pp, traj, key if case.key is None else case.key)


@functools.partial(jax.jit, static_argnames=("static", "vary_loop"))
def _batch_rollouts(
    batch: Any, loop_params: Any, plant_params: Any, trajectory: Any, key: Any, *, static: Static, vary_loop: bool
) -> Rollout:
    def one(element):
        if isinstance(element, Case):
            return rollout_case(static, element, loop_params, plant_params, trajectory, key)
        cp, lp = element if vary_loop else (element, loop_params)
        return _rollout(static, cp, lp, plant_params, trajectory, key)

    return jax.vmap(one)(batch)


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluator:
    """Compiled, vmapped closed-loop evaluation of parameter batches of one controller on one scenario.

    Attributes:
        scenario: The problem: simulator, plant parameters, reference, loop and its parameters, PRNG key.
        controller: Any controller; batches are stacks of its parameter pytree (leading axis).
        chunk: Batch size every call is padded to (one compile serves every batch of every evaluator with
            the same simulator, controller, loop and chunk).
        checkpoint: Rematerialise steps in reverse mode.
        vary_loop: Batch elements are ``(ctrl_params, loop_params)`` pairs, so a batch also sweeps the loop's
            traced parameters (noise level, delay, motor lag, ...) in the one compile. (A batch of
            :class:`Case` varies any of controller, loop, wearer and wearer torque, whatever this flag.)
    """

    scenario: Scenario
    controller: Controller[Any, Any]
    chunk: int = 64
    checkpoint: bool = False
    vary_loop: bool = False

    def rollout(self, ctrl_params: Any, loop_params: Any = None) -> Rollout:
        """One closed-loop rollout of the scenario with these controller (and loop) parameters (traceable)."""
        sc = self.scenario
        lp = sc.loop_params if loop_params is None else loop_params
        return _rollout(self.static, ctrl_params, lp, sc.plant_params, sc.trajectory, sc.key)

    @property
    def static(self) -> Static:
        """What the compiled functions specialise on (hashable)."""
        return Static(self.scenario.rollout_sim, self.controller, self.scenario.loop, self.checkpoint)

    @property
    def padded_chunk(self) -> int:
        """The chunk rounded up to a multiple of the devices it is sharded over."""
        n_dev = batch_sharding().mesh.size
        return -(-self.chunk // n_dev) * n_dev

    def _chunks(
        self,
        batch: Any,
        fetch: Callable[[Rollout, int], Any],
        progress: ProgressFn,
        stage: str,
        weights: tuple[float, float] | None = None,
    ) -> Iterator[Any]:
        """``fetch(rollouts, m)`` of each padded chunk of the batch, in order (``m``: its rows that are not
        padding); with ``weights``, what ``fetch`` returns is a :class:`Costs`, whose J ``progress`` reports."""
        n = jax.tree.leaves(batch)[0].shape[0]
        chunk, sharding = self.padded_chunk, batch_sharding()
        sc = self.scenario
        scene = distributed.place_args((sc.loop_params, sc.plant_params, sc.trajectory, sc.key), sharding)
        progress(stage, 0, n)  # the clock starts here, so the first chunk's rate includes its compile
        best = math.inf
        for start in range(0, n, chunk):
            idx = np.minimum(np.arange(start, start + chunk), n - 1)  # pad by repeating the last row
            part = distributed.place_batch(jax.tree.map(lambda x, i=idx: x[i], batch), sharding)
            # Wait for the chunk before reporting it: JAX dispatches asynchronously, and a bar that advances
            # at dispatch shows nothing but the compile of the first chunk.
            out = jax.block_until_ready(self._rollouts(part, scene))
            m = min(chunk, n - start)
            got = fetch(out, m)
            if weights is None:
                progress(stage, min(start + chunk, n), n)
            else:
                best = lowest(got.J(*weights), best)
                progress(stage, min(start + chunk, n), n, best_J=best)
            yield got

    def _rollouts(self, part: Any, scene: Any) -> Any:
        """The compiled rollouts of one placed chunk, with the scenario's placed (loop params, plant params,
        trajectory, key): the one place a chunk is run (a seam the progress tests replace)."""
        return _batch_rollouts(part, *scene, static=self.static, vary_loop=self.vary_loop)

    def costs(
        self,
        batch: Any,
        progress: ProgressFn = no_progress,
        stage: str = "rollouts",
        weights: tuple[float, float] | None = None,
    ) -> Costs:
        """Scalar costs of a batch of any size (leading axis of every leaf), in batch order.

        ``weights`` ``(w1 per rad, w2 per N^2 m^2 s)``: the J by which ``progress`` reports the lowest J so far
        (the batch is a search); the costs returned do not depend on it.
        """
        if _batch_size(batch) == 0:  # an empty sweep has empty costs (no compile, no rollout)
            return Costs(np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool), np.zeros(0, dtype=bool))
        outs = list(self._chunks(batch, _costs_of, progress, stage, weights))
        return Costs(*(np.concatenate(c) for c in zip(*outs)))

    def trajectories(self, batch: Any) -> Rollout:
        """Full rollouts (records of every step, numpy) of a batch of any size (at least one)."""
        if _batch_size(batch) == 0:
            raise ValueError("Evaluator.trajectories: the batch is empty (0 parameter sets); pass at least one")
        outs = list(self._chunks(batch, _rollouts_of, no_progress, ""))
        return jax.tree.map(lambda *xs: np.concatenate(xs), *outs)


def _costs_of(out: Rollout, m: int) -> Costs:
    """The costs of the first ``m`` rollouts of a chunk (the rest is padding), numpy, on every process."""
    return Costs(*(x[:m] for x in distributed.fetch(rollout_costs(out))))


def _rollouts_of(out: Rollout, m: int) -> Rollout:
    """The first ``m`` full rollouts of a chunk (the rest is padding), numpy, on every process."""
    return jax.tree.map(lambda x: x[:m], distributed.fetch(out))


def _batch_size(batch: Any) -> int:
    leaves = jax.tree.leaves(batch)
    if not leaves:
        raise ValueError("the batch has no arrays: stack parameter pytrees along a leading axis (tuning.stack)")
    return int(leaves[0].shape[0])


def stack(params: Sequence[Any]) -> Any:
    """Stack a list of parameter pytrees along a new leading (batch) axis."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params)


def as_hybrid(alpha: float, pid: PIDParams, lqr: LQRParams) -> HybridParams:
    """Hybrid parameters with a scalar alpha in the LQR gain's dtype."""
    return HybridParams(jnp.asarray(alpha, dtype=lqr.K.dtype), pid, lqr)


def broadcast(params: Any, n: int) -> Any:
    """A batch of ``n`` copies of a parameter pytree (leading axis)."""
    return jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), params)


def grid_search(
    ev: Evaluator, batch: Any, w1: float, w2: float, progress: ProgressFn = no_progress, stage: str = "grid"
) -> tuple[Costs, int]:
    """Costs of every candidate of a batch and the index of the lowest finite J (-1 if every one diverged)."""
    costs = ev.costs(batch, progress, stage, weights=(w1, w2))
    J = costs.J(w1, w2)
    return costs, int(np.argmin(J)) if np.isfinite(J).any() else -1


# ---- PID: coordinate-wise grid on J -------------------------------------------------------------------


class PIDSearch(NamedTuple):
    """Result of :func:`tune_pid`.

    Attributes:
        gains: Tuned gains (6 joints).
        kp_scale, kd_scale: Chosen multipliers of the paper's gains per joint type (3,).
        history: One dict per evaluated grid: pass, joint type, the grid and its J values.
    """

    gains: PIDParams
    kp_scale: np.ndarray
    kd_scale: np.ndarray
    history: list[dict]


def _scaled_pid(base: PIDParams, kp_scale: np.ndarray, kd_scale: np.ndarray) -> PIDParams:
    s_p, s_d = np.tile(kp_scale, len(SIDES)), np.tile(kd_scale, len(SIDES))
    return PIDParams(kp=base.kp * s_p, ki=base.ki * s_p, kd=base.kd * s_d)


def tune_pid(
    ev: Evaluator,
    as_params: Callable[[PIDParams], Any],
    kp_scales,
    kd_scales,
    passes: int,
    w1: float,
    w2: float,
    base: PIDParams | None = None,
    progress: ProgressFn = no_progress,
    score: Callable[[Any, str], np.ndarray] | None = None,
) -> PIDSearch:
    """Tune PID gains per joint type on J, starting from the paper's gains (``base``).

    ``score(batch, stage)``: the objective of a stacked batch of controller parameters, one value per row,
    lower is better, +inf never wins (default: each row's nominal J on ``ev``'s scenario; e.g. a training
    ensemble's risk for the ensemble-tuned search, :func:`sts_jax.studies.alpha.ensemble_score`).

    ``as_params`` turns PID gains into the evaluator's controller parameters (``lambda g: g`` for a
    :func:`~sts_jax.controllers.pid_lqr.pid` evaluator; the main job runs PID as the Hybrid at alpha = 0).

    The grid is every (Kp, Ki) multiplier x Kd multiplier pair (Kp:Ki ratio kept; both sides equal).
    First the same pair is applied to all joints (one batch), because joint-wise search from the paper's
    gains is trapped: with the wearer's weight on them the ankle and knee collapse together, so neither
    improves alone. Then each pass visits hip, knee and ankle in turn and, with the other joints at their
    current best, keeps that joint's best pair. Diverged rollouts never win.
    """
    base = presets.paper_pid("pid") if base is None else base
    if score is None:

        def score(batch: Any, stage: str) -> np.ndarray:
            return ev.costs(batch, progress, stage, weights=(w1, w2)).J(w1, w2)

    kp_scales, kd_scales = np.asarray(kp_scales, float), np.asarray(kd_scales, float)
    s_p, s_d = np.ones(len(JOINT_TYPES)), np.ones(len(JOINT_TYPES))
    history = []
    grid = [(a, b) for a in kp_scales for b in kd_scales]
    n_types = len(JOINT_TYPES)
    batch = [as_params(_scaled_pid(base, np.full(n_types, a), np.full(n_types, b))) for a, b in grid]
    J = np.asarray(score(stack(batch), "PID common scale"), float)
    best = int(np.argmin(J))
    if np.isfinite(J[best]):
        s_p[:], s_d[:] = grid[best]
    history.append(
        {"pass": 0, "joint": "all", "kp_scale": [g[0] for g in grid], "kd_scale": [g[1] for g in grid], "J": J.tolist()}
    )
    for p in range(passes):
        for j, joint in enumerate(JOINT_TYPES):
            batch = []
            for a, b in grid:
                sp, sd = s_p.copy(), s_d.copy()
                sp[j], sd[j] = a, b
                batch.append(as_params(_scaled_pid(base, sp, sd)))
            J = np.asarray(score(stack(batch), f"PID pass {p + 1} {joint}"), float)
            best = int(np.argmin(J))
            if np.isfinite(J[best]):
                s_p[j], s_d[j] = grid[best]
            history.append(
                {
                    "pass": p + 1,
                    "joint": joint,
                    "kp_scale": [g[0] for g in grid],
                    "kd_scale": [g[1] for g in grid],
                    "J": J.tolist(),
                }
            )
    return PIDSearch(_scaled_pid(base, s_p, s_d), s_p, s_d, history)


def hybrid_pid_part(tuned: PIDParams, rule: str) -> PIDParams:
    """PID gains inside the Hybrid: ``"tuned_pid"`` the tuned PID gains, ``"paper_ratio"`` those times the
    paper's Hybrid/PID ratios, ``"paper"`` the paper's own Hybrid PID part (Table 3)."""
    if rule == "tuned_pid":
        return tuned
    if rule == "paper":
        return presets.paper_pid("hybrid_pid")
    if rule != "paper_ratio":
        raise ValueError(f"unknown hybrid PID rule {rule!r}")
    pid, part = presets.paper_pid("pid"), presets.paper_pid("hybrid_pid")
    return PIDParams(*(t * h / p for t, h, p in zip(tuned, part, pid)))


# ---- LQR: weights by a stated rule, then a common scale on J -----------------------------------------


def lqr_weights_by_rule(scenario: Scenario, rule: str):
    """(Q11, Q22, R) per joint.

    ``"paper"``: Table 3 as is. ``"inertia_scaled"``: the paper's weights were those of a unit-inertia
    double integrator (its "K" = sqrt(Q11/R)); giving a joint of inertia I the same closed-loop natural
    frequency (Q11/R)^(1/4) and damping needs Q11 x I^2 and Q22 x I, with R unchanged. I is the diagonal
    of M(q_op) at the scenario's operating pose.
    """
    q11, q22, r = presets.paper_lqr_weights()
    if rule == "paper":
        return q11, q22, r
    if rule != "inertia_scaled":
        raise ValueError(f"unknown LQR rule {rule!r}")
    inertia = linearize.joint_inertia(scenario.sim, scenario.plant_params, scenario.q_op)
    return q11 * inertia**2, q22 * inertia, r


def tune_lqr_scale(
    ev: Evaluator,
    lin: linearize.Linearization,
    weights,
    q_scales,
    as_params: Callable[[LQRParams], Any],
    w1: float,
    w2: float,
    progress: ProgressFn = no_progress,
):
    """Pick the common Q multiplier with the lowest J (LQR alone). Returns (scale, gains, J).

    ``as_params`` turns LQR gains into the evaluator's controller parameters (the main job: the Hybrid at
    alpha = 1)."""
    q11, q22, r = weights
    designs = [linearize.design_lqr(lin, s * q11, s * q22, r) for s in q_scales]
    J = ev.costs(stack([as_params(d) for d in designs]), progress, "LQR Q scale", weights=(w1, w2)).J(w1, w2)
    best = int(np.argmin(J))
    return float(q_scales[best]), designs[best], J


# ---- alpha: grid and gradient descent -----------------------------------------------------------------


def alpha_grid_search(
    ev: Evaluator,
    base: HybridParams,
    alphas,
    progress: ProgressFn = no_progress,
    weights: tuple[float, float] | None = None,
) -> Costs:
    """Costs of the Hybrid at every alpha of the grid (one vmapped batch per chunk); with ``weights``
    ``(w1, w2)``, ``progress`` reports the lowest J so far."""
    alphas = jnp.asarray(alphas, dtype=base.lqr.K.dtype)
    return ev.costs(broadcast(base, alphas.shape[0])._replace(alpha=alphas), progress, "alpha grid", weights)


def alpha_star_vs_weight_ratio(alphas, costs: Costs, ratios) -> np.ndarray:
    """alpha minimising RMSE_total + (w2/w1) effort on the grid, for each ratio (from one grid's costs)."""
    alphas = np.asarray(alphas)
    out = []
    for rho in ratios:
        out.append(alphas[int(np.argmin(costs.J(1.0, rho)))])
    return np.array(out)


def alpha_band(
    ratios, alpha_star, lo: float = 0.60, hi: float = 0.70, target: float = 0.65, tol: float = 0.005
) -> dict[str, Any]:
    """Where alpha*(w2/w1) falls in [lo, hi], where it reaches ``target`` (within ``tol``, the grid's half
    step) and between which sampled ratios it steps across ``target``: for the summary and the docs."""
    r, a = np.asarray(ratios, float), np.asarray(alpha_star, float)
    inside = (a >= lo - 1e-12) & (a <= hi + 1e-12)
    hit = np.abs(a - target) <= tol + 1e-12

    def span(mask):
        return [float(r[mask].min()), float(r[mask].max())] if mask.any() else None

    order = np.argsort(r)
    rs, as_ = r[order], a[order]
    crossing = [
        [float(rs[i]), float(rs[i + 1])] for i in range(len(rs) - 1) if (as_[i] - target) * (as_[i + 1] - target) < 0
    ]
    return {
        f"band_{lo:.2f}_{hi:.2f}": span(inside),
        "ratios_in_band": r[inside].tolist(),
        f"reaches_{target:.2f}": bool(hit.any()),
        f"ratios_at_{target:.2f}": r[hit].tolist(),
        f"crosses_{target:.2f}_between": crossing,
    }
