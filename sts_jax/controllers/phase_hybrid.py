"""Phase-scheduled alpha: one blend weight per sit-to-stand phase, smoothly switched.

The paper tunes one alpha for the whole motion and names an adaptive alpha as future work. Here alpha follows
the three phases of the reference (flexion-momentum 0-33 %, momentum-transfer 33-66 %, extension 66-100 % of
the motion; :data:`sts_jax.conventions.PHASE_FRACTIONS`), the hold after the motion keeping the last one:

    alpha(t) = a1 + (a2 - a1) s((t - t1) / w) + (a3 - a2) s((t - t2) / w),   s = logistic sigmoid,

with t1, t2 the phase boundaries (s) and w the blend time (s): smooth in t and in (a1, a2, a3), so J is
differentiable in the three alphas and the torque has no step at a boundary. With a1 = a2 = a3 = a, alpha(t)
is exactly a (the two steps are multiplied by 0), so the law is bit for bit :func:`sts_jax.controllers.pid_lqr.hybrid`
at alpha = a.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.typing import ArrayLike

from sts_jax.controllers.base import Controller, Observation, PIDState
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams, PIDParams, blend


class PhaseHybridParams(NamedTuple):
    """Hybrid with one alpha per phase.

    Attributes:
        alphas: Blend weight of each phase, (3,), each in [0, 1].
        switch_s: Phase boundaries t1, t2, s, (2,).
        blend_s: Blend time w of the smooth switch, s (scalar, > 0).
        pid: Gains of the PID part.
        lqr: Gains of the LQR part.
    """

    alphas: Array
    switch_s: Array
    blend_s: Array
    pid: PIDParams
    lqr: LQRParams


def alpha_at(params: PhaseHybridParams, t: ArrayLike) -> Array:
    """alpha(t) of the schedule (see the module docstring); ``t`` in s, any shape."""
    a, (t1, t2), w = params.alphas, params.switch_s, params.blend_s
    t = jnp.asarray(t)
    return a[0] + (a[1] - a[0]) * jax.nn.sigmoid((t - t1) / w) + (a[2] - a[1]) * jax.nn.sigmoid((t - t2) / w)


def from_hybrid(
    base: HybridParams, alphas: ArrayLike, phase_times: ArrayLike | tuple[float, float], blend_s: float
) -> PhaseHybridParams:
    """Phase-scheduled parameters with the gains of ``base``; ``phase_times`` (s) the two boundaries."""
    dtype = base.lqr.K.dtype
    if not blend_s > 0:
        raise ValueError(f"blend time must be > 0 s, got {blend_s}")
    return PhaseHybridParams(
        jnp.asarray(alphas, dtype) * jnp.ones(3, dtype),
        jnp.asarray(phase_times, dtype),
        jnp.asarray(blend_s, dtype),
        base.pid,
        base.lqr,
    )


@functools.cache
def phase_hybrid() -> Controller[PhaseHybridParams, PIDState]:
    """tau = alpha(t) tau_LQR + (1 - alpha(t)) tau_PID, saturated, PID anti-windup as in the Hybrid."""

    def init(params: PhaseHybridParams) -> PIDState:
        return PIDState(jnp.zeros_like(params.pid.ki))

    def torque(params: PhaseHybridParams, state: PIDState, obs: Observation) -> tuple[Array, PIDState]:
        return blend(alpha_at(params, obs.t), params.lqr, params.pid, state, obs)

    return Controller(init, torque)


def with_logits(theta: Array, base: PhaseHybridParams) -> PhaseHybridParams:
    """``base`` with alphas = sigmoid(theta) (theta (3,)): the parameterisation gradient descent runs on."""
    return base._replace(alphas=jax.nn.sigmoid(theta))
