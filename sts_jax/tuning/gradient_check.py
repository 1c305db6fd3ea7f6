"""Is a gradient of a closed-loop cost trustworthy here? Autodiff against central differences, per parameter.

On the welded plant the gradient of J agrees with finite differences to many digits. On the contact plant it
does only while the contacts persist (a standing hold): where contacts make and break (seat-off, a foot
lifting, a fall) the rollout is chaotic, the autodiff gradient grows without bound (1e27 and more, NaN in
float32) and finite differences stop converging as the step shrinks. A gradient tuner there must check
itself: :func:`check_gradient` compares the autodiff gradient with central differences at two step sizes and
says whether the gradient is ``reliable`` (and why not); grid and CMA-ES results do not need it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax.tuning.descent import value_and_grad_fn


class GradientCheck(NamedTuple):
    """Outcome of :func:`check_gradient` (numpy, one entry per scalar parameter, flattened).

    Attributes:
        value: f(theta).
        ad: The autodiff gradient.
        fd: Central differences at step h.
        fd_half: Central differences at step h / 2.
        rel_error: |ad - fd| / max(|fd|, atol) per parameter.
        reliable: The gradient can be trusted: finite, the two difference quotients agree (they converge)
            and the autodiff gradient agrees with them, each within ``rtol``.
        reason: ``""`` when reliable, else what failed, in words ("gradient unreliable: ...").
    """

    value: float
    ad: np.ndarray
    fd: np.ndarray
    fd_half: np.ndarray
    rel_error: np.ndarray
    reliable: bool
    reason: str


def check_gradient(
    f: Callable[[jax.Array], jax.Array],
    theta: jax.Array,
    *,
    h: float = 1e-4,
    rtol: float = 1e-3,
    atol: float = 1e-12,
    mode: str = "auto",
    max_abs: float = 1e8,
) -> GradientCheck:
    """Compare the autodiff gradient of a scalar ``f`` at ``theta`` (a 1-D array) with central differences.

    Args:
        f: Scalar function of a parameter vector (jit it first: it is called 4 times per parameter).
        theta: Where to check, (n,).
        h: Finite-difference step, relative to max(|theta_i|, 1).
        rtol: Relative tolerance of both comparisons (autodiff vs differences; step h vs h / 2).
        atol: Floor of the comparisons' scale (an exactly zero gradient compares absolutely).
        mode: Autodiff mode (:func:`~sts_jax.tuning.descent.value_and_grad_fn`: "auto", "forward",
            "reverse").
        max_abs: A gradient entry larger than this is a blow-up, whatever the differences say.

    Returns:
        A :class:`GradientCheck`; ``reliable`` False with ``reason`` "gradient unreliable: ..." when the
        autodiff gradient is non-finite or blown up, the differences do not converge, or the two disagree.
    """
    theta = jnp.asarray(theta)
    value, ad = value_and_grad_fn(f, theta, mode)(theta)
    ad = np.asarray(ad, dtype=float).ravel()
    steps = h * np.maximum(np.abs(np.asarray(theta, dtype=float)), 1.0)

    def central(step: np.ndarray) -> np.ndarray:
        out = []
        for i in range(theta.size):
            e = jnp.zeros_like(theta).at[i].set(step[i])
            out.append((float(f(theta + e)) - float(f(theta - e))) / (2.0 * step[i]))
        return np.array(out)

    fd, fd_half = central(steps), central(steps / 2.0)
    scale = np.maximum(np.abs(fd_half), atol)
    rel = np.abs(ad - fd_half) / scale
    problems = []
    if not np.all(np.isfinite(ad)):
        problems.append("the autodiff gradient is not finite")
    elif np.any(np.abs(ad) > max_abs):
        problems.append(f"the autodiff gradient blew up (|g| = {np.max(np.abs(ad)):.3g} > {max_abs:g})")
    if not (np.all(np.isfinite(fd)) and np.all(np.isfinite(fd_half))):
        problems.append("the cost is not finite near theta")
    elif np.any(np.abs(fd - fd_half) > rtol * scale):
        problems.append("central differences do not converge as the step halves")
    if not problems and np.any(rel > rtol):
        problems.append(f"autodiff and central differences disagree (relative error {np.max(rel):.3g} > {rtol:g})")
    reason = "" if not problems else "gradient unreliable: " + "; ".join(problems)
    return GradientCheck(float(value), ad, fd, fd_half, rel, not problems, reason)
