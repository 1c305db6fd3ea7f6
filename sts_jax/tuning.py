"""Tuning on the composite index J (paper Eq. 5): PID gains, LQR weights, and the blend alpha.

Every controller is evaluated through the one Hybrid law (PID is ``alpha = 0``, LQR ``alpha = 1``, which
reproduce :func:`~sts_jax.controllers.pid` and :func:`~sts_jax.controllers.lqr` bit for bit), so one
compiled, vmapped batch function serves every search. Batches are padded to a fixed chunk size, so each
function compiles once whatever the grid sizes.

Steps, in the order the main job runs them (SPEC §7):

1. :func:`tune_pid`: per joint type, a vmapped grid over multipliers of the paper's PID gains, repeated
   (coordinate-wise "iterative simulation").
2. :func:`lqr_weights_by_rule` and :func:`tune_lqr_scale`: Q, R from a stated rule, then a common
   Q multiplier chosen on J.
3. :func:`alpha_grid_search` and :func:`alpha_gradient_descent`: alpha* by a vmapped grid and by optax Adam
   on ``jax.grad`` of J through the full closed-loop rollout, alpha = sigmoid(theta).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from mujoco import mjx

from sts_jax import linearize as L
from sts_jax import metrics, presets
from sts_jax.controllers import HybridParams, LQRParams, PIDParams, hybrid
from sts_jax.model import JOINT_TYPES, Plant, PlantParams, apply_params
from sts_jax.rollout import Rollout, Trajectory, composite_cost, rollout_closed_loop

ProgressFn = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: called as long steps advance."""


def _no_progress(stage: str, done: int, total: int) -> None:
    del stage, done, total


class Costs(NamedTuple):
    """Scalar outcome of each rollout of a batch (numpy, shape (B,)).

    Attributes:
        rmse_total: rad. effort: N^2 m^2 s. diverged: bool.
    """

    rmse_total: np.ndarray
    effort: np.ndarray
    diverged: np.ndarray

    def J(self, w1: float, w2: float) -> np.ndarray:
        """Composite index per rollout; +inf for a diverged rollout so it is never chosen."""
        J = np.asarray(metrics.composite_index(self.rmse_total, self.effort, w1, w2))
        return np.where(self.diverged, np.inf, J)


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluator:
    """Compiled, vmapped closed-loop evaluation of Hybrid-law parameter batches on one scenario.

    Attributes:
        plant: The plant.
        params: Plant parameters (traced into every rollout).
        ref: Reference trajectory.
        chunk: Batch size every call is padded to (one compile serves every batch).
        checkpoint: Rematerialise steps in reverse mode.
    """

    plant: Plant
    params: PlantParams
    ref: Trajectory
    chunk: int = 64
    checkpoint: bool = False

    def rollout(self, hp: HybridParams) -> Rollout:
        return rollout_closed_loop(self.plant, hybrid(), hp, self.params, self.ref, checkpoint=self.checkpoint)

    def __post_init__(self):
        # One compiled function serves every search and the final evaluation: each call is padded to
        # ``chunk`` rollouts, and the records it returns are cheap next to the simulation itself.
        object.__setattr__(self, "_batch", jax.jit(jax.vmap(self.rollout)))

    def _chunks(self, batch: HybridParams, progress: ProgressFn, stage: str):
        n = jax.tree.leaves(batch)[0].shape[0]
        for start in range(0, n, self.chunk):
            idx = np.minimum(np.arange(start, start + self.chunk), n - 1)  # pad by repeating the last row
            out = self._batch(jax.tree.map(lambda x, i=idx: x[i], batch))
            yield out, min(self.chunk, n - start)
            progress(stage, min(start + self.chunk, n), n)

    def costs(self, batch: HybridParams, progress: ProgressFn = _no_progress, stage: str = "rollouts") -> Costs:
        """Scalar costs of a batch of any size (leading axis of every leaf)."""
        outs = [(np.asarray(o.rmse_total)[:m], np.asarray(o.effort)[:m], np.asarray(o.diverged)[:m])
                for o, m in self._chunks(batch, progress, stage)]
        return Costs(*(np.concatenate(c) for c in zip(*outs)))

    def trajectories(self, batch: HybridParams) -> Rollout:
        """Full rollouts (records of every step, numpy) of a batch of any size."""
        outs = [jax.tree.map(lambda x, m=m: np.asarray(x)[:m], o) for o, m in self._chunks(batch, _no_progress, "")]
        return jax.tree.map(lambda *xs: np.concatenate(xs), *outs)


def stack(params: list) -> HybridParams:
    """Stack a list of parameter pytrees along a new leading (batch) axis."""
    return jax.tree.map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *params)


def as_hybrid(alpha: float, pid: PIDParams, lqr: LQRParams) -> HybridParams:
    return HybridParams(jnp.asarray(alpha, dtype=lqr.K.dtype), pid, lqr)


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
    s_p, s_d = np.tile(kp_scale, 2), np.tile(kd_scale, 2)
    return PIDParams(kp=base.kp * s_p, ki=base.ki * s_p, kd=base.kd * s_d)


def tune_pid(ev: Evaluator, lqr: LQRParams, kp_scales, kd_scales, passes: int, w1: float, w2: float,
             base: PIDParams | None = None, progress: ProgressFn = _no_progress) -> PIDSearch:
    """Tune PID gains per joint type on J, starting from the paper's gains (``base``).

    The grid is every (Kp, Ki) multiplier x Kd multiplier pair (Kp:Ki ratio kept; both sides equal).
    First the same pair is applied to all joints (one batch), because joint-wise search from the paper's
    gains is trapped: with the wearer's weight on them the ankle and knee collapse together, so neither
    improves alone. Then each pass visits hip, knee and ankle in turn and, with the other joints at their
    current best, keeps that joint's best pair. The PID runs alone (alpha = 0); diverged rollouts never win.
    """
    base = presets.paper_pid("pid") if base is None else base
    kp_scales, kd_scales = np.asarray(kp_scales, float), np.asarray(kd_scales, float)
    s_p, s_d = np.ones(3), np.ones(3)
    history = []
    grid = [(a, b) for a in kp_scales for b in kd_scales]
    batch = [as_hybrid(0.0, _scaled_pid(base, np.full(3, a), np.full(3, b)), lqr) for a, b in grid]
    J = ev.costs(stack(batch), progress, "PID common scale").J(w1, w2)
    best = int(np.argmin(J))
    if np.isfinite(J[best]):
        s_p[:], s_d[:] = grid[best]
    history.append({"pass": 0, "joint": "all", "kp_scale": [g[0] for g in grid],
                    "kd_scale": [g[1] for g in grid], "J": J.tolist()})
    for p in range(passes):
        for j, joint in enumerate(JOINT_TYPES):
            batch = []
            for a, b in grid:
                sp, sd = s_p.copy(), s_d.copy()
                sp[j], sd[j] = a, b
                batch.append(as_hybrid(0.0, _scaled_pid(base, sp, sd), lqr))
            J = ev.costs(stack(batch), progress, f"PID pass {p + 1} {joint}").J(w1, w2)
            best = int(np.argmin(J))
            if np.isfinite(J[best]):
                s_p[j], s_d[j] = grid[best]
            history.append({"pass": p + 1, "joint": joint, "kp_scale": [g[0] for g in grid],
                            "kd_scale": [g[1] for g in grid], "J": J.tolist()})
    return PIDSearch(_scaled_pid(base, s_p, s_d), s_p, s_d, history)


def hybrid_pid_part(tuned: PIDParams, rule: str) -> PIDParams:
    """PID gains inside the Hybrid: the tuned PID gains, or those times the paper's Hybrid/PID ratios."""
    if rule == "tuned_pid":
        return tuned
    if rule != "paper_ratio":
        raise ValueError(f"unknown hybrid PID rule {rule!r}")
    pid, part = presets.paper_pid("pid"), presets.paper_pid("hybrid_pid")
    return PIDParams(*(t * h / p for t, h, p in zip(tuned, part, pid)))


# ---- LQR: weights by a stated rule, then a common scale on J -----------------------------------------


@functools.partial(jax.jit, static_argnums=0)
def joint_inertia(plant: Plant, params: PlantParams, q: jnp.ndarray) -> jnp.ndarray:
    """Diagonal of the joint-space inertia matrix M(q), kg m^2, canonical order."""
    mx, j = apply_params(plant, params), plant.joints
    d = mjx.make_data(mx)
    d = mjx.forward(mx, d.replace(qpos=d.qpos.at[j.qpos].set(q * j.sign)))
    return jnp.diagonal(mjx.full_m(mx, d))[j.qvel]


def lqr_weights_by_rule(plant: Plant, params: PlantParams, q_op, rule: str):
    """(Q11, Q22, R) per joint.

    ``"paper"``: Table 3 as is. ``"inertia_scaled"``: the paper's weights were those of a unit-inertia
    double integrator (its "K" = sqrt(Q11/R)); giving a joint of inertia I the same closed-loop natural
    frequency (Q11/R)^(1/4) and damping needs Q11 x I^2 and Q22 x I, with R unchanged. I is the diagonal
    of M(q_op).
    """
    q11, q22, r = presets.paper_lqr_weights()
    if rule == "paper":
        return q11, q22, r
    if rule != "inertia_scaled":
        raise ValueError(f"unknown LQR rule {rule!r}")
    inertia = joint_inertia(plant, params, jnp.asarray(q_op))
    return q11 * inertia**2, q22 * inertia, r


def tune_lqr_scale(ev: Evaluator, lin: L.Linearization, weights, q_scales, pid: PIDParams, w1: float, w2: float,
                   progress: ProgressFn = _no_progress):
    """Pick the common Q multiplier with the lowest J (LQR alone, alpha = 1). Returns (scale, gains, J)."""
    q11, q22, r = weights
    designs = [L.design_lqr(lin, s * q11, s * q22, r) for s in q_scales]
    J = ev.costs(stack([as_hybrid(1.0, pid, d) for d in designs]), progress, "LQR Q scale").J(w1, w2)
    best = int(np.argmin(J))
    return float(q_scales[best]), designs[best], J


# ---- alpha: grid and gradient descent -----------------------------------------------------------------


def alpha_grid_search(ev: Evaluator, base: HybridParams, alphas, progress: ProgressFn = _no_progress) -> Costs:
    """Costs of the Hybrid at every alpha of the grid (one vmapped batch per chunk)."""
    alphas = jnp.asarray(alphas, dtype=base.lqr.K.dtype)
    batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (alphas.shape[0],) + jnp.shape(x)), base)
    return ev.costs(batch._replace(alpha=alphas), progress, "alpha grid")


class GDPath(NamedTuple):
    """One gradient-descent run: alpha and J at every iterate (index 0 = start)."""

    alpha: np.ndarray
    J: np.ndarray

    @property
    def best_alpha(self) -> float:
        """The iterate with the lowest J: the run's answer (the last iterate may still oscillate)."""
        return float(self.alpha[int(np.argmin(self.J))])


def alpha_gradient_descent(ev: Evaluator, base: HybridParams, starts, w1: float, w2: float,
                           learning_rate: float, steps: int, optimizer: str = "rprop",
                           progress: ProgressFn = _no_progress) -> list[GDPath]:
    """Minimise J over alpha = sigmoid(theta) with Adam, from several starts at once (vmapped).

    The gradient is ``jax.grad`` of J through the whole closed-loop MJX rollout. The logit
    parameterisation keeps alpha in (0, 1) without clipping; an optimum on a bound is approached
    asymptotically.

    ``optimizer``: ``"rprop"`` (default; optax's resilient propagation: a per-parameter step that grows
    by 1.2 while the gradient keeps its sign and halves when it flips, starting at ``learning_rate`` in
    theta) converges reliably on this one-dimensional, often flat J; ``"adam"`` uses a cosine-decayed step
    from ``learning_rate``, whose momentum tends to overshoot a flat minimum.
    """

    def J_of_theta(theta):
        out = ev.rollout(base._replace(alpha=jax.nn.sigmoid(theta)))
        return composite_cost(out, w1, w2)

    value_and_grad = jax.jit(jax.vmap(jax.value_and_grad(J_of_theta)))
    if optimizer == "rprop":
        opt = optax.rprop(learning_rate, min_step_size=1e-8, max_step_size=2.0)
    elif optimizer == "adam":
        opt = optax.adam(optax.cosine_decay_schedule(learning_rate, max(steps, 1), alpha=0.02))
    else:
        raise ValueError(f"unknown optimizer {optimizer!r}; use 'rprop' or 'adam'")
    theta = jnp.log(jnp.asarray(starts)) - jnp.log1p(-jnp.asarray(starts))
    state = opt.init(theta)
    alphas, Js = [], []
    for k in range(steps + 1):
        J, g = value_and_grad(theta)
        alphas.append(np.asarray(jax.nn.sigmoid(theta)))
        Js.append(np.asarray(J))
        progress("gradient descent", k, steps)
        if k == steps:
            break
        updates, state = opt.update(g, state)
        theta = optax.apply_updates(theta, updates)
    A, V = np.stack(alphas, 1), np.stack(Js, 1)
    return [GDPath(A[i], V[i]) for i in range(A.shape[0])]


def alpha_star_vs_weight_ratio(alphas, costs: Costs, ratios) -> np.ndarray:
    """alpha minimising RMSE_total + (w2/w1) effort on the grid, for each ratio (from one grid's costs)."""
    alphas = np.asarray(alphas)
    out = []
    for rho in ratios:
        out.append(alphas[int(np.argmin(costs.J(1.0, rho)))])
    return np.array(out)
