"""The MuJoCo MJX backend of :class:`~sts_jax.plant.simulator.Simulator`: the reference physics of the package.

MJX simulates the plant's fused model (welded bodies merged, the same dynamics as the detailed MJCF, about
four times faster). :func:`apply_params` writes traced plant parameters into the ``mjx.Model`` inside jit.
Time stepping is MuJoCo's Euler integrator (implicit in joint damping) at the MJCF's ``timestep``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io

import jax
import jax.numpy as jnp
from jax import Array

with contextlib.redirect_stdout(io.StringIO()):
    # mujoco-mjx prints "Failed to import warp" to stdout when its optional GPU backend is absent: not ours
    # to show (the MJX backend used here does not need it).
    from mujoco import mjx

from sts_jax.plant.backend import PlantBackend
from sts_jax.plant.model import Plant, PlantParams, body_properties


def _put_model(plant: Plant) -> mjx.Model:
    """The plant's fused model as an ``mjx.Model`` on this process's default device.

    ``mjx.put_model`` alone puts it on ``jax.devices()[0]``, which in a multi-process run (``jax.distributed``)
    is process 0's: every other process would then hold, and close its jitted rollouts over, an array it cannot
    address ("Closing over jax.Array that spans non-addressable devices"). One process: the same device.
    """
    return mjx.put_model(plant.sim_model, device=jax.local_devices()[0])


def apply_params(plant: Plant, params: PlantParams, nominal: mjx.Model | None = None) -> mjx.Model:
    """The plant's ``mjx.Model`` with ``params`` written in (traceable; use inside jit/vmap/grad).

    Body masses, CoMs and inertias come from :func:`~sts_jax.plant.model.body_properties`; damping and torque
    limits and armature per joint from ``params``. Only the diagonal of the inertia is kept (``body_iquat`` = identity):
    with every hinge along y, products of inertia produce no torque about any joint axis.
    """
    mx = _put_model(plant) if nominal is None else nominal
    j, mv = plant.joints, plant.parts.moving
    b = body_properties(plant, params)
    updates = {
        "dof_damping": mx.dof_damping.at[j.qvel].set(params.joint_damping),
        "dof_armature": mx.dof_armature.at[j.qvel].set(params.armature),
        "actuator_ctrlrange": mx.actuator_ctrlrange.at[j.actuator].set(
            jnp.stack([-params.torque_limit, params.torque_limit], axis=-1)
        ),
        "body_mass": mx.body_mass.at[mv].set(b.mass[mv]),
        "body_ipos": mx.body_ipos.at[mv].set(b.com[mv]),
        "body_iquat": mx.body_iquat.at[mv].set(jnp.array([1.0, 0.0, 0.0, 0.0])),
        "body_inertia": mx.body_inertia.at[mv].set(b.inertia[mv]),
    }
    if plant.has_wearer:
        oj = plant.parts.on_joint  # a gather and a set, not .multiply: JAX differentiates a set, not a mul-scatter
        updates["body_pos"] = mx.body_pos.at[oj].set(mx.body_pos[oj] * b.pos_scale[oj, None])
    return mx.replace(**updates)


@dataclasses.dataclass(frozen=True, eq=False)
class MjxSimulator(PlantBackend):
    """MJX simulator of one plant (a static argument of jitted functions; hashed by identity).

    Attributes:
        plant: The plant.
        nominal: ``mjx.Model`` of the plant's fused model with the MJCF's parameters (and time step, unless
            replaced).
        timestep: Physics time step, s: ``nominal``'s (set from it, not an argument).
    """

    plant: Plant
    nominal: mjx.Model
    name: str = "mjx"
    timestep: float = dataclasses.field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "timestep", float(self.nominal.opt.timestep))

    @classmethod
    def from_plant(cls, plant: Plant, timestep: float | None = None) -> MjxSimulator:
        """The simulator of ``plant``; ``timestep`` (s) replaces the MJCF's time step."""
        mx = _put_model(plant)
        if timestep is not None and timestep != plant.dt:
            mx = mx.replace(opt=mx.opt.replace(timestep=jnp.asarray(timestep, dtype=mx.opt.timestep.dtype)))
        return cls(plant, mx)

    def prepare(self, params: PlantParams) -> mjx.Model:
        return apply_params(self.plant, params, self.nominal)

    def _data(self, model: mjx.Model, q: Array, qd: Array, tau: Array | None = None) -> mjx.Data:
        j = self.joints
        d = mjx.make_data(model)
        d = d.replace(qpos=d.qpos.at[j.qpos].set(q * j.sign), qvel=d.qvel.at[j.qvel].set(qd * j.sign))
        return d if tau is None else d.replace(ctrl=d.ctrl.at[j.actuator].set(tau * j.sign))

    def init(self, model: mjx.Model, q: Array, qd: Array) -> mjx.Data:
        return self._data(model, q, qd)

    def joint_state(self, state: mjx.Data) -> tuple[Array, Array]:
        j = self.joints
        return state.qpos[j.qpos] * j.sign, state.qvel[j.qvel] * j.sign

    def step(self, model: mjx.Model, state: mjx.Data, tau: Array) -> mjx.Data:
        j = self.joints
        return mjx.step(model, state.replace(ctrl=state.ctrl.at[j.actuator].set(tau * j.sign)))

    def forward_dynamics(self, model: mjx.Model, q: Array, qd: Array, tau: Array) -> Array:
        j = self.joints
        d = mjx.forward(model, self._data(model, q, qd, tau))
        return d.qacc[j.qvel] * j.sign

    def holding_torque(self, model: mjx.Model, q: Array) -> Array:
        j = self.joints
        zero = jnp.zeros(j.n)
        d = mjx.forward(model, self._data(model, q, zero, zero))
        d = mjx.inverse(model, d.replace(qacc=jnp.zeros_like(d.qacc)))
        gear = model.actuator_gear[j.actuator, 0]
        return d.qfrc_inverse[j.qvel] * j.sign / gear

    def mass_matrix(self, model: mjx.Model, q: Array) -> Array:
        j = self.joints
        d = mjx.forward(model, self._data(model, q, jnp.zeros(j.n)))
        M = mjx.full_m(model, d)[jnp.ix_(j.qvel, j.qvel)]
        return M * j.sign[:, None] * j.sign[None, :]
