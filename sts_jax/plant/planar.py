"""A closed-form planar backend of :class:`~sts_jax.plant.simulator.Simulator`: the MJX physics, several times faster.

Any kinematic tree of hinge joints whose axes are all parallel (here: every hinge along +-y, the sagittal
plane) moves in the plane normal to that axis, and its dynamics reduce to 2-D rigid-body algebra: spatial
vectors ``(w, vx, vy)`` (angular rate about the axis, velocity of the body point at the world origin) and
3 x 3 spatial inertias, all in world coordinates. The backend reads the tree from the plant's fused
``mujoco.MjModel`` (``plant.sim_model``, what MJX integrates): parents, body offsets and orientations, joint
anchors and axis signs, gravity, time step; masses, CoMs and inertias come traced from
:func:`~sts_jax.plant.model.body_properties` exactly as :func:`sts_jax.plant.mjx.apply_params` writes them into the
``mjx.Model``, damping, armature and torque limits from :class:`~sts_jax.plant.model.PlantParams`. Only the
inertia about the hinge axis enters: the angular velocity is always along the axis, so the other moments and
products of inertia exert no torque about any joint.

Each call unrolls the tree at trace time (static indices, no control flow on traced values) into scalar
``jax.numpy`` arithmetic that XLA fuses into a few kernels:

* :meth:`PlanarSimulator.forward_dynamics`: the articulated-body algorithm (ABA) with the armature added to
  each joint's articulated inertia, i.e. q'' = (M + diag(armature))^-1 (tau - c(q, q') - g(q) - D q'), what
  ``mjx.forward`` gives;
* :meth:`PlanarSimulator.step`: MuJoCo's Euler integrator, implicit in joint damping: the same ABA with
  ``dt D`` added as well, so a = (M + dt D)^-1 (tau - bias - D q'), then q' += dt a, q += dt q' (new q');
* :meth:`PlanarSimulator.mass_matrix`: composite rigid bodies; :meth:`PlanarSimulator.holding_torque`:
  the gravity load of each joint's subtree (inverse dynamics at rest).

The physics state is a :class:`PlanarState` in the canonical joint order. A model the backend cannot
represent (a non-hinge joint, hinges not all parallel, contacts, equality constraints or joint limits that
would act, springs, tendons, an integrator other than Euler, ...) is refused with a ``ValueError`` by
:func:`~sts_jax.plant.planar_tree.check_model`, which also reads the tree (:mod:`sts_jax.plant.planar_tree`).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax.plant.backend import PlantBackend
from sts_jax.plant.model import Plant, PlantParams, body_properties
from sts_jax.plant.planar_tree import PlanarTree, check_model


class PlanarState(NamedTuple):
    """Physics state: joint angles (rad) and velocities (rad/s), canonical order, shape (n,) each."""

    q: Array
    qd: Array


class PlanarModel(NamedTuple):
    """The traced model of one plant-parameter set (what :meth:`PlanarSimulator.prepare` returns).

    Per body of the moving tree (``PlanarSimulator.tree.bodies`` order); plane coordinates ``(x1, x2)`` are
    along ``tree.plane`` (``x1 x x2`` = the hinge axis), vectors of a body's own frame at zero joint angles.

    Attributes:
        mass: Body mass, kg, (nb,).
        inertia: Moment of inertia about the CoM and the hinge axis, kg m^2, (nb,).
        com: CoM offset from the body origin, m, (nb, 2).
        offset: Body origin in its parent's frame (in the world for a body on a fixed parent), m, (nb, 2).
        damping: Joint damping, N m s/rad, canonical order, (n,).
        armature: Joint armature, kg m^2, (n,).
        torque_limit: Motor control range +-limit, N m, (n,).
    """

    mass: Array
    inertia: Array
    com: Array
    offset: Array
    damping: Array
    armature: Array
    torque_limit: Array


def _mul(a: Any, b: Any) -> Any:
    if isinstance(a, float) and a == 0.0 or isinstance(b, float) and b == 0.0:
        return 0.0
    if isinstance(a, float) and a == 1.0:
        return b
    if isinstance(b, float) and b == 1.0:
        return a
    return a * b


def _add(*xs: Any) -> Any:
    terms = [x for x in xs if not (isinstance(x, float) and x == 0.0)]
    if not terms:
        return 0.0
    out = terms[0]
    for x in terms[1:]:
        out = out + x
    return out


def _sub(a: Any, b: Any) -> Any:
    if isinstance(b, float) and b == 0.0:
        return a
    if isinstance(a, float) and a == 0.0:
        return -b
    return a - b


def _vadd(a: tuple, b: tuple) -> tuple:
    return tuple(_add(x, y) for x, y in zip(a, b))


def _vscale(a: tuple, s: Any) -> tuple:
    return tuple(_mul(x, s) for x in a)


def _dot(a: tuple, b: tuple) -> Any:
    return _add(*(_mul(x, y) for x, y in zip(a, b)))


def _symvec(m: tuple, v: tuple) -> tuple:
    """Symmetric 3 x 3 ``(m00, m01, m02, m11, m12, m22)`` times a 3-vector."""
    m00, m01, m02, m11, m12, m22 = m
    return (
        _add(_mul(m00, v[0]), _mul(m01, v[1]), _mul(m02, v[2])),
        _add(_mul(m01, v[0]), _mul(m11, v[1]), _mul(m12, v[2])),
        _add(_mul(m02, v[0]), _mul(m12, v[1]), _mul(m22, v[2])),
    )


def _cross_motion(v: tuple, m: tuple) -> tuple:
    """Spatial motion cross product v x m in the plane: (0, -w m_y + m_w v_y, w m_x - m_w v_x)."""
    return (0.0, _sub(_mul(m[0], v[2]), _mul(v[0], m[2])), _sub(_mul(v[0], m[1]), _mul(m[0], v[1])))


def _cross_force(v: tuple, f: tuple) -> tuple:
    """Spatial force cross product v x* f in the plane: (v_x f_y - v_y f_x, -w f_y, w f_x)."""
    return (_sub(_mul(v[1], f[2]), _mul(v[2], f[1])), _sub(0.0, _mul(v[0], f[2])), _mul(v[0], f[1]))


def _rot(c: Any, s: Any, x: Any, y: Any) -> tuple[Any, Any]:
    """(x, y) rotated by the angle of (cos, sin) = (c, s)."""
    return _sub(_mul(c, x), _mul(s, y)), _add(_mul(s, x), _mul(c, y))


def _materialise(x: Array) -> Array:
    """``x`` through a product with the identity (exact), which XLA does not fuse: without it XLA's CPU fusion
    recomputes the transcendental functions behind ``x`` in every fused consumer, several times per step."""
    return jnp.matmul(x, jnp.eye(x.shape[-1], dtype=x.dtype), precision=jax.lax.Precision.HIGHEST)


class _Kinematics(NamedTuple):
    motion: list  # per body: unit joint motion S (3-tuple) or None
    inertia: list  # per body: spatial inertia about the world origin (6-tuple)


@dataclasses.dataclass(frozen=True, eq=False)
class PlanarSimulator(PlantBackend):
    """Closed-form planar simulator of one plant (a static argument of jitted functions; hashed by identity).

    Attributes:
        plant: The plant.
        tree: Its planar structure (:func:`check_model` of ``plant.sim_model``).
        timestep: Physics time step, s.
        inertia_weight: Weights ``u_k^2`` of the principal inertias in the moment about the hinge axis, (nb, 3).
    """

    plant: Plant
    tree: PlanarTree
    timestep: float
    inertia_weight: np.ndarray
    name: str = "planar"

    @classmethod
    def from_plant(cls, plant: Plant, timestep: float | None = None) -> PlanarSimulator:
        """The simulator of ``plant``; ``timestep`` (s) replaces the MJCF's time step. Raises ``ValueError``
        for a model the planar backend cannot represent."""
        tree = check_model(plant.sim_model, plant.joints)
        # apply_params rewrites the inertia frame of the bodies it sets to the body frame (body_iquat = 1).
        rewritten = np.isin(tree.bodies, plant.parts.moving)
        frames = np.where(rewritten[:, None, None], tree.rotation, tree.inertial_rotation)
        u = np.einsum("bji,j->bi", frames, tree.axis)
        dt = tree.timestep if timestep is None else float(timestep)
        return cls(plant, tree, dt, u**2)

    def prepare(self, params: PlantParams) -> PlanarModel:
        m, t, parts = self.plant.sim_model, self.tree, self.plant.parts
        mv = parts.moving
        b = body_properties(self.plant, params)
        mass = jnp.asarray(m.body_mass).at[mv].set(b.mass[mv])[t.bodies]
        ipos = jnp.asarray(m.body_ipos).at[mv].set(b.com[mv])[t.bodies]
        inertia = jnp.asarray(m.body_inertia).at[mv].set(b.inertia[mv])[t.bodies]
        pos = jnp.asarray(m.body_pos[t.bodies])
        if self.plant.has_wearer:  # joint offsets follow stature (as apply_params scales body_pos)
            on_joint = np.isin(t.bodies, parts.on_joint)
            pos = pos * jnp.where(on_joint, b.pos_scale[t.bodies], 1.0)[:, None]
        return PlanarModel(
            mass=mass,
            inertia=jnp.sum(self.inertia_weight * inertia, axis=-1),
            com=jnp.einsum("bij,bj->bi", t.com_proj, ipos),
            offset=jnp.asarray(t.offset_base) + jnp.einsum("bij,bj->bi", t.offset_proj, pos),
            damping=jnp.asarray(params.joint_damping),
            armature=jnp.asarray(params.armature),
            torque_limit=jnp.asarray(params.torque_limit),
        )

    def init(self, model: PlanarModel, q: Array, qd: Array) -> PlanarState:
        dtype = model.mass.dtype
        return PlanarState(jnp.asarray(q, dtype), jnp.asarray(qd, dtype))

    def joint_state(self, state: PlanarState) -> tuple[Array, Array]:
        return state.q, state.qd

    # --- dynamics ---

    def _kinematics(self, model: PlanarModel, q: Array) -> _Kinematics:
        t = self.tree
        nb = len(t.bodies)
        mass, inertia, com, off = model.mass, model.inertia, model.com, model.offset
        # Body angles about the axis, then their cosines and sines, all at once.
        theta: list[Any] = []
        for i in range(nb):
            p, k = int(t.parent[i]), int(t.dof[i])
            thp = 0.0 if p < 0 else theta[p]
            theta.append(thp if k < 0 else _add(thp, _mul(float(t.sigma[i]), q[k]), -float(t.phi0[i])))
        turning = [i for i in range(nb) if t.dof[i] >= 0]
        th = jnp.stack([theta[i] for i in turning], axis=-1)
        cs = _materialise(jnp.concatenate([jnp.cos(th), jnp.sin(th)], axis=-1))
        trig = {i: (cs[..., j], cs[..., len(turning) + j]) for j, i in enumerate(turning)}
        rot: list[tuple[Any, Any]] = []
        org: list[tuple[Any, Any]] = []
        motion: list[Any] = []
        spatial: list[tuple] = []
        c: Any
        s: Any
        for i in range(nb):
            p, k = int(t.parent[i]), int(t.dof[i])
            cp, sp = (1.0, 0.0) if p < 0 else rot[p]
            ox, oy = _rot(cp, sp, off[i, 0], off[i, 1])
            if p >= 0:
                ox, oy = _add(org[p][0], ox), _add(org[p][1], oy)
            jx, jy = float(t.anchor[i, 0]), float(t.anchor[i, 1])
            ax, ay = _rot(cp, sp, jx, jy)
            ax, ay = _add(ox, ax), _add(oy, ay)  # the hinge anchor in the world
            if k >= 0:
                c, s = trig[i]
                bx, by = _rot(c, s, jx, jy)
                ox, oy = _sub(ax, bx), _sub(ay, by)
                sg = float(t.sigma[i])
                motion.append((sg, _mul(sg, ay), _mul(-sg, ax)))  # rotation about the anchor
            else:
                c, s = cp, sp
                motion.append(None)
            rot.append((c, s))
            org.append((ox, oy))
            cx, cy = _rot(c, s, com[i, 0], com[i, 1])
            cx, cy = _add(ox, cx), _add(oy, cy)
            m_ = mass[i]
            mcx, mcy = m_ * cx, m_ * cy
            spatial.append((inertia[i] + mcx * cx + mcy * cy, -mcy, mcx, m_, 0.0, m_))
        return _Kinematics(motion, spatial)

    def _generalized_force(self, model: PlanarModel, qd: Array, tau: Array) -> Array:
        """Actuator (control clamped to +-torque_limit, times gear) minus damping force, canonical order."""
        t = self.tree
        tau = jnp.asarray(tau)
        if t.clamp.all():
            u = jnp.clip(tau, -model.torque_limit, model.torque_limit)
        elif t.clamp.any():
            u = jnp.where(t.clamp, jnp.clip(tau, -model.torque_limit, model.torque_limit), tau)
        else:
            u = tau
        if not np.all(t.gear == 1.0):
            u = u * t.gear
        return u - model.damping * qd

    def _aba(self, kin: _Kinematics, qd: Array, force: Array, diag: Array) -> Array:
        """Articulated-body algorithm: q'' = (M + diag(diag))^-1 (force - bias), canonical order."""
        t = self.tree
        nb = len(t.bodies)
        S, I_body = kin.motion, kin.inertia
        zero3 = (0.0, 0.0, 0.0)
        v: list[tuple] = [zero3] * nb
        c: list[tuple] = [zero3] * nb
        IA: list[tuple] = list(I_body)
        pA: list[tuple] = [zero3] * nb
        for i in range(nb):
            p, k = int(t.parent[i]), int(t.dof[i])
            vp = zero3 if p < 0 else v[p]
            if k >= 0:
                sq = _vscale(S[i], qd[k])
                v[i] = _vadd(vp, sq)
                c[i] = _cross_motion(vp, sq)
            else:
                v[i] = vp
            pA[i] = _cross_force(v[i], _symvec(I_body[i], v[i]))
        U: list[Any] = [None] * nb
        inv_d: list[Any] = [None] * nb
        u: list[Any] = [None] * nb
        for i in reversed(range(nb)):
            p, k = int(t.parent[i]), int(t.dof[i])
            Ia, pa = IA[i], pA[i]
            if k >= 0:
                Ui = _symvec(Ia, S[i])
                di = 1.0 / (_dot(S[i], Ui) + diag[k])
                ui = _sub(force[k], _dot(S[i], pa))
                W = _vscale(Ui, di)
                a00, a01, a02, a11, a12, a22 = Ia
                Ia = (
                    _sub(a00, _mul(Ui[0], W[0])),
                    _sub(a01, _mul(Ui[0], W[1])),
                    _sub(a02, _mul(Ui[0], W[2])),
                    _sub(a11, _mul(Ui[1], W[1])),
                    _sub(a12, _mul(Ui[1], W[2])),
                    _sub(a22, _mul(Ui[2], W[2])),
                )
                pa = _vadd(_vadd(pa, _symvec(Ia, c[i])), _vscale(W, ui))
                U[i], inv_d[i], u[i] = Ui, di, ui
            if p >= 0:
                IA[p] = tuple(_add(x, y) for x, y in zip(IA[p], Ia))
                pA[p] = _vadd(pA[p], pa)
        g = self.tree.gravity
        a0 = (0.0, -float(g[0]), -float(g[1]))  # the world accelerates at -g: gravity on every body
        a: list[tuple] = [zero3] * nb
        qdd: list[Any] = [None] * len(self.joints.names)
        for i in range(nb):
            p, k = int(t.parent[i]), int(t.dof[i])
            ap = a0 if p < 0 else a[p]
            if k >= 0:
                ap = _vadd(ap, c[i])
                qk = _mul(_sub(u[i], _dot(U[i], ap)), inv_d[i])
                qdd[k] = qk
                a[i] = _vadd(ap, _vscale(S[i], qk))
            else:
                a[i] = ap
        return jnp.stack(qdd)

    def forward_dynamics(self, model: PlanarModel, q: Array, qd: Array, tau: Array) -> Array:
        kin = self._kinematics(model, q)
        return self._aba(kin, qd, self._generalized_force(model, qd, tau), model.armature)

    def step(self, model: PlanarModel, state: PlanarState, tau: Array) -> PlanarState:
        q, qd = state
        kin = self._kinematics(model, q)
        diag = model.armature + self.dt * model.damping if self.tree.implicit_damping else model.armature
        qdd = self._aba(kin, qd, self._generalized_force(model, qd, tau), diag)
        qd_next = qd + qdd * self.dt
        return PlanarState(q + self.dt * qd_next, qd_next)

    def holding_torque(self, model: PlanarModel, q: Array) -> Array:
        t = self.tree
        kin = self._kinematics(model, jnp.asarray(q))
        g = t.gravity
        a0 = (0.0, -float(g[0]), -float(g[1]))
        f = [_symvec(inertia, a0) for inertia in kin.inertia]
        tau: list[Any] = [None] * len(self.joints.names)
        for i in reversed(range(len(t.bodies))):
            p, k = int(t.parent[i]), int(t.dof[i])
            if k >= 0:
                tau[k] = _dot(kin.motion[i], f[i])
            if p >= 0:
                f[p] = _vadd(f[p], f[i])
        like = jnp.zeros_like(model.mass[0])
        out = jnp.stack([like + x for x in tau])
        return out / t.gear if not np.all(t.gear == 1.0) else out

    def mass_matrix(self, model: PlanarModel, q: Array) -> Array:
        t = self.tree
        kin = self._kinematics(model, jnp.asarray(q))
        n = len(self.joints.names)
        Ic = list(kin.inertia)
        for i in reversed(range(len(t.bodies))):
            p = int(t.parent[i])
            if p >= 0:
                Ic[p] = tuple(_add(x, y) for x, y in zip(Ic[p], Ic[i]))
        like = jnp.zeros_like(model.mass[0])
        M: list[list[Any]] = [[like] * n for _ in range(n)]
        for i in range(len(t.bodies)):
            k = int(t.dof[i])
            if k < 0:
                continue
            F = _symvec(Ic[i], kin.motion[i])
            M[k][k] = _dot(kin.motion[i], F) + model.armature[k]
            j = int(t.parent[i])
            while j >= 0:
                kj = int(t.dof[j])
                if kj >= 0:
                    M[k][kj] = M[kj][k] = like + _dot(kin.motion[j], F)
                j = int(t.parent[j])
        return jnp.stack([jnp.stack(row) for row in M])
