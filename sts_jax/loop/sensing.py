"""The sensing stage of the closed loop: what the controller measures of the plant's true joint state.

A :class:`Sensing` is a pair of pure functions, like a controller::

    state = sensing.init(params, q0, qd0)
    q_meas, qd_meas, state = sensing.measure(params, state, q, qd, key, dt)

:func:`ideal` passes the true state through (no parameters, no state, no random draws). :func:`encoder`
models a joint encoder: Gaussian angle noise, quantisation to the encoder's counts per revolution, and the
velocity estimated from the measured angle by a first-order-filtered finite difference instead of the true
velocity. Every parameter is a traced array (vmap over noise levels or resolutions in one compile), and
each option has an ideal value at which it is exactly the identity:

* ``noise_std_rad = 0``: no noise;
* ``counts_per_rev = 0``: no quantisation;
* ``estimate_velocity = 0``: the true velocity; with 1, ``velocity_cutoff_hz = inf`` is the raw difference.

Units: rad, rad/s, Hz, s; arrays of shape (6,) in canonical joint order.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array


class SensorParams(NamedTuple):
    """Encoder model parameters (traced).

    Attributes:
        noise_std_rad: Standard deviation of white Gaussian angle noise per sample, rad, (6,).
        counts_per_rev: Encoder resolution in counts per joint revolution (after any gearing), (6,);
            0 means a continuous (unquantised) reading. Quantisation error is within half a count.
        estimate_velocity: 1.0 to estimate q' from the measured angle, 0.0 to pass the true q' (scalar).
        velocity_cutoff_hz: Cut-off of the first-order low-pass applied to the finite difference, Hz, (6,);
            ``inf`` for the raw backward difference (q_k - q_{k-1}) / dt.
    """

    noise_std_rad: Array
    counts_per_rev: Array
    estimate_velocity: Array
    velocity_cutoff_hz: Array


class SensorState(NamedTuple):
    """Memory of the velocity estimator: the previous measured angle (rad) and filtered velocity (rad/s)."""

    q_prev: Array
    qd_filt: Array


class Sensing(NamedTuple):
    """A sensing model: ``init(params, q0, qd0) -> state`` and
    ``measure(params, state, q, qd, key, dt) -> (q_meas, qd_meas, state)``.

    Attributes:
        init: Initial state from the true initial joint state.
        measure: Measurement at one control sample; ``key`` is a fresh PRNG key for this sample.
        stochastic: Whether ``measure`` uses its key (the loop skips key splitting otherwise).
    """

    init: Callable[..., Any]
    measure: Callable[..., tuple[Array, Array, Any]]
    stochastic: bool = False


def ideal() -> Sensing:
    """The true joint state, exactly."""

    def init(params: Any, q0: Array, qd0: Array) -> tuple[()]:
        return ()

    def measure(params: Any, state: tuple[()], q: Array, qd: Array, key: Array, dt: Array):
        return q, qd, state

    return Sensing(init, measure, stochastic=False)


def ideal_params(n: int = 6) -> SensorParams:
    """Encoder parameters at which :func:`encoder` is exactly :func:`ideal`."""
    return SensorParams(
        noise_std_rad=jnp.zeros(n),
        counts_per_rev=jnp.zeros(n),
        estimate_velocity=jnp.asarray(0.0),
        velocity_cutoff_hz=jnp.full(n, jnp.inf),
    )


@jax.custom_jvp
def _round_straight_through(x: Array) -> Array:
    """``jnp.round(x)`` exactly; its derivative is taken as 1 (a straight-through estimator).

    The true derivative of rounding is 0 almost everywhere, which would cut the feedback path out of every
    gradient through a quantised loop (dJ/dgain would treat the measured angle as a constant and disagree with
    J's finite-difference slope several-fold); treating the +-half-count rounding error as an additive
    disturbance keeps the feedback in the gradient. Values are unchanged.
    """
    return jnp.round(x)


@_round_straight_through.defjvp
def _round_jvp(primals: tuple[Array], tangents: tuple[Array]) -> tuple[Array, Array]:
    return _round_straight_through(primals[0]), tangents[0]


def quantize(q: Array, counts_per_rev: Array) -> Array:
    """Round an angle (rad) to the nearest encoder count; unchanged where ``counts_per_rev`` is 0. Derivatives
    pass through the rounding as the identity (see :func:`_round_straight_through`)."""
    on = counts_per_rev > 0
    resolution = 2.0 * jnp.pi / jnp.where(on, counts_per_rev, 1.0)
    return jnp.where(on, _round_straight_through(q / resolution) * resolution, q)


def encoder() -> Sensing:
    """Noisy, quantised angle; velocity from the measured angle (see :class:`SensorParams`).

    Per control sample k: ``q_m = quantize(q + noise_std n_k)``, ``v_k = (q_m,k - q_m,k-1) / dt``,
    ``qd_f,k = qd_f,k-1 + a (v_k - qd_f,k-1)`` with ``a = 1 - exp(-2 pi f_c dt)`` (the exact discretisation of
    a first-order low-pass with cut-off f_c), and the controller sees ``qd_f`` if ``estimate_velocity``.
    The estimator starts from the true initial angle and velocity (the loop was running before t = 0).
    """

    def init(params: SensorParams, q0: Array, qd0: Array) -> SensorState:
        return SensorState(q_prev=q0, qd_filt=qd0)

    def measure(params: SensorParams, state: SensorState, q: Array, qd: Array, key: Array, dt: Array):
        noise = params.noise_std_rad * jax.random.normal(key, q.shape, q.dtype)
        # Gated rather than added as 0 * n: XLA may fuse the sum into neighbouring arithmetic, which would
        # change the last bit of a noise-free reading.
        q_m = quantize(jnp.where(params.noise_std_rad > 0, q + noise, q), params.counts_per_rev)
        v_raw = (q_m - state.q_prev) / dt
        raw = jnp.isinf(params.velocity_cutoff_hz)
        a = 1.0 - jnp.exp(-2.0 * jnp.pi * jnp.where(raw, 1.0, params.velocity_cutoff_hz) * dt)
        qd_f = jnp.where(raw, v_raw, state.qd_filt + a * (v_raw - state.qd_filt))
        qd_m = jnp.where(params.estimate_velocity > 0, qd_f, qd)
        return q_m, qd_m, SensorState(q_m, qd_f)

    return Sensing(init, measure, stochastic=True)


IDEAL = ideal()
"""The ideal sensing model (one instance, so loops built with it share a compile)."""

ENCODER = encoder()
"""The encoder model (one instance, so loops built with it share a compile)."""
