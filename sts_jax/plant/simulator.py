"""The simulator interface: one way for the closed loop, the linearisation and tuning to reach the physics.

A :class:`Simulator` wraps one plant (:class:`~sts_jax.plant.model.Plant`) behind pure, traceable functions in the
package's canonical joint coordinates (rad, rad/s, N m; :data:`~sts_jax.conventions.JOINTS` order, flexion
positive). Plant parameters enter once per rollout through :meth:`Simulator.prepare`, which returns the
backend's own traced model (an ``mjx.Model`` for MJX); every other call takes that model, so ``jax.vmap``
over wearers or ``jax.grad`` with respect to a body mass passes straight through.

Backends: ``"mjx"`` (:mod:`sts_jax.plant.mjx`, the reference and the default). A second backend sits beside it
by implementing this protocol; controllers, metrics and tuning never see which one runs. Both shipped backends
take ``dt``, ``joints`` and ``joint_range`` from :class:`~sts_jax.plant.backend.PlantBackend`.
"""

from __future__ import annotations

import functools
from typing import Any, Protocol

import numpy as np
from jax import Array

from sts_jax.conventions import BACKENDS  # noqa: E402,F401  (re-exported: the backends make() knows)
from sts_jax.plant.model import JointMap, Plant, PlantParams

"""Simulator backends :func:`make` knows."""


class Simulator(Protocol):
    """What the closed loop needs from a physics backend.

    Attributes:
        plant: The loaded plant.
        dt: Physics time step, s.
    """

    @property
    def plant(self) -> Plant: ...

    @property
    def dt(self) -> float: ...

    @property
    def joints(self) -> JointMap: ...

    @property
    def joint_range(self) -> np.ndarray: ...

    def prepare(self, params: PlantParams) -> Any:
        """The backend's model with ``params`` written in (traceable)."""
        ...

    def init(self, model: Any, q: Array, qd: Array) -> Any:
        """Physics state at joint angles ``q`` (rad) and velocities ``qd`` (rad/s)."""
        ...

    def joint_state(self, state: Any) -> tuple[Array, Array]:
        """``(q, qd)`` of a physics state, canonical order, rad and rad/s."""
        ...

    def step(self, model: Any, state: Any, tau: Array) -> Any:
        """Advance one physics step ``dt`` with joint torques ``tau`` (N m) held over it."""
        ...

    def forward_dynamics(self, model: Any, q: Array, qd: Array, tau: Array) -> Array:
        """Joint accelerations q'' (rad/s^2) at state (q, qd) under torques tau."""
        ...

    def holding_torque(self, model: Any, q: Array) -> Array:
        """Motor torques (N m) that hold pose ``q`` at rest (inverse dynamics with q' = q'' = 0)."""
        ...

    def mass_matrix(self, model: Any, q: Array) -> Array:
        """Joint-space inertia matrix M(q), kg m^2, (n, n) canonical order."""
        ...


@functools.lru_cache(maxsize=32)
def make(plant: Plant, backend: str = "mjx", timestep: float | None = None) -> Simulator:
    """The simulator of ``plant`` on a backend (``"mjx"`` or ``"planar"``), stepping ``timestep`` s (default: the
    MJCF's). ``"planar"`` (:mod:`sts_jax.plant.planar`) raises ``ValueError`` for a model it cannot represent; a
    contact plant (``plant.floating_base``) gets :class:`~sts_jax.plant.contact.ContactSimulator` on ``"mjx"``.

    Cached: the same plant, backend and step give the same simulator, so jitted functions that take it as a
    static argument compile once per process."""
    if timestep is not None and not timestep > 0:
        raise ValueError(f"timestep must be > 0 s, got {timestep}")
    if plant.floating_base:  # a contact plant (seat and floor contacts on a floating base): MJX only
        if backend != "mjx":
            raise ValueError(
                f"the {backend!r} backend cannot simulate the contact plant {plant.name!r} (a floating base with "
                "seat and floor contacts); use backend 'mjx'"
            )
        from sts_jax.plant.contact import ContactSimulator

        return ContactSimulator.from_plant(plant, timestep)
    if backend == "mjx":
        from sts_jax.plant.mjx import MjxSimulator

        return MjxSimulator.from_plant(plant, timestep)
    if backend == "planar":
        from sts_jax.plant.planar import PlanarSimulator

        return PlanarSimulator.from_plant(plant, timestep)
    raise ValueError(f"unknown simulator backend {backend!r}; backends are {', '.join(BACKENDS)}")
