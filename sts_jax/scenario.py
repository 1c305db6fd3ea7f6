"""The scenario stage: the one way a configuration becomes a problem to simulate and tune.

``scenario.build(config)`` loads the plant and its simulator, turns the wearer's kg and m into traced plant
parameters, loads the reference (which carries its motion end and phases) at the physics rate, picks the
LQR operating pose, and collects the weights of J, the loop's structure and parameters, the PRNG key and the
paper's presets. Everything downstream (linearisation, rollouts, tuning, reports) takes a :class:`Scenario`
or pieces of it; nothing downstream reads the configuration's scenario keys again.

Examples:
    >>> from sts_jax import scenario
    >>> scn = scenario.build()                 # Config()'s defaults: human_exo, 75 kg, 1.75 m
    >>> scn.trajectory.q.shape, float(scn.trajectory.t_motion_end)
    ((4000, 6), 3.0)
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from sts_jax import reference
from sts_jax.config.loader import Config, Wearer
from sts_jax.controllers import linearize, presets
from sts_jax.controllers.pid_lqr import PIDParams
from sts_jax.conventions import CONTACT_MODELS, MOTION_DURATION_S
from sts_jax.loop import actuation, sensing
from sts_jax.loop import wearer as wearer_effort
from sts_jax.loop.rollout import Loop, LoopParams, Trajectory
from sts_jax.plant import anthropometry, model, simulator
from sts_jax.plant.model import Plant, PlantParams
from sts_jax.plant.simulator import Simulator
from sts_jax.reference.processing import CUTOFF_HZ


class Weights(NamedTuple):
    """Weights of J = w1 RMSE_total + w2 effort (paper Eq. 5).

    Attributes:
        w1: Per rad of pooled RMS tracking error.
        w2: Per N^2 m^2 s of effort (integral of ||tau||^2 dt).
    """

    w1: float
    w2: float


class Presets(NamedTuple):
    """The paper's Table 3 gains as controller parameters (both sides equal).

    Attributes:
        pid: The PID controller's gains.
        hybrid_pid: The PID part of the paper's Hybrid.
        lqr_weights: (Q11, Q22, R), each (6,).
        alpha: The paper's blend weight.
    """

    pid: PIDParams
    hybrid_pid: PIDParams
    lqr_weights: tuple[Array, Array, Array]
    alpha: float


def paper_presets() -> Presets:
    """The paper's presets (:mod:`sts_jax.controllers.presets`)."""
    return Presets(
        presets.paper_pid("pid"), presets.paper_pid("hybrid_pid"), presets.paper_lqr_weights(), presets.PAPER_ALPHA
    )


@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """A fully built problem (static where it must be, traced where a sweep varies it).

    Attributes:
        config: The configuration it was built from.
        plant: The loaded plant (native models, joint map).
        sim: Its simulator (static in jitted functions).
        plant_params: Traced plant parameters of the configured wearer.
        reference: The reference as loaded (numpy, SI, flexion positive; motion end and phases).
        trajectory: The reference at the physics rate as a pytree of arrays (what rollouts track).
        q_op: LQR operating pose, rad, (6,).
        weights: Weights of J.
        loop: Static loop structure (sensing, actuation, substeps, delay buffer).
        loop_params: Traced parameters of the loop's stages.
        key: PRNG key of the run (seeded by ``run.seed``): the sensing noise draws from it.
        presets: The paper's gains.
        contact_sim: With ``[scenario] contact = true``, the simulator of the plant's contact model (floating
            base, seat and floor: :class:`~sts_jax.plant.contact.ContactSimulator`), on which the rollouts run;
            ``None`` (the default) rolls out on ``sim``. ``plant`` and ``sim`` stay the welded design model
            either way: linearisation, holding torques and the wearer's torque come from them.
    """

    config: Config
    plant: Plant
    sim: Simulator
    plant_params: PlantParams
    reference: reference.Reference
    trajectory: Trajectory
    q_op: Array
    weights: Weights
    loop: Loop
    loop_params: LoopParams
    key: Array
    presets: Presets
    contact_sim: Simulator | None = None

    @property
    def rollout_sim(self) -> Simulator:
        """The simulator the closed loop runs on: the contact plant's where configured, else ``sim``."""
        return self.sim if self.contact_sim is None else self.contact_sim

    @property
    def name(self) -> str:
        """The plant's name."""
        return self.plant.name

    @property
    def plant_mass_kg(self) -> float:
        """Total plant mass (wearer + exoskeleton) for these plant parameters, kg."""
        return float(model.plant_mass(self.plant, self.plant_params))

    @property
    def t_motion_end(self) -> float:
        """End of the reference motion, s (the scoring window)."""
        return float(self.reference.t_motion_end)

    def linearization(self) -> linearize.Linearization:
        """The plant linearised at ``q_op`` as the exoskeleton designs with it: the equilibrium input is the
        exoskeleton's share of the holding torque when the wearer supplies part of it
        (:func:`sts_jax.loop.wearer.exo_linearization`)."""
        lin = linearize.linearize(self.sim, self.plant_params, self.q_op)
        f = self.config.wearer.effort_fraction
        return wearer_effort.exo_linearization(lin, f) if f > 0 else lin

    def reference_qdd(self) -> np.ndarray:
        """The reference's joint accelerations at the trajectory's physics samples, rad/s^2, (T, 6): the q''
        a design along the trajectory needs (:func:`sts_jax.controllers.tvlqr.design_full`), which the
        trajectory does not carry. ``ValueError`` when the trajectory is not (a prefix of) the reference at
        the physics rate."""
        n = self.trajectory.q.shape[0]
        t_ref = self.reference.t
        if t_ref.size < n or not np.allclose(t_ref[:n], np.asarray(self.trajectory.t), rtol=0, atol=1e-9):
            raise ValueError(
                "the scenario's trajectory is not (a prefix of) its reference at the physics rate; "
                "q'' comes from the reference"
            )
        return self.reference.qdd[:n]

    def with_model(self, name: str) -> Scenario:
        """The same scenario on another plant (same wearer, reference, weights and loop)."""
        cfg = dataclasses.replace(self.config, scenario=dataclasses.replace(self.config.scenario, model=name))
        return build(cfg)


def wearer_factors(wearer: Wearer) -> anthropometry.SegmentFactors:
    """The wearer's per-segment factors: its ``anthropometrics`` CSV where it names one, else its
    ``segment_*_scale`` keys.

    Raises:
        AnthropometricsError: a CSV that cannot be read (one line naming the file, line and column).
    """
    if wearer.anthropometrics:
        return anthropometry.read_anthropometrics(wearer.anthropometrics)
    return anthropometry.SegmentFactors(
        wearer.segment_mass_scale, wearer.segment_length_scale, wearer.segment_com_scale
    )


def wearer_params(plant: Plant, wearer: Wearer) -> PlantParams:
    """Plant parameters of a wearer (body mass kg, stature m, joint damping N m s/rad, the per-segment factors
    of :func:`wearer_factors` and the side factors).

    Segment mass factors are renormalised over the plant's wearer parts so the wearer's mass stays
    ``body_mass_kg``. A factor left at 1 everywhere leaves its field exactly as :func:`model.default_params`
    gives it, so the defaults are today's parameters bit for bit.
    """
    p = model.default_params(plant)
    factors = wearer_factors(wearer)
    p = p._replace(
        body_mass=jnp.asarray(wearer.body_mass_kg),
        height_scale=jnp.asarray(wearer.height_m / plant.nominal_height),
        joint_damping=jnp.full(plant.joints.n, wearer.joint_damping_Nms_per_rad),
    )
    ones = anthropometry.SegmentFactors()
    if factors.mass != ones.mass:
        mass, is_wearer, seg, _ = plant.all_parts
        seg_mass = np.bincount(seg[is_wearer > 0], weights=mass[is_wearer > 0], minlength=len(model.SEGMENTS))
        raw = np.asarray(factors.mass)
        if seg_mass.sum() > 0:  # a plant without a wearer has nothing to scale
            p = p._replace(segment_mass_scale=jnp.asarray(raw * seg_mass.sum() / (raw @ seg_mass)))
    if factors.length != ones.length:
        p = p._replace(segment_length_scale=jnp.asarray(factors.length))
    if factors.com != ones.com:
        p = p._replace(segment_com_scale=jnp.asarray(factors.com))
    if tuple(wearer.side_mass_scale) != (1.0, 1.0):
        p = p._replace(side_mass_scale=jnp.asarray(wearer.side_mass_scale))
    return model.check_params(p)


def load_reference(cfg: Config) -> reference.Reference:
    """The configured reference: a shipped name or a user's file (its own duration, unless
    ``scenario.motion_duration_s`` > 0 stretches it)."""
    name, hold_s = cfg.scenario.reference, cfg.scenario.hold_s
    if name.lower().endswith(reference.FILE_SUFFIXES) or "/" in name:
        sc = cfg.scenario
        units = {"auto": None, "deg": True, "rad": False}[sc.reference_units]
        return reference.load_file(
            name,
            hold_s=hold_s,
            duration=sc.motion_duration_s or None,
            cutoff_hz=sc.reference_cutoff_hz,
            in_degrees=units,
            signs={j: -1.0 for j in sc.reference_flip},
        )
    if cfg.scenario.motion_duration_s and abs(cfg.scenario.motion_duration_s - MOTION_DURATION_S) > 1e-12:
        raise ValueError(
            f"scenario.motion_duration_s = {cfg.scenario.motion_duration_s} applies to a reference "
            f"file; the shipped reference {name!r} is {MOTION_DURATION_S} s"
        )
    file_only = _file_only_keys(cfg)
    if file_only:
        raise ValueError(
            f"scenario.{file_only[0]} applies to a reference file; the shipped reference {name!r} is already "
            f"processed (flexion positive, rad, {CUTOFF_HZ:g} Hz low-pass)"
        )
    return reference.load(name, hold_s=hold_s)


def _file_only_keys(cfg: Config) -> list[str]:
    """The ``[scenario]`` keys that read a reference file which ``cfg`` sets away from their defaults."""
    sc, default = cfg.scenario, type(cfg.scenario)()
    keys = ("reference_units", "reference_flip", "reference_cutoff_hz")
    return [k for k in keys if getattr(sc, k) != getattr(default, k)]


def loop_from_config(cfg: Config, n_joints: int, max_delay: int | None = None) -> tuple[Loop, LoopParams]:
    """The loop's structure and traced parameters from ``[loop]``, ``[sensing]`` and ``[actuation]``.

    ``max_delay`` sizes the delay buffer (default: the configured delay), so a sweep can vary the delay up
    to it in one compile.
    """
    lc, se, ac = cfg.loop, cfg.sensing, cfg.actuation
    ones = jnp.ones(n_joints)
    sen_model: sensing.Sensing = sensing.IDEAL
    sen_params: Any = ()
    if se.model == "encoder":
        sen_model = sensing.ENCODER
        sen_params = sensing.SensorParams(
            noise_std_rad=float(np.deg2rad(se.noise_std_deg)) * ones,
            counts_per_rev=se.counts_per_rev * ones,
            estimate_velocity=jnp.asarray(1.0 if se.estimate_velocity else 0.0),
            velocity_cutoff_hz=se.velocity_cutoff_hz * ones,
        )
    act_model: actuation.Actuation = actuation.IDEAL
    act_params: Any = ()
    if ac.model == "motor":
        act_model = actuation.MOTOR
        act_params = actuation.ActuatorParams(
            time_constant_s=ac.time_constant_s * ones,
            rate_limit_Nm_per_s=ac.rate_limit_Nm_per_s * ones,
            gear_ratio=ac.gear_ratio * ones,
            rotor_inertia_kgm2=ac.rotor_inertia_kgm2 * ones,
        )
    buf = lc.delay_samples if max_delay is None else max(max_delay, lc.delay_samples)
    loop = Loop(sensing=sen_model, actuation=act_model, physics_substeps=lc.physics_substeps, max_delay=buf)
    return loop, LoopParams(sen_params, act_params, jnp.asarray(lc.delay_samples))


def physics_reference(ref: reference.Reference, physics_hz: float, substeps: int) -> reference.Reference:
    """The reference at the physics rate (cubic Hermite resampling where the rates differ), trimmed at the end
    of the hold to a whole number of control samples."""
    if abs(ref.fs - physics_hz) > 1e-9 * physics_hz:
        ref = reference.resample(ref, physics_hz)
    n = (ref.t.size // substeps) * substeps
    return (
        ref if n == ref.t.size else dataclasses.replace(ref, t=ref.t[:n], q=ref.q[:n], qd=ref.qd[:n], qdd=ref.qdd[:n])
    )


def _check_precision(cfg: Config) -> None:
    want64 = cfg.scenario.precision == "float64"
    if bool(jax.config.read("jax_enable_x64")) != want64:
        raise ValueError(
            f"scenario.precision = {cfg.scenario.precision!r} but jax_enable_x64 is "
            f"{not want64}; call jax.config.update('jax_enable_x64', {want64}) "
            "before building the scenario"
        )


def build(cfg: Config | None = None, **overrides: Any) -> Scenario:
    """Build the scenario of a configuration (default: ``Config()``, the defaults of the dataclasses in
    :mod:`sts_jax.config.loader`; the shipped files ``tuning/paper.toml``, ``tuning/retuned.toml``, ... change
    some of them).

    Args:
        cfg: A validated :class:`~sts_jax.config.loader.Config`.
        **overrides: Replace fields of the built :class:`Scenario` (e.g. ``loop=...``).
    """
    cfg = Config() if cfg is None else cfg
    _check_precision(cfg)
    wearer_factors(cfg.wearer)  # a bad anthropometrics file stops here, before the plant loads
    sc, lc = cfg.scenario, cfg.loop
    plant = model.load(sc.model)
    physics_hz = lc.control_hz * lc.physics_substeps
    dt = 1.0 / physics_hz
    sim = simulator.make(plant, sc.backend, timestep=None if abs(dt - plant.dt) <= 1e-12 else dt)
    contact_sim = None
    if sc.contact:  # the world the controller meets; the welded plant above stays its design model
        if sc.model not in CONTACT_MODELS:  # a config is checked on loading; Scenario.with_model is not
            raise ValueError(
                f"scenario.contact = true: plant {sc.model!r} has no contact model ({', '.join(CONTACT_MODELS)})"
            )
        world = model.load(CONTACT_MODELS[sc.model])
        contact_sim = simulator.make(world, "mjx", timestep=None if abs(dt - world.dt) <= 1e-12 else dt)
    params = wearer_params(plant, cfg.wearer)
    loaded = load_reference(cfg)
    reference.check_ranges(loaded, plant.joint_range)
    ref = physics_reference(loaded, physics_hz, lc.physics_substeps)
    traj = Trajectory.from_reference(ref)
    if cfg.wearer.effort_fraction > 0:  # 0 keeps the passive wearer's loop exactly (no torque added)
        traj = traj._replace(
            tau_wearer=wearer_effort.wearer_torque(
                sim, params, traj.q, traj.qd, jnp.asarray(ref.qdd), cfg.wearer.effort_fraction
            )
        )
    q_op = traj.q[-1] if sc.operating_point == "end" else traj.q[0]
    loop, loop_params = loop_from_config(cfg, plant.joints.n)
    scn = Scenario(
        config=cfg,
        plant=plant,
        sim=sim,
        plant_params=params,
        reference=ref,
        trajectory=traj,
        q_op=q_op,
        weights=Weights(cfg.weights.w1_per_rad, cfg.weights.w2_per_N2m2s),
        loop=loop,
        loop_params=loop_params,
        key=jax.random.key(cfg.run.seed),
        presets=paper_presets(),
        contact_sim=contact_sim,
    )
    return dataclasses.replace(scn, **overrides) if overrides else scn
