"""Experiment ``contact_design``: a controller designed on the contact plant, beside the welded designs.

Every other study designs on the welded plant and, with ``[scenario] contact = true``, only judges on the
contact plant (a floating base on a floor and a seat: the wearer can fall). This one designs there:

1. **Nominal** (:mod:`sts_jax.tuning.contact_nominal`): the balance reference re-planned so that it is a
   state of the contact plant while seated (no seat penetration, a CoM margin once over the feet), then a
   CMA-ES shooting search of a stiff joint PD's target offsets for a rollout that stands; its states,
   torques and solver warm starts are the nominal.
2. **Linearisation** along the nominal: ``jax.jacfwd`` of the MJX contact step at every control sample
   (floating base and active contacts: :meth:`~sts_jax.plant.contact.ContactSimulator.linearize_along`).
3. **LQG design** (:mod:`sts_jax.controllers.lqg_law`): a time-varying LQR on the state extended by the
   loop's memory (command delay, motor lag) and a time-varying Kalman filter on what an exoskeleton measures
   (:mod:`sts_jax.loop.estimated`: joint encoders, a pelvis IMU's pitch and pitch rate, the base position by
   the legs' kinematics about the heels), the nominal torque as feed-forward. Two designs: for the ideal
   loop (no delay, no lag) and for the realistic loop of ``experiment.realistic_loop`` (its delay samples,
   motor time constant and encoder noise; the IMU noise of ``[contact_design]``).
4. **Rollouts**: the nominal wearer in the ideal loop (noise-free) and in the realistic loop (``seeds``
   noise draws); the same designs on the lighter and heavier wearers of ``mismatch_body_mass_kg`` (the
   design is not remade for them); the paper's Table 3 presets (PID, LQR, Hybrid at alpha 0.65, designed on
   the welded plant) on the same contact plant and reference, in the config's ideal loop.

The realistic loop here runs the physics at the control rate and has no encoder quantisation, torque-rate
limit or rotor inertia (the alpha studies' realistic loop has them); the summary says so.

Reported per rollout: stood, fall time, seat-off, the smallest CoM margin after seat-off, joint RMSE against
the nominal it tracks and against the Moco reference (over the motion, the hold excluded; up to the fall
for a fall), the share of
torque samples at a limit, the peak torque over its limit, and (LQG) the joint estimate's RMS error. The
nominal's own distance from the Moco reference is reported beside. Files: ``tables.md``, ``rollouts.csv``,
``contact_design.png`` (tracking and CoM margin), ``rollouts.gif`` (the contact-designed law standing the
wearer up beside the welded designs) and the exported law (``controllers/contact_lqg.npz`` + ``.json``).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco.mjx as mjx
import numpy as np

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers import linearize, lqg, lqg_law
from sts_jax.loop import contact_outcomes, estimated
from sts_jax.plant.contact import ContactSimulator
from sts_jax.report.clock import Clock
from sts_jax.studies import alpha, alpha_contact, common
from sts_jax.studies import contact_design_report as report
from sts_jax.studies.contract import Output
from sts_jax.tuning import contact_nominal
from sts_jax.tuning import evaluator as tuning

KALMAN_BASE_STD_M = 1e-3
"""Measurement noise the Kalman filter assumes on the kinematic base, m (the angles' noise through the legs
and the heels' sinking into the floor, which the loop does not draw apart)."""

PRIOR_STD = 1e-4
"""Prior standard deviation of the first state's deviation (SI units of each state)."""


class LoopSpec(NamedTuple):
    """A loop the law is designed for and run in: ``delay`` command samples, the motor lag coefficient
    ``a`` (1: none), the sensors' noise."""

    name: str
    delay: int
    a: float
    sensors: estimated.Sensors


class Run(NamedTuple):
    """One closed-loop rollout's records (numpy) and its wearer: ``x`` states [qpos, qvel] per sample,
    ``tau`` delivered torques (canonical, N m), ``obs`` the contact observations, ``estimate_error`` (LQG
    only), ``mass_kg`` the wearer's body mass, ``weight_N`` the whole plant's weight."""

    x: np.ndarray
    tau: np.ndarray
    obs: Any
    estimate_error: np.ndarray | None
    mass_kg: float
    weight_N: float


def loops(cfg: Config, dt: float) -> tuple[LoopSpec, LoopSpec]:
    """The ideal loop and the realistic one (``experiment.realistic_loop``'s delay, motor time constant and
    encoder noise, the IMU noise of ``[contact_design]``)."""
    cd = cfg.contact_design
    ideal = LoopSpec("ideal", 0, 1.0, estimated.noiseless())
    real = common.realistic(cfg) if cfg.experiment.realistic_loop else cfg
    tc = real.actuation.time_constant_s if real.actuation.model == "motor" else 0.0
    noise = real.sensing.noise_std_deg if real.sensing.model != "ideal" else 0.0
    sensors = estimated.Sensors(
        jnp.deg2rad(noise), jnp.deg2rad(cd.imu_pitch_noise_deg), jnp.deg2rad(cd.imu_rate_noise_deg_s)
    )
    a = float(lqg.lag_coefficient(dt, tc)) if tc > 0 else 1.0
    return ideal, LoopSpec("realistic", int(real.loop.delay_samples), a, sensors)


def design(
    sim: ContactSimulator,
    model: mjx.Model,
    nominal: contact_nominal.Nominal,
    A: Any,
    B: Any,
    cfg: Config,
    spec: LoopSpec,
) -> lqg_law.LQGParams:
    """The LQG law about the nominal for the loop ``spec`` (weights of ``[contact_design]``)."""
    cd = cfg.contact_design
    nq, nx = model.nq, nominal.X.shape[1]
    jq, base = np.asarray(sim.joints.qpos), np.asarray(sim.contacts.base)  # type: ignore[union-attr]
    q = np.zeros(lqg.augmented_size(nx, 6, spec.delay))
    q[nq:nx] = cd.velocity_weight
    q[jq] = cd.joint_weight_per_rad2
    q[base[2]] = cd.pitch_weight_per_rad2
    W = np.zeros((nx, nx))
    W[np.arange(nq, nx), np.arange(nq, nx)] = (cd.accel_noise_rad_s2 * sim.dt) ** 2
    prior = PRIOR_STD**2 * jnp.eye(nx)
    return lqg_law.design(
        jnp.asarray(A),
        jnp.asarray(B),
        jnp.asarray(nominal.X),
        jnp.asarray(nominal.U),
        delay=spec.delay,
        a=jnp.asarray(spec.a),
        Q=jnp.diag(jnp.asarray(q)),
        R=cd.torque_weight_per_N2m2 * jnp.eye(6),
        C=jnp.asarray(estimated.measurement_matrix(sim, model)),
        W=jnp.asarray(W),
        V=estimated.measurement_covariance(spec.sensors, KALMAN_BASE_STD_M),
        P0=prior,
    )


@functools.partial(jax.jit, static_argnames=("sim",))
def _start(model: mjx.Model, q: Any, qd: Any, *, sim: ContactSimulator) -> mjx.Data:
    """The seated start at joint angles ``q`` (rad) and velocities ``qd`` (one compile per simulator)."""
    return sim.init(model, q, qd)


@functools.partial(jax.jit, static_argnames=("sim", "delay"))
def _estimated(
    model: mjx.Model,
    law: lqg_law.LQGParams,
    start: mjx.Data,
    limit: Any,
    a: Any,
    sensors: estimated.Sensors,
    key: Any,
    *,
    sim: ContactSimulator,
    delay: int,
) -> estimated.Records:
    return estimated.rollout(sim, model, law, start, tau_limit=limit, delay=delay, a=a, sensors=sensors, key=key)


def run_lqg(
    scn: scenario.Scenario,
    law: lqg_law.LQGParams,
    nominal: contact_nominal.Nominal,
    spec: LoopSpec,
    seed: int,
    mass_kg: float,
) -> Run:
    """The law in loop ``spec`` on the scenario's wearer with body mass ``mass_kg`` (noise seed ``seed``),
    from the nominal's seated start."""
    sim = scn.contact_sim
    assert isinstance(sim, ContactSimulator)
    wearer = dataclasses.replace(scn.config.wearer, body_mass_kg=mass_kg)
    pp = scenario.wearer_params(scn.plant, wearer)
    model = sim.prepare(pp)
    qt, qdt = jnp.asarray(nominal.q_target[0]), jnp.asarray(nominal.qd_target[0])
    start = _start(model, qt, qdt, sim=sim)
    rec = _estimated(
        model,
        law,
        start,
        pp.torque_limit,
        jnp.asarray(spec.a),
        spec.sensors,
        jax.random.key(seed),
        sim=sim,
        delay=spec.delay,
    )
    rec = jax.tree.map(np.asarray, rec)
    return Run(rec.x, rec.tau, rec.obs, rec.estimate_error, mass_kg, float(contact_outcomes.weight(sim, pp)))


def welded_designs(scn: scenario.Scenario) -> dict[str, tuple[Any, Any]]:
    """The paper's Table 3 presets (designed on the welded plant) on the scenario's contact plant:
    per controller, its rollout and contact observations (numpy)."""
    p = scn.presets
    lqr = linearize.design_lqr(scn.linearization(), *p.lqr_weights)
    ev = alpha.evaluator(scn)
    ctrls = {
        "PID (welded)": tuning.as_hybrid(0.0, p.pid, lqr),
        "LQR (welded)": tuning.as_hybrid(1.0, p.pid, lqr),
        f"Hybrid {p.alpha:g} (welded)": tuning.as_hybrid(p.alpha, p.hybrid_pid, lqr),
    }
    return {name: alpha_contact.observe(scn, ev, params) for name, params in ctrls.items()}


def metrics(
    sim: ContactSimulator, run: Run, nominal: contact_nominal.Nominal, q_moco: np.ndarray, limit: np.ndarray
) -> dict[str, Any]:
    """A rollout's outcomes (:func:`sts_jax.loop.contact_outcomes.summary`) and its tracking, saturation and
    estimate figures (angles in deg)."""
    n = run.x.shape[0]
    t = np.arange(n) * sim.dt
    out = contact_outcomes.summary(t, run.obs, run.weight_N, False)
    motion = contact_nominal.motion_samples(n)
    if np.isfinite(out["fall_s"]):  # scored up to the fall: a fallen body's angles are not tracking
        motion = min(motion, max(1, int(round(out["fall_s"] / sim.dt))))
    jq, sign = np.asarray(sim.joints.qpos), np.asarray(sim.joints.sign)
    q = run.x[:, jq] * sign
    row = {
        "stood": out["stood"],
        "fell": out["fell"],
        "fall_s": out["fall_s"],
        "seat_off_s": out["seat_off_s"],
        "min_com_margin_m": out["min_com_margin_m"],
        "rmse_vs_nominal_deg": _rmse_deg(q[:motion], nominal.X[:motion, jq] * sign),
        "rmse_vs_moco_deg": _rmse_deg(q[:motion], q_moco[:motion]),
        "saturated_share": float(np.mean(np.abs(run.tau) >= limit - 1e-9)),
        "peak_torque_over_limit": float(np.max(np.abs(run.tau) / limit)),
    }
    if run.estimate_error is not None:
        err = run.estimate_error[:motion, jq]
        row["joint_estimate_rms_deg"] = float(np.rad2deg(np.sqrt(np.mean(err**2))))
    return row


def horizon(scn: scenario.Scenario, seconds: float) -> scenario.Scenario:
    """``scn`` with its trajectory cut to its first ``seconds`` (s; ``inf``: unchanged)."""
    traj = scn.trajectory
    t = np.asarray(traj.t)
    n = len(t)
    keep = n if not np.isfinite(seconds) else min(n, int(round(seconds / float(t[1] - t[0]))))
    if keep == n:
        return scn
    cut = jax.tree.map(lambda a: a[:keep] if np.ndim(a) >= 1 and np.shape(a)[0] == n else a, traj)
    return dataclasses.replace(scn, trajectory=cut)


def _rmse_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.rad2deg(np.sqrt(np.mean((a - b) ** 2))))


class Designed(NamedTuple):
    """The design pipeline's products (steps 1-3 of the module docstring) for a scenario's nominal wearer.

    Attributes:
        sim: The contact simulator.
        model: Its ``mjx.Model`` for the nominal wearer.
        limit: Torque limits, N m, (6,) (numpy).
        q_moco: The Moco reference's joint angles, rad, (N, 6) (numpy).
        weight_N: The whole plant's weight, N.
        plan: The seat-consistent re-plan.
        knots: The search's knots.
        nominal: The search's best rollout.
        start: The nominal's seated start (physics state).
        specs: The ideal and the realistic loop.
        laws: The LQG law designed for each loop, by loop name.
    """

    sim: ContactSimulator
    model: mjx.Model
    limit: np.ndarray
    q_moco: np.ndarray
    weight_N: Any
    plan: contact_nominal.Plan
    knots: contact_nominal.Knots
    nominal: contact_nominal.Nominal
    start: mjx.Data
    specs: tuple[LoopSpec, LoopSpec]
    laws: dict[str, lqg_law.LQGParams]


def designed(
    scn: scenario.Scenario,
    progress: tuning.ProgressFn = tuning.no_progress,
    clock: Clock | None = None,
    offsets_deg: Any = None,
    gains: tuple[Any, Any] | None = None,
) -> Designed:
    """Re-plan, shooting search, linearisation and the two LQG designs for ``scn``'s wearer (its config's
    ``[contact_design]``); ``clock`` (if given) marks each stage. With ``offsets_deg`` (the knots' offsets a
    search found, deg) the search is skipped and the nominal is the PD's rollout with them, with the PD's
    stiffness and damping per joint ``gains`` (N m/rad, N m s/rad, (6,) each; default the config's)."""
    cfg = scn.config
    cd = cfg.contact_design
    clock = clock or Clock()
    sim = scn.contact_sim
    assert isinstance(sim, ContactSimulator)
    model = sim.prepare(scn.plant_params)
    limit = np.asarray(scn.plant_params.torque_limit)
    traj = scn.trajectory
    q_moco = np.asarray(traj.q)
    t = np.asarray(traj.t)
    weight = contact_outcomes.weight(sim, scn.plant_params)

    replanned = contact_nominal.replan(
        sim,
        model,
        traj.q,
        traj.t,
        seat_allowance_m=cd.seat_allowance_m,
        margin_m=cd.replan_margin_m,
        smoothing_s=cd.smoothing_s,
    )
    clock.mark("replan_s")
    t_end = len(t) * sim.dt
    free = [k for k in cd.free_knots_s if k < t_end]
    knots = contact_nominal.Knots(np.array([0.0, cd.hold_until_s, *free, max(t_end, free[-1] + sim.dt)]))
    if offsets_deg is not None:
        nominal = contact_nominal.nominal_of(
            sim,
            model,
            replanned,
            knots,
            offsets_deg,
            kp=cd.kp_Nm_per_rad if gains is None else gains[0],
            kd=cd.kd_Nms_per_rad if gains is None else gains[1],
            limit=jnp.asarray(limit),
        )
    else:
        nominal = contact_nominal.search(
            sim,
            model,
            replanned,
            q_moco,
            knots,
            kp=cd.kp_Nm_per_rad,
            kd=cd.kd_Nms_per_rad,
            limit=jnp.asarray(limit),
            weight_N=weight,
            generations=cd.generations,
            population=cd.population,
            std_deg=cd.std_deg,
            margin_goal_m=cd.margin_goal_m,
            margin_penalty=cd.margin_penalty_per_m,
            foot_penalty=cd.seated_foot_penalty,
            seed=cfg.run.seed,
            progress=progress,
        )
    clock.mark("nominal_search_s")

    progress("linearising along the nominal", 0, 1)
    start = _start(model, jnp.asarray(nominal.q_target[0]), jnp.asarray(nominal.qd_target[0]), sim=sim)
    A, B = jax.jit(sim.linearize_along)(
        model, start, jnp.asarray(nominal.X), jnp.asarray(nominal.warmstart), jnp.asarray(nominal.U)
    )
    progress("linearising along the nominal", 1, 1)
    clock.mark("linearise_s")

    specs = loops(cfg, sim.dt)
    laws = {s.name: design(sim, model, nominal, A, B, cfg, s) for s in specs}
    clock.mark("design_s")

    return Designed(sim, model, limit, q_moco, weight, replanned, knots, nominal, start, specs, laws)


def run(
    cfg: Config,
    config_path: Path,
    progress: tuning.ProgressFn = tuning.no_progress,
    quick: bool = False,
    plan: Any = None,
) -> Output:
    """Run the study (see the module docstring); returns its summary and files (``plan`` is not used)."""
    del plan
    if not cfg.scenario.contact:
        raise ValueError("the contact_design study needs the contact plant: set [scenario] contact = true")
    clock = Clock()
    cd = cfg.contact_design
    scn = horizon(scenario.build(cfg), cd.horizon_s)
    got = designed(scn, progress, clock)
    sim, model, limit, q_moco, weight = got.sim, got.model, got.limit, got.q_moco, got.weight_N
    replanned, knots, nominal, start, specs, laws = got.plan, got.knots, got.nominal, got.start, got.specs, got.laws

    mass = cfg.wearer.body_mass_kg
    ideal, real = specs
    jobs: list[tuple[str, LoopSpec, int, float]] = [("ideal", ideal, 0, mass)]
    jobs += [("realistic", real, seed, mass) for seed in range(cd.seeds)]
    jobs += [(f"ideal, {m:g} kg", ideal, 0, m) for m in cd.mismatch_body_mass_kg]
    jobs += [(f"realistic, {m:g} kg", real, 0, m) for m in cd.mismatch_body_mass_kg]
    lqg_runs: dict[str, Run] = {}
    rows: list[dict[str, Any]] = []
    for i, (loop_name, spec, seed, m) in enumerate(jobs):
        progress("LQG rollouts", i, len(jobs))
        r = run_lqg(scn, laws[spec.name], nominal, spec, cfg.run.seed + seed, m)
        key = loop_name if loop_name != "realistic" else f"realistic, seed {seed}"
        lqg_runs[key] = r
        rows.append(
            {"controller": "Contact LQG", "loop": key, "body_mass_kg": m, **metrics(sim, r, nominal, q_moco, limit)}
        )
    progress("LQG rollouts", len(jobs), len(jobs))
    clock.mark("lqg_rollouts_s")

    welded = welded_designs(scn)
    welded_runs: dict[str, Run] = {}
    for name, (roll, obs) in welded.items():
        x = report.welded_states(sim, model, roll, obs)
        welded_runs[name] = Run(x, np.asarray(roll.tau), obs, None, mass, float(weight))
        rows.append(
            {
                "controller": name,
                "loop": "ideal",
                "body_mass_kg": mass,
                **metrics(sim, welded_runs[name], nominal, q_moco, limit),
            }
        )
    clock.mark("welded_rollouts_s")

    summary = common.header(cfg, config_path, quick)
    summary.update(
        report.summary_fields(sim, cfg, replanned, nominal, knots, q_moco, limit, specs, laws, rows, float(weight))
    )
    files = report.files(sim, scn, model, nominal, q_moco, lqg_runs, welded_runs, laws, rows, summary, start)
    summary["wall_time_s"] = clock.wall_times()
    summary["stage_times_s"] = clock.stage_times()
    return Output(summary, files)
