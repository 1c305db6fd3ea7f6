"""Every Hybrid parameter as one unconstrained vector: the search space of full-gain and robust tuning.

A point ``theta`` is a dict of arrays; each key present is tuned, each key absent stays at the base design:

* ``"log_kp"``, ``"log_ki"``, ``"log_kd"``: PID gains, ``K = K_base x exp(b tanh(z / b))``;
* ``"log_q11"``, ``"log_q22"``, ``"log_r"``: the LQR's Q and R diagonals, the same way; K and u_op then come
  from the differentiable CARE (:func:`sts_jax.controllers.riccati.lqr_gain`) on the base linearisation, so J's gradient
  flows through the Riccati solve;
* ``"logit_alpha"``: alpha = sigmoid(z) (in (0, 1)).

Each gain array holds one value per joint type (3: bilateral symmetry, both sides equal) or per joint (6).
Positivity comes from the exponential; ``b`` (``GainBase.log_bound``, traced) bounds every multiplier to
[e^-b, e^b] of its base value, so a search cannot run off to infinite gains (with ideal actuation the
closed loop only gets better as gains grow until the motor limits and the 1 kHz sampling stop it; the bound
is what stops the search, and a result on it says so). ``theta = zeros`` is the base design with alpha at
``logit_alpha``'s zero, 0.5; :func:`initial_theta` starts at the base alpha instead.

:func:`to_params` is a module-level function of ``(theta, base)``, so the compiled gradient of
:func:`sts_jax.tuning.descent.gradient_descent` is shared by every run with the same keys and shapes.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax.controllers.linearize import Linearization, lqr_weights
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, PIDParams
from sts_jax.controllers.riccati import lqr_gain
from sts_jax.conventions import JOINT_TYPES, SIDES

GROUPS: dict[str, tuple[str, ...]] = {
    "pid": ("log_kp", "log_ki", "log_kd"),
    "lqr": ("log_q11", "log_q22", "log_r"),
    "alpha": ("logit_alpha",),
}
"""Tunable groups and the theta keys each one adds."""


class GainBase(NamedTuple):
    """The base design every multiplier applies to (a traced pytree).

    Attributes:
        pid: Base PID gains (6,) each.
        q11, q22, r: Base LQR weights per joint (6,) each.
        alpha: Base blend weight (used when alpha is not tuned).
        lin: The linearisation the LQR is designed on (A, B, q_op, u_op).
        log_bound: Bound b on every |log multiplier| (scalar).
    """

    pid: PIDParams
    q11: Array
    q22: Array
    r: Array
    alpha: Array
    lin: Linearization
    log_bound: Array


def make_base(
    pid: PIDParams, weights: Sequence[Array], alpha: float, lin: Linearization, log_bound: float = 3.0
) -> GainBase:
    """A :class:`GainBase` from PID gains, (Q11, Q22, R), alpha and a linearisation."""
    if not log_bound > 0:
        raise ValueError(f"log_bound must be > 0, got {log_bound}")
    dtype = lin.A.dtype
    q11, q22, r = (jnp.asarray(w, dtype) for w in weights)
    return GainBase(
        PIDParams(*(jnp.asarray(x, dtype) for x in pid)),
        q11,
        q22,
        r,
        jnp.asarray(alpha, dtype),
        lin,
        jnp.asarray(log_bound, dtype),
    )


def initial_theta(groups: Sequence[str], base: GainBase, tie_sides: bool = True) -> dict[str, Array]:
    """The base design as a point of the space: zero log multipliers, ``logit_alpha`` at the base alpha."""
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise ValueError(f"unknown gain group {unknown[0]!r}; groups are {', '.join(GROUPS)}")
    n = len(JOINT_TYPES) if tie_sides else len(JOINT_TYPES) * len(SIDES)
    dtype = base.lin.A.dtype
    theta: dict[str, Array] = {}
    for g in groups:
        for key in GROUPS[g]:
            if key == "logit_alpha":
                a = jnp.clip(base.alpha, 1e-6, 1 - 1e-6)
                theta[key] = jnp.log(a) - jnp.log1p(-a)
            else:
                theta[key] = jnp.zeros(n, dtype)
    return theta


def n_params(theta: dict[str, Array]) -> int:
    """Number of scalar parameters of a point (one start)."""
    return int(sum(np.prod(np.shape(v)) for v in theta.values()))


def _per_joint(z: Array) -> Array:
    """Per-joint-type values (3,) tiled to both sides (6,); per-joint values (6,) as they are."""
    return jnp.tile(z, len(SIDES)) if z.shape[-1] == len(JOINT_TYPES) else z


def multiplier(z: Array, log_bound: Array) -> Array:
    """exp(b tanh(z / b)): positive, equal to exp(z) near 0, within [e^-b, e^b]."""
    return jnp.exp(log_bound * jnp.tanh(z / log_bound))


def to_params(theta: dict[str, Array], base: GainBase) -> HybridParams:
    """Hybrid parameters of a point (traceable, differentiable; see the module docstring)."""

    def scaled(key: str, x: Array) -> Array:
        return x * multiplier(_per_joint(theta[key]), base.log_bound) if key in theta else x

    pid = PIDParams(scaled("log_kp", base.pid.kp), scaled("log_ki", base.pid.ki), scaled("log_kd", base.pid.kd))
    q11, q22, r = scaled("log_q11", base.q11), scaled("log_q22", base.q22), scaled("log_r", base.r)
    Q, R = lqr_weights(q11, q22, r)
    K, _ = lqr_gain(base.lin.A, base.lin.B, Q, R)
    alpha = jax.nn.sigmoid(theta["logit_alpha"]) if "logit_alpha" in theta else base.alpha
    return HybridParams(alpha, pid, LQRParams(K, base.lin.u_op))


def describe(theta: dict[str, Array], base: GainBase) -> dict[str, list[float] | float]:
    """The tuned values in physical units (per joint, canonical order) and the multipliers on the base,
    for reports: kp N m/rad, ki N m/(rad s), kd N m s/rad, q11, q22, r (LQR weights), alpha."""
    p = to_params(theta, base)
    out: dict[str, list[float] | float] = {"alpha": float(p.alpha)}
    for name, x in zip(("kp", "ki", "kd"), p.pid):
        out[name] = np.asarray(x).tolist()
    for key, b in (("log_q11", base.q11), ("log_q22", base.q22), ("log_r", base.r)):
        x = b * multiplier(_per_joint(theta[key]), base.log_bound) if key in theta else b
        out[key[4:]] = np.asarray(x).tolist()
    for key, z in theta.items():
        if key != "logit_alpha":
            out[f"{key[4:]}_multiplier"] = np.asarray(multiplier(jnp.asarray(z), base.log_bound)).tolist()
    return out
