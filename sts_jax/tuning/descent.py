"""Gradient descent on the composite index J through the whole closed-loop rollout.

:func:`gradient_descent` runs optax (:func:`make_optimizer`: rprop or Adam) from a batch of starts at once over
any parameterisation ``theta -> params`` of an :class:`~sts_jax.tuning.evaluator.Evaluator`'s controller, with
the exact gradient in forward or reverse mode (:func:`value_and_grad_fn`, the rule :func:`gradient_mode`); a step
into a rollout that falls (J = inf) is rolled back and halved. :func:`alpha_gradient_descent` is the paper's
alpha* by descent, alpha = sigmoid(theta). One compile per (evaluator statics, parameterisation, mode, shapes):
the compiled gradient is shared by every run with the same keys.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax import Array

from sts_jax.controllers.pid_lqr import HybridParams
from sts_jax.loop.rollout import composite_cost
from sts_jax.tuning.evaluator import Evaluator, ProgressFn, Static, _rollout, lowest, no_progress


class GDPath(NamedTuple):
    """One gradient-descent run: the parameter and J at every iterate (index 0 = start).

    Attributes:
        theta: Iterates of the optimised parameter pytree (leading axis: iterate).
        J: J at each iterate.
        alpha: For :func:`alpha_gradient_descent`, alpha = sigmoid(theta) at each iterate (else ``None``).
    """

    theta: Any
    J: np.ndarray
    alpha: Any = None

    @property
    def best_index(self) -> int:
        """The iterate with the lowest J: the run's answer (the last iterate may still oscillate)."""
        return int(np.argmin(self.J))

    @property
    def best_alpha(self) -> float:
        """alpha at the best iterate; NaN when every iterate diverged (no answer)."""
        return float(self.alpha[self.best_index]) if np.isfinite(self.J).any() else float("nan")


def make_optimizer(name: str, learning_rate: float, steps: int) -> optax.GradientTransformation:
    """``"rprop"``: optax's resilient propagation, a per-parameter step that grows by 1.2 while the gradient
    keeps its sign and halves when it flips, starting at ``learning_rate``; robust on a flat J.
    ``"adam"``: Adam with a cosine-decayed step from ``learning_rate``; its momentum tends to overshoot a flat
    minimum."""
    if name == "rprop":
        return optax.rprop(learning_rate, min_step_size=1e-8, max_step_size=2.0)
    if name == "adam":
        return optax.adam(optax.cosine_decay_schedule(learning_rate, max(steps, 1), alpha=0.02))
    raise ValueError(f"unknown optimizer {name!r}; use 'rprop' or 'adam'")


FORWARD_MODE_MAX_PARAMS = 8
"""With at most this many scalar parameters, gradients are taken in forward mode (see :func:`value_and_grad_fn`)."""

FORWARD_MODE_MAX_PARAMS_GPU = 64
"""... and with at most this many on a GPU, where forward mode's tangents run in parallel: the all-gains gradient
(37 parameters) measured 2.1-2.9 x a forward rollout there in forward mode against 4.9-15 x in reverse (H100,
float32, B = 1 and 64, both backends), while on a 2-core CPU reverse mode was the cheaper (7.6-8.2 x against
9.9-13.5 x; ``python -m sts_jax.bench --sections gradients --grad-modes J_gains,gains_reverse,gains_forward``)."""


def gradient_mode(theta_example: Any, mode: str = "auto") -> str:
    """``mode`` with ``"auto"`` resolved: forward for at most :data:`FORWARD_MODE_MAX_PARAMS` scalars in
    ``theta_example`` (one start, no batch axis), or :data:`FORWARD_MODE_MAX_PARAMS_GPU` where JAX's default
    backend is a GPU; else reverse."""
    if mode != "auto":
        return mode
    n = sum(int(np.prod(np.shape(x))) for x in jax.tree.leaves(theta_example))
    limit = FORWARD_MODE_MAX_PARAMS_GPU if jax.default_backend() == "gpu" else FORWARD_MODE_MAX_PARAMS
    return "forward" if n <= limit else "reverse"


def value_and_grad_fn(
    f: Callable[[Any], Any], theta_example: Any, mode: str = "auto", has_aux: bool = False
) -> Callable[[Any], tuple[Any, Any]]:
    """``theta -> (f(theta), df/dtheta)`` for a scalar ``f`` of a parameter pytree, by the cheaper mode.

    * ``"forward"``: one ``jax.jvp`` per scalar parameter (``jax.jacfwd``), carried along the rollout with no
      stored residuals: about 3 forward rollouts' cost per parameter and no memory growth with the horizon.
      Best for few parameters (alpha, per-phase alpha).
    * ``"reverse"``: ``jax.value_and_grad``: cost independent of the parameter count (about 10 forward
      rollouts) but memory grows with the horizon; use the evaluator's ``checkpoint`` for long rollouts or
      large batches. Best for many parameters (full-gain tuning).
    * ``"auto"``: forward when the pytree has at most :data:`FORWARD_MODE_MAX_PARAMS` scalars (per start:
      ``theta_example`` without its leading batch axis), :data:`FORWARD_MODE_MAX_PARAMS_GPU` on a GPU, else
      reverse (:func:`gradient_mode`).

    All three give the same gradient (a test checks it).

    With ``has_aux``, ``f`` returns ``(scalar, aux)`` and the function returns ``((f, aux), df/dtheta)``, as
    ``jax.value_and_grad(f, has_aux=True)`` does; ``aux`` is not differentiated.
    """
    mode = gradient_mode(theta_example, mode)
    if mode == "reverse":
        return jax.value_and_grad(f, has_aux=has_aux)
    if mode != "forward":
        raise ValueError(f"unknown gradient mode {mode!r}; use 'auto', 'forward' or 'reverse'")

    def f_with_value(theta):
        out = f(theta)
        return (out[0] if has_aux else out), out

    def fwd(theta):
        # The value (and aux) ride along as jacfwd's auxiliary output: no separate forward rollout.
        grad, out = jax.jacfwd(f_with_value, has_aux=True)(theta)
        return out, grad

    return fwd


def gradient_descent(
    ev: Evaluator,
    to_params: Callable[..., Any],
    theta0: Any,
    w1: float,
    w2: float,
    learning_rate: float,
    steps: int,
    optimizer: str = "rprop",
    progress: ProgressFn = no_progress,
    mode: str = "auto",
    extra: Any = None,
) -> list[GDPath]:
    """Minimise J(to_params(theta)) by optax from a batch of starts at once (vmapped over the leading axis).

    The gradient of J through the whole closed-loop rollout is exact, by forward or reverse mode
    (``mode``, see :func:`value_and_grad_fn`; per start, ``theta0`` without its leading axis decides
    ``"auto"``). With ``extra`` (a traced pytree), the parameters are ``to_params(theta, extra)``: a
    module-level ``to_params`` then lets later runs reuse the compiled gradient. Returns one :class:`GDPath`
    per start; each run's answer is its lowest-J iterate.
    """
    sc = ev.scenario
    one_start = jax.tree.map(lambda x: x[0], theta0)
    mode = gradient_mode(one_start, mode)

    def value_and_grad(theta):
        return _batch_value_and_grad(
            theta,
            extra,
            w1,
            w2,
            sc.loop_params,
            sc.plant_params,
            sc.trajectory,
            sc.key,
            static=ev.static,
            to_params=to_params,
            mode=mode,
        )

    opt = make_optimizer(optimizer, learning_rate, steps)
    theta = theta0
    state = opt.init(theta)
    thetas, Js = [], []
    accepted, last = theta, jax.tree.map(jnp.zeros_like, theta)
    best = math.inf
    for k in range(steps + 1):
        J, g = value_and_grad(theta)
        J = np.asarray(J)
        thetas.append(jax.tree.map(np.asarray, theta))
        Js.append(J)
        best = lowest(J, best)
        progress("gradient descent", k, steps, best_J=best)
        # A step into a diverged rollout (J = inf) or a NaN is rejected, not applied: that run goes back to
        # its last finite iterate and retries half the step (a start that diverges cannot move: its J is inf).
        bad = ~np.isfinite(J)
        accepted = _where_lanes(bad, accepted, theta)
        if k == steps:
            break
        g = _where_lanes(bad, jax.tree.map(jnp.zeros_like, g), g)
        updates, state = opt.update(g, state)
        updates = _where_lanes(bad, jax.tree.map(lambda u: 0.5 * u, last), updates)
        theta = optax.apply_updates(accepted, updates)
        last = updates
    V = np.stack(Js, 1)
    return [
        GDPath(jax.tree.map(lambda *xs, i=i: np.stack([x[i] for x in xs]), *thetas), V[i]) for i in range(V.shape[0])
    ]


def _where_lanes(mask: np.ndarray, a: Any, b: Any) -> Any:
    """Per batch lane (leading axis): ``a`` where ``mask``, else ``b``."""
    return jax.tree.map(lambda x, y: jnp.where(jnp.reshape(mask, (-1,) + (1,) * (jnp.ndim(x) - 1)), x, y), a, b)


@functools.partial(jax.jit, static_argnames=("static", "to_params", "mode"))
def _batch_value_and_grad(
    theta: Any,
    extra: Any,
    w1: Any,
    w2: Any,
    loop_params: Any,
    plant_params: Any,
    trajectory: Any,
    key: Any,
    *,
    static: Static,
    to_params: Callable[..., Any],
    mode: str,
) -> tuple[Array, Any]:
    def J_of_theta(th):
        params = to_params(th) if extra is None else to_params(th, extra)
        return composite_cost(_rollout(static, params, loop_params, plant_params, trajectory, key), w1, w2)

    one_start = jax.tree.map(lambda x: x[0], theta)
    return jax.vmap(value_and_grad_fn(J_of_theta, one_start, mode))(theta)


def _alpha_params(theta: Array, base: HybridParams) -> HybridParams:
    return base._replace(alpha=jax.nn.sigmoid(theta))


def alpha_gradient_descent(
    ev: Evaluator,
    base: HybridParams,
    starts,
    w1: float,
    w2: float,
    learning_rate: float,
    steps: int,
    optimizer: str = "rprop",
    progress: ProgressFn = no_progress,
    mode: str = "auto",
) -> list[GDPath]:
    """Minimise J over alpha = sigmoid(theta) from several starts at once (see :func:`gradient_descent`).

    The logit parameterisation keeps alpha in (0, 1) without clipping; an optimum on a bound is approached
    asymptotically. ``optimizer``: see :func:`make_optimizer`.
    """
    theta0 = jnp.log(jnp.asarray(starts)) - jnp.log1p(-jnp.asarray(starts))
    paths = gradient_descent(
        ev, _alpha_params, theta0, w1, w2, learning_rate, steps, optimizer, progress, mode, extra=base
    )
    return [p._replace(alpha=np.asarray(jax.nn.sigmoid(jnp.asarray(p.theta)))) for p in paths]
