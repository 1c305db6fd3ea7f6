"""What every simulator backend (:mod:`sts_jax.plant.mjx`, :mod:`sts_jax.plant.planar`) has in common.

:class:`PlantBackend` is the base of the backends' dataclasses: the joint map and joint ranges come from the
backend's plant, ``dt`` from its physics time step. It lives apart from :mod:`sts_jax.plant.simulator`,
which builds the backends (:func:`~sts_jax.plant.simulator.make`) and so cannot be imported by them.
"""

from __future__ import annotations

import numpy as np

from sts_jax.plant.model import JointMap, Plant


class PlantBackend:
    """The plant-derived part of the :class:`~sts_jax.plant.simulator.Simulator` interface.

    A subclass (a frozen dataclass) has the fields ``plant`` and ``timestep``.

    Attributes:
        plant: The plant.
        timestep: Physics time step, s.
    """

    plant: Plant
    timestep: float

    @property
    def dt(self) -> float:
        """Physics time step, s."""
        return self.timestep

    @property
    def joints(self) -> JointMap:
        """The plant's joint map (canonical order, :data:`~sts_jax.conventions.JOINTS`)."""
        return self.plant.joints

    @property
    def joint_range(self) -> np.ndarray:
        """The plant's joint ranges, rad, (n, 2) canonical order."""
        return self.plant.joint_range
