"""The contact plant's MJX backend: the wearer on a floating base, seated on a rigid seat, standing on a floor.

``mjcf/human_exo_contact.xml`` (written by :func:`sts_jax.plant.mjcf_build.human_exo_contact_xml`) is the
welded plant's wearer and exoskeleton with the feet free: a sagittal floating base (``base_x``, ``base_z``,
``base_pitch``) at one pelvis, heel and toe spheres on a floor plane, pelvis and thigh spheres on a seat box.
:class:`ContactSimulator` is the :class:`~sts_jax.plant.mjx.MjxSimulator` of that model with four changes:

* :meth:`ContactSimulator.init` places the base so that the feet rest flat on the floor at the joint pose q
  (the mean of both sides' foot pitch zeroed, the lowest heel or toe sphere on the floor, the ankles' mean at
  x = 0), with a base velocity that keeps the feet still, then lowers the base by the contacts' static
  penetration (a secant search on the base height until the contacts' normal forces carry the weight:
  well under a millimetre), so a rollout starts at rest instead of sinking into the contacts for its first
  20 ms. At the seated pose the pelvis and thighs then rest on the seat (seat + feet carry 1.0005 x the
  weight at t = 0). A pose that is no equilibrium starts with less (standing with no torque: 0.97 x, the body
  already accelerating down).
* :meth:`ContactSimulator.step` runs the MJCF's Newton iterations of the constraint solver (``iterations``,
  with ``tolerance="0"``: no early stop), unrolled: MJX is given one and reruns it warm-started, so native
  ``mj_step`` of the shipped file and this backend are the same plant (:data:`sts_jax.plant.mjcf_build.CONTACT_OPTION`).
* :meth:`ContactSimulator.prepare` also moves the seat with the wearer: its top stays
  :data:`~sts_jax.plant.mjcf_build.SEAT_BELOW_HIP` below the hip joint centre at the seated pose
  (:data:`~sts_jax.plant.anthropometry.SEATED_POSE_DEG`), so a taller or shorter wearer sits on it too (a
  seat set to the wearer's height). Nominal parameters leave it where the MJCF puts it.
* :meth:`ContactSimulator.observe` reads the contact forces, the centre of pressure, the CoM and the base
  pitch off a physics state (:class:`ContactObservation`); the closed loop records it per control sample
  (:func:`sts_jax.loop.rollout.rollout_observed`), :mod:`sts_jax.loop.contact_outcomes` turns the records into
  seat-off and a fall.

The shipped controllers are designed on the welded plant (linearisation, holding torques): this backend refuses
``forward_dynamics``, ``holding_torque`` and ``mass_matrix`` (a floating base has no single joint-space
model). A design on the contact plant itself linearises its discrete step, floating base and active contacts
included, with :meth:`ContactSimulator.linearize` (``jax.jacfwd``, checked against central differences).
``observe`` reads MJX's JAX implementation's contact list (``Data._impl.contact``), fixed in size: one contact
per ``<pair>`` here.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax import Array

from sts_jax.conventions import SIDES
from sts_jax.plant import anthropometry as anth
from sts_jax.plant.mjx import MjxSimulator, apply_params, mjx
from sts_jax.plant.model import Plant, PlantParams, base_qpos, default_params

SETTLE_ITERATIONS = 5
"""Forward passes of the secant search on the base height in :meth:`ContactSimulator.init`."""
SETTLE_PROBE_M = 5e-4
"""The secant search's second depth, m (the first is 0: the feet just touching)."""
MAX_SETTLE_M = 0.005
"""Largest static penetration :meth:`ContactSimulator.init` lowers the base by, m."""
LINEARIZE_WARMSTART_OFFSET = 1.0
"""Offset added to every component of the warm start before :meth:`ContactSimulator.linearize` differentiates
a step, rad/s^2 or m/s^2 (see there: a warm start that is already the solution has no derivative)."""

_NONE, _SEAT, _FLOOR = 0, 1, 2  # role of a world geom in a contact pair
_FOOT_R, _FOOT_L, _OTHER = 0, 1, 2  # group of a body geom in a floor contact


class ContactObservation(NamedTuple):
    """What :meth:`ContactSimulator.observe` reads off a physics state (world frame: x forward, z up).

    Every value is of the forward pass that produced the state's forces: for a state returned by
    ``step``, the state it stepped from (so a rollout's record k pairs it with the joint state x_k).

    Attributes:
        seat_normal_N: Vertical force of the seat on the wearer (pelvis and thigh spheres), N.
        foot_normal_N: Vertical ground reaction force on each foot (heel + toe), N, (2,) in
            :data:`~sts_jax.conventions.SIDES` order (right, left).
        foot_tangential_N: Forward (x) ground reaction force on each foot, N, (2,).
        foot_cop_x_m: Each foot's centre of pressure, forward coordinate, m, (2,); NaN where the foot carries
            no load.
        cop_x_m: Centre of pressure of both feet together, m; NaN where neither carries load.
        other_floor_N: Vertical force of the floor on any other body (pelvis, knees, shoulders, head), N: not
            zero only in a fall.
        com_m: Whole-plant centre of mass ``(x, z)``, m, (2,).
        support_m: Heel-toe support ``(heel, toe)``: the rearmost heel and the foremost toe sphere centre's
            forward coordinate, m, (2,).
        base_pitch_rad: Pitch of the pelvis (the floating base) about +y, rad, positive leaning forward
            (hip - knee + ankle with the feet flat).
    """

    seat_normal_N: Array
    foot_normal_N: Array
    foot_tangential_N: Array
    foot_cop_x_m: Array
    cop_x_m: Array
    other_floor_N: Array
    com_m: Array
    support_m: Array
    base_pitch_rad: Array


class ContactLayout(NamedTuple):
    """Static indices of the contact plant's fused model that :class:`ContactSimulator` needs.

    Attributes:
        base: qpos (= qvel) indices of ``base_x``, ``base_z``, ``base_pitch``, (3,).
        role: Per geom, its role as the world side of a pair: 0 none, 1 the seat, 2 the floor, (ngeom,).
        group: Per geom, its group as the body side of a floor pair: 0 right foot, 1 left foot, 2 other.
        feet: Geom ids of the heel and toe spheres, (2 sides, 2): rows in SIDES order, columns (heel, toe).
        foot_bodies: Body ids of the feet (their origin is the ankle axis), (2,).
        pelvis: Body id of the pelvis (the floating base).
        hips: Joint ids of the hips, (2,).
        seat: Geom id of the seat box.
    """

    base: np.ndarray
    role: np.ndarray
    group: np.ndarray
    feet: np.ndarray
    foot_bodies: np.ndarray
    pelvis: int
    hips: np.ndarray
    seat: int


def layout(m: mujoco.MjModel) -> ContactLayout:
    """The :class:`ContactLayout` of a contact plant's (fused) model, by its geom, body and joint names."""
    base = base_qpos(m)
    if base is None:
        raise ValueError("not a contact plant: the model has no floating base (base_x, base_z, base_pitch)")

    def geom(name: str) -> int:
        return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name))

    role = np.zeros(m.ngeom, dtype=int)
    role[geom("seat")], role[geom("floor")] = _SEAT, _FLOOR
    feet = np.array([[geom(f"heel_{s}"), geom(f"toe_{s}")] for s in SIDES])
    group = np.full(m.ngeom, _OTHER, dtype=int)
    group[feet[0]], group[feet[1]] = _FOOT_R, _FOOT_L
    body = {s: int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"foot_{s}")) for s in SIDES}
    hips = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"hip_{s}") for s in SIDES])
    pelvis = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pelvis"))
    return ContactLayout(base, role, group, feet, np.array([body[s] for s in SIDES]), pelvis, hips, geom("seat"))


def forward(model: mjx.Model, d: mjx.Data, iterations: int) -> mjx.Data:
    """``mjx.forward`` with ``iterations`` Newton iterations, unrolled: MJX's own one (``model.opt.iterations``
    is 1), then its solver rerun from each iterate (see :meth:`ContactSimulator.step`)."""
    d = mjx.forward(model, d)
    for _ in range(iterations - 1):
        d = mjx.solve(model, d.replace(qacc_warmstart=d.qacc))
    return d


def _safe_ratio(num: Array, den: Array) -> Array:
    """num / den where den > 0, else NaN; the gradient stays finite (no 0/0 in either branch)."""
    ok = den > 1e-9
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), jnp.nan)


@dataclasses.dataclass(frozen=True, eq=False)
class ContactSimulator(MjxSimulator):
    """MJX simulator of a contact plant (a static argument of jitted functions; hashed by identity).

    Attributes:
        plant: The contact plant (``plant.floating_base``).
        nominal: Its ``mjx.Model`` with the MJCF's parameters.
        contacts: Static indices (:class:`ContactLayout`).
        seated_hip_z: Hip joint centre height at the seated pose for the nominal parameters, m (the seat's
            reference, see :meth:`prepare`).
        solver_iterations: Newton iterations per physics step, the MJCF's ``iterations`` (see :meth:`step`).
    """

    contacts: ContactLayout | None = None
    seated_hip_z: float = 0.0
    solver_iterations: int = 1
    name: str = "mjx-contact"

    @classmethod
    def from_plant(cls, plant: Plant, timestep: float | None = None) -> ContactSimulator:
        """The simulator of a contact plant; ``timestep`` (s) replaces the MJCF's time step."""
        if not plant.floating_base:
            raise ValueError(f"plant {plant.name!r} has no floating base: simulate it with MjxSimulator")
        opt = plant.sim_model.opt
        if opt.solver != mujoco.mjtSolver.mjSOL_NEWTON or opt.tolerance != 0.0:
            raise ValueError(
                f'contact plant {plant.name!r}: the MJCF\'s <option> must ask for solver="Newton" and '
                'tolerance="0" (a fixed iteration count, which the MJX backend unrolls)'
            )
        base = MjxSimulator.from_plant(plant, timestep)
        nominal = base.nominal.replace(opt=base.nominal.opt.replace(iterations=1))
        sim = cls(plant, nominal, contacts=layout(plant.sim_model), solver_iterations=int(opt.iterations))
        nominal = apply_params(plant, default_params(plant), sim.nominal)
        hip_z = float(sim._seated_hip_z(nominal))
        return dataclasses.replace(sim, seated_hip_z=hip_z)

    @property
    def _layout(self) -> ContactLayout:
        assert self.contacts is not None
        return self.contacts

    # ---- placing the wearer ---------------------------------------------------------------------------

    def base_pose(self, model: mjx.Model, q: Array) -> Array:
        """qpos with joint angles ``q`` (rad, canonical order) and the base placed so the feet rest flat on the
        floor: base pitch = the mean of both sides' hip - knee + ankle (flat feet for a symmetric pose), the
        lowest heel or toe sphere touching the floor, the ankles' mean at x = 0 (traceable)."""
        j, c = self.joints, self._layout
        qc = q * j.sign
        flat = jnp.mean(jnp.stack([qc[3 * s] - qc[3 * s + 1] + qc[3 * s + 2] for s in range(len(SIDES))]))
        qpos = jnp.zeros(model.nq, dtype=q.dtype).at[j.qpos].set(qc).at[c.base[2]].set(flat)
        d = mjx.kinematics(model, mjx.make_data(model).replace(qpos=qpos))
        spheres = c.feet.ravel()
        bottom = d.geom_xpos[spheres, 2] - model.geom_size[spheres, 0]
        dx = -jnp.mean(d.xpos[c.foot_bodies, 0])
        return qpos.at[c.base[0]].set(dx).at[c.base[1]].set(-jnp.min(bottom))

    def heel_points(self, model: mjx.Model, qpos: Array) -> Array:
        """World (x, z) of the heel spheres' centres at ``qpos`` (MJCF coordinates), m, (2 sides, 2),
        rows in SIDES order (traceable; kinematics only)."""
        d = mjx.kinematics(model, mjx.make_data(model).replace(qpos=qpos))
        return d.geom_xpos[self._layout.feet[:, 0]][:, jnp.array([0, 2])]

    def base_from_heels(self, model: mjx.Model, qpos: Array, heels: Array) -> Array:
        """The base position (x, z, m) that the legs' kinematics give while the heels stay where they were:
        the joint angles and base pitch of ``qpos`` (as measured: encoders and a pelvis IMU; its base x, z
        are ignored) and the heels' world (x, z) ``heels`` ((2, 2), from :meth:`heel_points` of a state with
        the feet flat), the mean of the two sides' answers (traceable).

        The base's slides are world x and z ahead of its pitch, so each heel is ``base + h(pitch, joints)``
        and the answer is ``heels - h`` exactly, with no iteration; its error is how far the heels moved
        (their sinking into the floor, a slip), and the joints' and pitch's noise times the leg's length."""
        c = self._layout
        h = self.heel_points(model, qpos.at[c.base[0]].set(0.0).at[c.base[1]].set(0.0))
        return jnp.mean(heels - h, axis=0)

    def base_from_com(self, model: mjx.Model, qpos: Array, com: Array) -> Array:
        """The base position (x, z, m) at which the whole plant's centre of mass is at ``com`` ((2,), world
        x, z, m, as :meth:`observe` records it), with the joint angles and base pitch of ``qpos`` (its base x,
        z ignored): exact, as for :meth:`base_from_heels` (the CoM moves with the base's slides one for one).
        For drawing a recorded rollout, whose records hold the joints, the pitch and the CoM (traceable)."""
        c = self._layout
        zero = qpos.at[c.base[0]].set(0.0).at[c.base[1]].set(0.0)
        d = mjx.com_pos(model, mjx.kinematics(model, mjx.make_data(model).replace(qpos=zero)))
        return com - d.subtree_com[0][jnp.array([0, 2])]

    def _seated_hip_z(self, model: mjx.Model) -> Array:
        q = jnp.deg2rad(jnp.array([anth.SEATED_POSE_DEG[jt] for jt in ("hip", "knee", "ankle")] * len(SIDES)))
        d = mjx.kinematics(model, mjx.make_data(model).replace(qpos=self.base_pose(model, q * self.joints.sign)))
        return jnp.mean(d.xanchor[self._layout.hips, 2])

    def prepare(self, params: PlantParams) -> mjx.Model:
        """The ``mjx.Model`` with ``params`` written in (:func:`~sts_jax.plant.mjx.apply_params`) and the seat
        moved with the wearer's seated hip height (traceable)."""
        model = apply_params(self.plant, params, self.nominal)
        seat = self._layout.seat
        lift = self._seated_hip_z(model) - self.seated_hip_z
        return model.replace(geom_pos=model.geom_pos.at[seat, 2].add(lift))

    def weight(self, model: mjx.Model) -> Array:
        """The plant's weight, N (total mass times gravity)."""
        return -model.opt.gravity[2] * jnp.sum(model.body_mass)

    def init(self, model: mjx.Model, q: Array, qd: Array) -> mjx.Data:
        """Physics state at joint angles ``q`` (rad) and velocities ``qd`` (rad/s), the feet at rest on the
        floor (see the module docstring); its forces (:meth:`observe`) are those of that state."""
        j, bz = self.joints, self._layout.base[1]
        qpos, qpos_dot = jax.jvp(lambda qq: self.base_pose(model, qq), (q,), (qd,))
        qvel = jnp.zeros(model.nv, dtype=q.dtype).at[j.qvel].set(qd * j.sign)
        qvel = qvel.at[self._layout.base].set(qpos_dot[self._layout.base])
        d0 = mjx.make_data(model).replace(qpos=qpos, qvel=qvel)
        weight = self.weight(model)

        def secant(_: int, carry: tuple) -> tuple:
            # Evaluates the support at the current depth, then steps: to SETTLE_PROBE_M after the first
            # evaluation, by the secant through the last two after that. One forward pass in the loop body, so
            # the rollout compiles one more forward pass, not one per iteration.
            z_prev, f_prev, z, first, _ = carry
            d = forward(model, d0.replace(qpos=qpos.at[bz].add(-z)), self.solver_iterations)
            f = self._normal_total(d)
            slope = (f - f_prev) / jnp.where(z == z_prev, 1.0, z - z_prev)
            ok = (~first) & (slope > 0)
            z_next = jnp.where(first, SETTLE_PROBE_M, z + jnp.where(ok, (weight - f) / jnp.where(ok, slope, 1.0), 0.0))
            return z, f, jnp.clip(z_next, 0.0, MAX_SETTLE_M), jnp.asarray(False), d

        zero = jnp.zeros((), q.dtype)
        # The state returned is the last one evaluated (the search's next-to-last iterate).
        *_, d = jax.lax.fori_loop(0, SETTLE_ITERATIONS, secant, (zero, zero, zero, jnp.asarray(True), d0))
        return d.replace(qacc_warmstart=d.qacc)

    def step(self, model: mjx.Model, state: mjx.Data, tau: Array) -> mjx.Data:
        """One Euler step with joint torques ``tau`` (N m), the contact forces from :attr:`solver_iterations`
        Newton iterations. MJX is given one (more would run its solver in a ``lax.while_loop``, which reverse
        mode cannot differentiate and ``vmap`` runs to the slowest lane); the others rerun MJX's solver from the
        last iterate (``mjx.solve`` warm-started), unrolled: native ``mj_step`` with the MJCF's fixed count does
        the same iterations. One
        iteration alone is exact while the set of active contacts stays the same but not when it changes:
        there it left the solution off by up to ~150 N for a step, and in a hard landing on the feet the
        rollout blew up where the converged solver's did not."""
        j = self.joints
        return mjx.euler(
            model,
            forward(model, state.replace(ctrl=state.ctrl.at[j.actuator].set(tau * j.sign)), self.solver_iterations),
        )

    def linearize(self, model: mjx.Model, state: mjx.Data, tau: Array) -> tuple[Array, Array]:
        """The step's Jacobians at ``(state, tau)`` by ``jax.jacfwd``: ``A = d x' / d x`` ((nx, nx)) and
        ``B = d x' / d tau`` ((nx, 6), per N m of canonical joint torque), x = [qpos, qvel] in the MJCF's
        coordinates (the floating base included), x' the state :meth:`step` returns (traceable).

        The solver's line search keeps its start when it cannot lower the constraint cost, and then passes no
        derivative on (MJX ``solver._linesearch``: ``qacc = start + improved * alpha * search`` with
        ``improved`` false). A warm start that already is the solution, as in a state whose forward pass has
        converged, therefore gives ``jax.jacfwd`` of :meth:`step` no dependence of the contact forces on the
        state or the torque at all (B = 0 through the contacts; A off by orders of magnitude), while a finite
        difference, whose perturbed states no longer start at their solution, sees it. Here the warm start
        is moved off by :data:`LINEARIZE_WARMSTART_OFFSET` first: the Newton iterations come back to the
        same solution (x' differs from :meth:`step`'s by ~1e-14) and their derivative is the solution's.
        ``tests/test_contact.py`` checks A and B against central differences of :meth:`step` itself.

        Linearise at states from :meth:`init` or a rollout, not at a pose with a contact exactly touching
        (:meth:`base_pose` puts the lowest foot sphere at distance 0): MuJoCo takes a contact into the
        solver only once its distance is below zero, so there the step jumps and no derivative exists.
        """
        nq = model.nq
        start = jax.lax.stop_gradient(state.qacc_warmstart) + LINEARIZE_WARMSTART_OFFSET

        def f(x: Array, u: Array) -> Array:
            d = self.step(model, state.replace(qpos=x[:nq], qvel=x[nq:], qacc_warmstart=start), u)
            return jnp.concatenate([d.qpos, d.qvel])

        x = jnp.concatenate([state.qpos, state.qvel])
        A, B = jax.jacfwd(f, argnums=(0, 1))(x, jnp.asarray(tau, x.dtype))
        return A, B

    def linearize_along(
        self, model: mjx.Model, state: mjx.Data, x: Array, warmstart: Array, tau: Array
    ) -> tuple[Array, Array]:
        """:meth:`linearize` at each of N states (a trajectory's samples): ``x`` (N, nq + nv) = [qpos, qvel],
        ``warmstart`` (N, nv) their ``qacc_warmstart``, ``tau`` (N, 6) N m; ``state`` gives everything else
        (the model's contact list, time). Returns A (N, nx, nx) and B (N, nx, 6) (traceable).

        The samples run one after another (``lax.map``), not under ``vmap``: on the CPU, jaxlib < 0.11 spreads
        a batched Cholesky factor or triangular solve (the Newton step's) over its intra-op thread pool and
        waits for it there, and two such solves that the derivative's independent branches start at once can
        wait on each other for ever (seen as a hang with idle threads under ``jax.vmap`` of this function for
        50 samples or more). One sample at a time has no batch to spread; it costs about 3 ms per sample.
        """
        nq = model.nq

        def one(args: tuple[Array, Array, Array]) -> tuple[Array, Array]:
            xi, wi, ui = args
            return self.linearize(model, state.replace(qpos=xi[:nq], qvel=xi[nq:], qacc_warmstart=wi), ui)

        return jax.lax.map(one, (x, warmstart, tau))

    # ---- reading the contacts -------------------------------------------------------------------------

    def _body_forces(self, state: mjx.Data) -> tuple[Array, Array, Array, Array]:
        """Per contact: world-frame force on the wearer's geom (N, (ncon, 3)), world role of the other geom,
        body-geom group, contact point (m, (ncon, 3))."""
        c = state._impl.contact  # the JAX implementation's contact list (fixed size: one per pair here)
        role, group = jnp.asarray(self._layout.role), jnp.asarray(self._layout.group)
        rows = c.efc_address[:, None] + jnp.arange(4)[None, :]  # pyramidal condim 3: 4 rows per contact
        pyr = state._impl.efc_force[jnp.maximum(rows, 0)]
        mu = c.friction[:, :2]
        local = (
            jnp.stack([pyr.sum(1), (pyr[:, 0] - pyr[:, 1]) * mu[:, 0], (pyr[:, 2] - pyr[:, 3]) * mu[:, 1]], axis=-1)
            * (c.efc_address >= 0)[:, None]
        )
        on_geom2 = jnp.einsum("ci,cij->cj", local, c.frame[:, :3, :])  # MuJoCo: the force geom1 exerts on geom2
        g1, g2 = c.geom[:, 0], c.geom[:, 1]
        world_first = role[g1] != _NONE
        force = jnp.where(world_first[:, None], on_geom2, -on_geom2)
        world, body = jnp.where(world_first, g1, g2), jnp.where(world_first, g2, g1)
        return force, role[world], group[body], c.pos

    def _normal_total(self, state: mjx.Data) -> Array:
        force, _, _, _ = self._body_forces(state)
        return jnp.sum(force[:, 2])

    def observe(self, model: mjx.Model, state: mjx.Data) -> ContactObservation:
        """The :class:`ContactObservation` of a state (traceable; reads what its forward pass computed)."""
        del model
        c = self._layout
        force, role, group, pos = self._body_forces(state)
        fz, fx, x = force[:, 2], force[:, 0], pos[:, 0]
        floor = role == _FLOOR
        on_foot = jnp.stack([floor & (group == g) for g in (_FOOT_R, _FOOT_L)])  # (2, ncon)
        foot_n = on_foot @ fz
        moment = on_foot @ (fz * x)
        R = state.xmat[c.pelvis]
        heel, toe = state.geom_xpos[c.feet[:, 0], 0], state.geom_xpos[c.feet[:, 1], 0]
        return ContactObservation(
            seat_normal_N=jnp.sum(jnp.where(role == _SEAT, fz, 0.0)),
            foot_normal_N=foot_n,
            foot_tangential_N=on_foot @ fx,
            foot_cop_x_m=_safe_ratio(moment, foot_n),
            cop_x_m=_safe_ratio(jnp.sum(moment), jnp.sum(foot_n)),
            other_floor_N=jnp.sum(jnp.where(floor & (group == _OTHER), fz, 0.0)),
            com_m=state.subtree_com[0, jnp.array([0, 2])],
            support_m=jnp.stack([jnp.min(heel), jnp.max(toe)]),
            base_pitch_rad=jnp.arctan2(R[0, 2], R[0, 0]),
        )

    # ---- the design model is the welded plant ---------------------------------------------------------

    def _refuse(self) -> Array:
        raise NotImplementedError(
            "the contact plant is the world the controller meets, not its design model: linearise and compute "
            "holding torques on the welded plant (Scenario.sim)"
        )

    def forward_dynamics(self, model: mjx.Model, q: Array, qd: Array, tau: Array) -> Array:
        return self._refuse()

    def holding_torque(self, model: mjx.Model, q: Array) -> Array:
        return self._refuse()

    def mass_matrix(self, model: mjx.Model, q: Array) -> Array:
        return self._refuse()
