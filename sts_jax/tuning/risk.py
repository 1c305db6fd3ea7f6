"""Risk measures of a population's costs: the mean, the conditional value at risk and the worst case.

``J`` is one cost per member (shape (N,)). A member who fell has J = +inf in reports; every measure then
says +inf whenever such a member counts (the mean always, CVaR when it lies in the tail, the worst case
always). The robust tuner (:mod:`sts_jax.tuning.robust_descent`) never feeds them an inf: it scores a fall with a
finite penalty, so the measures stay differentiable there.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax.typing import ArrayLike

RISKS: tuple[str, ...] = ("mean", "cvar", "worst")
"""Risk measures :func:`risk` knows."""


def check_level(level: ArrayLike) -> float:
    """``level`` as a float if it lies in [0, 1), else ``ValueError`` naming it."""
    b = float(np.asarray(level))
    if not 0.0 <= b < 1.0:
        raise ValueError(f"CVaR level must lie in [0, 1) (0: the mean; towards 1: the worst case), got {level}")
    return b


def cvar(J: ArrayLike, level: float | Array) -> Array:
    """CVaR_beta of the empirical distribution of ``J`` (N,): the mean of its worst (1 - beta) fraction.

    With k = (1 - beta) N members in the tail, the k worst count fully and, when k is not whole, the next
    worst with the fraction k - floor(k). This equals the Rockafellar-Uryasev form
    min_t t + E[max(J - t, 0)] / (1 - beta) on the empirical distribution (a test checks it); computed by a
    sort, it is differentiable almost everywhere (the gradient flows to the members in the tail). beta = 0 is
    the mean; beta -> 1 the worst case. ``level`` may be traced (then it is not checked).
    """
    b = level if isinstance(level, jax.core.Tracer) else check_level(level)
    J = jnp.asarray(J)
    n = J.shape[-1]
    k = (1.0 - b) * n
    worst_first = jnp.sort(J, axis=-1)[..., ::-1]
    w = jnp.clip(k - jnp.arange(n, dtype=J.dtype), 0.0, 1.0)
    # 0 x inf is NaN: members outside the tail are masked, not multiplied by zero.
    return jnp.sum(jnp.where(w > 0, w * worst_first, 0.0), axis=-1) / k


def risk(J: ArrayLike, kind: str, level: float = 0.8) -> Array:
    """The ``kind`` risk of ``J`` (N,): ``"mean"``, ``"cvar"`` (at ``level``, see :func:`cvar`) or
    ``"worst"`` (the maximum)."""
    J = jnp.asarray(J)
    if kind == "mean":
        return jnp.mean(J, axis=-1)
    if kind == "cvar":
        return cvar(J, level)
    if kind == "worst":
        return jnp.max(J, axis=-1)
    raise ValueError(f"unknown risk {kind!r}; risks are {', '.join(RISKS)}")


def one_hot(kind: str) -> np.ndarray:
    """Weights of (mean, CVaR, worst) that make :func:`mixture` the ``kind`` risk."""
    if kind not in RISKS:
        raise ValueError(f"unknown risk {kind!r}; risks are {', '.join(RISKS)}")
    return np.array([float(kind == r) for r in RISKS])


def mixture(J: ArrayLike, weights: ArrayLike, level: float | Array) -> Array:
    """weights . (mean, CVaR_level, worst) of ``J`` (N,): every risk of :data:`RISKS` in one traced function
    (so one compile serves them all; :func:`one_hot` picks one). ``J`` must be finite (0 x inf is NaN)."""
    J = jnp.asarray(J)
    w = jnp.asarray(weights, J.dtype)
    return w[0] * jnp.mean(J, axis=-1) + w[1] * cvar(J, level) + w[2] * jnp.max(J, axis=-1)


def quantiles(J: ArrayLike, qs: tuple[float, ...] = (0.05, 0.25, 0.5, 0.75, 0.95)) -> np.ndarray:
    """Empirical quantiles of ``J`` (N,) that are members' own values (the inverted CDF: no interpolation,
    so a quantile that reaches a fallen member is +inf, never NaN)."""
    return np.quantile(np.asarray(J, dtype=float), qs, method="inverted_cdf")
