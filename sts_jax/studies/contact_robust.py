"""Experiment ``contact_robust``: one law for a population of wearers on the contact plant, judged on
held-out wearers.

1. **The nominal design** (:func:`sts_jax.studies.contact_design.designed`): the re-plan, the shooting
   search, the contact LQG for the ideal and the realistic loop, as ``contact_design`` makes them.
2. **Robust search** (:mod:`sts_jax.tuning.contact_robust`): the PD part of the blend (the knots' target
   offsets, a gain factor per joint type, the share of the mass-and-stature-scaled nominal torque fed
   forward) searched by CMA-ES over the training members, per loop of ``search_loops``: the share of them
   that fall first, then the CVaR of their scores.
3. **The paper's question on a plant that can fall**: the blend ``alpha c_LQG + (1 - alpha) PD`` of the
   contact LQG with the robust PD on ``alpha_grid``, on the training members (alpha*: the most standing,
   then the lowest CVaR) and on the nominal wearer.
4. **Held-out judgement**: every controller on the ``[ensemble]`` test members (wearers only: the loop is the
   study's ideal or realistic one, each member with its own noise seed) and on the nominal wearer: stand
   rate, seat-off, smallest CoM margin after seat-off, torque at the limits, joint RMSE against the targets
   and against Moco; the paper's Table 3 presets (designed on the welded plant) on the same wearers in the
   ideal loop. Each test member's **torque headroom**: the welded plant's inverse dynamics of the re-planned
   motion for that body after the nominal's seat-off (the feet carry the body there) against the limits; a
   member whose motion needs more than the limits is reported as such and the stand rates are given over all
   members and over those that fit.

Files: ``tables.md``, ``members.csv`` (every test member's body, headroom and outcome per controller) and
``contact_robust.png`` (stand rates and who fell, by body mass and stature).
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sts_jax import scenario
from sts_jax.config.loader import Config
from sts_jax.controllers import linearize
from sts_jax.report.clock import Clock
from sts_jax.studies import alpha, alpha_contact, common, contact_design
from sts_jax.studies import contact_robust_report as report
from sts_jax.studies.contract import Output
from sts_jax.tuning import contact_nominal, ensemble, gradient_check
from sts_jax.tuning import contact_robust as robust
from sts_jax.tuning import evaluator as tuning


class Bench:
    """The compiled per-member evaluation of one loop: ``(theta, alpha, members) -> Outcome`` per member,
    and the search's batch ``thetas (P, D) -> (objective, stand rate)`` over the training members."""

    def __init__(self, got: contact_design.Designed, spec: contact_design.LoopSpec, scn: scenario.Scenario) -> None:
        self.got, self.spec = got, spec
        cfg = scn.config
        self.kp, self.kd = cfg.contact_design.kp_Nm_per_rad, cfg.contact_design.kd_Nms_per_rad
        self.m0, self.h0 = cfg.wearer.body_mass_kg, cfg.wearer.height_m
        self.motion = contact_nominal.motion_samples(got.nominal.X.shape[0])
        self._members = jax.jit(jax.vmap(self._one, in_axes=(None, None, 0, 0, 0, 0)))
        self._designed: Any = None

    def _one(self, theta: Any, alpha: Any, params: Any, mass: Any, height: Any, key: Any) -> robust.Outcome:
        got = self.got
        return self._designed_one(
            got.laws[self.spec.name], got.model, got.plan, self.m0, self.h0, theta, alpha, params, mass, height, key
        )

    def _designed_one(
        self,
        law: Any,
        design_model: Any,
        plan: contact_nominal.Plan,
        m0: Any,
        h0: Any,
        theta: Any,
        alpha: Any,
        params: Any,
        mass: Any,
        height: Any,
        key: Any,
    ) -> robust.Outcome:
        """One member's outcome under the blend of ``law`` (designed on ``design_model``, for a wearer of
        body mass ``m0`` kg and stature ``h0`` m) with the PD of ``theta`` about ``plan``."""
        got, spec = self.got, self.spec
        sim = got.sim
        model = sim.prepare(params)
        pd = robust.pd_part(
            robust.unpack(theta, got.knots),
            plan,
            got.knots,
            law.U,
            self.kp,
            self.kd,
            robust.mass_stature_scale(mass, height, m0, h0),
            sim.dt,
        )
        start = sim.init(model, pd.q_target[0], pd.qd_target[0])
        rec = robust.rollout(
            sim,
            model,
            robust.member_law(sim, design_model, model, law),
            pd,
            alpha,
            start,
            tau_limit=params.torque_limit,
            delay=spec.delay,
            a=jnp.asarray(spec.a),
            sensors=spec.sensors,
            key=key,
        )
        return robust.outcome(
            rec, sim, sim.weight(model), params.torque_limit, pd.q_target, jnp.asarray(got.q_moco), self.motion
        )

    def designed_members(
        self,
        design: contact_design.Designed,
        wearer: tuple[float, float],
        theta: Any,
        alpha: float,
        members: Members,
    ) -> dict[str, np.ndarray]:
        """Every member's outcome (numpy, leading axis N) under another design of the same shapes (a
        per-wearer one: its law for this loop, its model and re-plan, made for ``wearer`` = (body mass kg,
        stature m)), one compile for every such design."""
        if self._designed is None:
            self._designed = jax.jit(jax.vmap(self._designed_one, in_axes=(None,) * 7 + (0,) * 4))
        plan = contact_nominal.Plan(design.plan.q, design.plan.qd, design.plan.seat_gap_m, design.plan.heel_margin_m)
        out = self._designed(
            design.laws[self.spec.name],
            design.model,
            jax.tree.map(jnp.asarray, plan),
            jnp.asarray(wearer[0]),
            jnp.asarray(wearer[1]),
            jnp.asarray(theta),
            jnp.asarray(alpha),
            *members.args,
        )
        return {k: np.asarray(v) for k, v in out._asdict().items()}

    def members(self, theta: Any, alpha: float, members: Members) -> dict[str, np.ndarray]:
        """Every member's outcome (numpy, leading axis N)."""
        out = self._members(jnp.asarray(theta), jnp.asarray(alpha), *members.args)
        return {k: np.asarray(v) for k, v in out._asdict().items()}

    def objective(self, members: Members, level: float) -> Any:
        """The search's jitted batch over candidates (:func:`sts_jax.tuning.contact_robust.risk`)."""

        def one(theta: Any) -> tuple[Any, Any]:
            out = jax.vmap(self._one, in_axes=(None, None, 0, 0, 0, 0))(theta, 0.0, *members.args)
            return robust.risk(out.stood, out.score, level), jnp.mean(out.stood)

        return jax.jit(jax.vmap(one))

    def alpha_gradient(self, theta: Any, alpha: float, member: Members) -> dict[str, Any]:
        """dJ/dalpha of one wearer's J(alpha) = joint RMSE against Moco (deg) + 10 if they fell, by forward
        mode against central differences (:func:`sts_jax.tuning.gradient_check.check_gradient`)."""
        args = member.args

        @jax.jit
        def J(a: Any) -> Any:
            out = self._one(jnp.asarray(theta), a[0], *(jax.tree.map(lambda x: x[0], v) for v in args))
            return out.rmse_vs_moco_deg + 10.0 * out.fell

        return alpha_contact.gradient_row(alpha, gradient_check.check_gradient(J, jnp.asarray([alpha]), mode="forward"))


class Members:
    """Wearers to roll out: stacked plant parameters, body mass (kg), stature (m) and noise keys."""

    def __init__(self, params: Any, mass: Any, height: Any, keys: Any) -> None:
        self.params, self.mass, self.height, self.keys = params, np.asarray(mass), np.asarray(height), keys

    @property
    def args(self) -> tuple[Any, ...]:
        return self.params, jnp.asarray(self.mass), jnp.asarray(self.height), self.keys

    @property
    def size(self) -> int:
        return int(self.mass.shape[0])

    def take(self, idx: Any) -> Members:
        """The members at the indices ``idx`` (an integer array; repeats allowed)."""
        idx = np.asarray(idx)
        return Members(jax.tree.map(lambda x: x[idx], self.params), self.mass[idx], self.height[idx], self.keys[idx])

    def __add__(self, other: Members) -> Members:
        params = jax.tree.map(lambda a, b: jnp.concatenate([a, b]), self.params, other.params)
        keys = jnp.concatenate([self.keys, other.keys])
        return Members(params, np.r_[self.mass, other.mass], np.r_[self.height, other.height], keys)

    @classmethod
    def of(cls, ens: ensemble.Ensemble, n: int | None = None) -> Members:
        """The first ``n`` (default all) wearers of an ensemble, with its members' noise keys."""
        n = ens.size if n is None else min(n, ens.size)
        w = ens.wearers
        return cls(jax.tree.map(lambda x: x[:n], w.params), w.body_mass_kg[:n], w.height_m[:n], ens.keys[:n])

    @classmethod
    def nominal(cls, scn: scenario.Scenario) -> Members:
        """The scenario's own wearer (seed ``run.seed``)."""
        w = scn.config.wearer
        keys = jax.random.key(scn.config.run.seed)[None]
        return cls(tuning.broadcast(scn.plant_params, 1), [w.body_mass_kg], [w.height_m], keys)


def headroom(scn: scenario.Scenario, got: contact_design.Designed, members: Members, from_s: float) -> np.ndarray:
    """Each member's peak torque need over its limit, per joint (N, 6): the welded plant's inverse dynamics
    of the re-planned motion for that body from ``from_s`` (s; the nominal's seat-off) to the end of the
    motion, over the torque limits (above 1: no controller can follow the motion within the limits)."""
    dt = got.sim.dt
    n = got.plan.q.shape[0]
    lo, hi = int(round(from_s / dt)), contact_nominal.motion_samples(n)
    q, qd = jnp.asarray(got.plan.q[lo:hi]), jnp.asarray(got.plan.qd[lo:hi])
    qdd = jnp.asarray(np.gradient(got.plan.qd, dt, axis=0)[lo:hi])
    need = _need(scn.sim, members.params, q, qd, qdd)
    return np.asarray(need)


@functools.partial(jax.jit, static_argnums=0)
def _need(sim: Any, params: Any, q: Any, qd: Any, qdd: Any) -> Any:
    def one(p: Any) -> Any:
        tau = linearize.inverse_dynamics(sim, p, q, qd, qdd)
        return jnp.max(jnp.abs(tau), axis=0) / p.torque_limit

    return jax.vmap(one)(params)


def wearer_scenario(scn: scenario.Scenario, body_mass_kg: float, height_m: float) -> scenario.Scenario:
    """``scn`` for a wearer known by body mass (kg) and stature (m) alone, as a clinic knows one: the
    package's segment proportions, the config's other ``[wearer]`` keys."""
    w = dataclasses.replace(scn.config.wearer, body_mass_kg=float(body_mass_kg), height_m=float(height_m))
    cfg = dataclasses.replace(scn.config, wearer=w)
    return dataclasses.replace(scn, config=cfg, plant_params=scenario.wearer_params(scn.plant, w))


def per_wearer(
    scn: scenario.Scenario, knots: contact_nominal.Knots, theta: Any, body_mass_kg: float, height_m: float
) -> contact_design.Designed:
    """The design re-made for one wearer from their mass and stature: ``contact_design``'s pipeline on
    :func:`wearer_scenario` (the reference re-planned for that body), its nominal the PD of design vector
    ``theta`` (the knots' offsets and gain factors; no search) about that re-plan, and both LQG laws
    redesigned along it. The PD of ``theta`` must have no feed-forward (the shooting PD has none)."""
    d = robust.unpack(jnp.asarray(theta), knots)
    if float(d.feedforward) != 0.0:
        raise ValueError(f"per_wearer: the design's feed-forward share is {float(d.feedforward):g}, not 0")
    g = np.tile(np.exp(np.asarray(d.log_gain)), 2)
    cd = scn.config.contact_design
    w = wearer_scenario(scn, body_mass_kg, height_m)
    return contact_design.designed(
        w, offsets_deg=np.asarray(d.offsets_deg), gains=(cd.kp_Nm_per_rad * g, cd.kd_Nms_per_rad * g)
    )


def welded_rows(scn: scenario.Scenario, test: ensemble.Ensemble) -> dict[str, np.ndarray]:
    """The paper's Table 3 presets on the test wearers in the ideal loop: per controller, who stood (not
    fallen by the contact criteria or the welded one)."""
    n = test.size
    ideal = ensemble.build(scn, test.wearers, np.zeros(n, int), np.zeros(n), np.zeros(n), test.keys, test.seed)
    p = scn.presets
    lqr = linearize.design_lqr(scn.linearization(), *p.lqr_weights)
    ev = alpha.evaluator(scn)
    ctrls = {
        "PID (welded)": tuning.as_hybrid(0.0, p.pid, lqr),
        "LQR (welded)": tuning.as_hybrid(1.0, p.pid, lqr),
        f"Hybrid {p.alpha:g} (welded)": tuning.as_hybrid(p.alpha, p.hybrid_pid, lqr),
    }
    return {name: ~ensemble.evaluate(ev, ideal, params).diverged for name, params in ctrls.items()}


def best_alpha(grid: list[float], rows: list[dict[str, Any]]) -> float:
    """alpha* of a grid: the most training members standing, then the lowest objective."""
    i = min(range(len(grid)), key=lambda j: (-rows[j]["stand_rate"], rows[j]["objective"]))
    return grid[i]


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
        raise ValueError("the contact_robust study needs the contact plant: set [scenario] contact = true")
    clock = Clock()
    cr = cfg.contact_robust
    scn = contact_design.horizon(scenario.build(cfg), cfg.contact_design.horizon_s)
    got = contact_design.designed(scn, progress, clock)
    train = Members.of(common.training(scn), cr.train_members)
    test_ens = common.held_out(scn)
    test, nominal = Members.of(test_ens), Members.nominal(scn)
    everyone = nominal + train + test  # one batch shape: one compile per loop for every evaluation
    parts = np.cumsum([0, 1, train.size, test.size])

    def split(out: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], ...]:
        return tuple({k: v[a:b] for k, v in out.items()} for a, b in zip(parts[:-1], parts[1:]))

    benches = {s.name: Bench(got, s, scn) for s in got.specs}
    theta_nominal = np.asarray(
        robust.pack(robust.Design(jnp.asarray(got.nominal.theta_deg), jnp.zeros(robust.GAIN_TYPES), jnp.asarray(0.0)))
    )
    clock.mark("setup_s")

    found: dict[str, robust.Found] = {}
    for name in cr.search_loops:
        found[name] = robust.search(
            benches[name].objective(train, cr.cvar_level),
            jnp.asarray(theta_nominal),
            robust.scales(got.knots, cr.std_deg, cr.std_log_gain, cr.std_feedforward),
            generations=cr.generations,
            population=cr.population,
            seed=cfg.run.seed,
            progress=progress,
            stage=f"robust search ({name} loop)",
        )
    clock.mark("robust_search_s")

    alpha_rows: dict[str, list[dict[str, Any]]] = {}
    alpha_star: dict[str, float] = {}
    gradients: dict[str, dict[str, Any]] = {}
    grid = [float(a) for a in cr.alpha_grid]
    for name, f in found.items():
        rows = []
        for i, a in enumerate(grid):
            progress(f"alpha grid ({name} loop)", i, len(grid))
            nm, tr, _ = split(benches[name].members(f.theta, a, everyone))
            rows.append(
                {
                    "alpha": a,
                    "stand_rate": float(np.mean(tr["stood"])),
                    "objective": float(robust.risk(jnp.asarray(tr["stood"]), jnp.asarray(tr["score"]), cr.cvar_level)),
                    "nominal_stood": bool(nm["stood"][0]),
                    "nominal_rmse_vs_moco_deg": float(nm["rmse_vs_moco_deg"][0]),
                }
            )
        progress(f"alpha grid ({name} loop)", len(grid), len(grid))
        alpha_rows[name], alpha_star[name] = rows, best_alpha(grid, rows)
        at = float(np.clip(alpha_star[name], 0.05, 0.95))  # inside the blend, where a slope is defined
        gradients[name] = benches[name].alpha_gradient(f.theta, at, nominal)
    clock.mark("alpha_grid_s")

    controllers: dict[str, tuple[str, np.ndarray, float]] = {}
    for spec in got.specs:
        controllers[f"Contact LQG ({spec.name})"] = (spec.name, theta_nominal, 1.0)
        controllers[f"Contact PD, nominal search ({spec.name})"] = (spec.name, theta_nominal, 0.0)
        if spec.name in found:
            controllers[f"Robust PD ({spec.name})"] = (spec.name, found[spec.name].theta, 0.0)
            a = alpha_star[spec.name]
            if 0.0 < a < 1.0:
                controllers[f"Hybrid alpha* {a:g} ({spec.name})"] = (spec.name, found[spec.name].theta, a)
    outcomes: dict[str, dict[str, np.ndarray]] = {}
    nominal_rows: dict[str, dict[str, Any]] = {}
    for i, (label, (loop, theta, a)) in enumerate(controllers.items()):
        progress("held-out members", i, len(controllers))
        nm, _, outcomes[label] = split(benches[loop].members(theta, a, everyone))
        nominal_rows[label] = {k: v[0].item() for k, v in nm.items()}
    progress("held-out members", len(controllers), len(controllers))
    clock.mark("held_out_s")

    seat_off = nominal_rows["Contact PD, nominal search (ideal)"]["seat_off_s"]
    need = headroom(scn, got, test, seat_off if np.isfinite(seat_off) else 0.0)
    welded = welded_rows(scn, test_ens)
    clock.mark("headroom_and_welded_s")

    summary = common.header(cfg, config_path, quick)
    summary.update(
        report.summary_fields(
            cfg,
            got.knots,
            theta_nominal,
            test,
            need,
            seat_off,
            controllers,
            outcomes,
            nominal_rows,
            welded,
            found,
            alpha_rows,
            alpha_star,
            gradients,
        )
    )
    files = report.files(summary, test, need, outcomes, welded)
    summary["wall_time_s"] = clock.wall_times()
    summary["stage_times_s"] = clock.stage_times()
    return Output(summary, files)
