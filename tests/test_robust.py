"""Population-robust tuning: the seeded population, the risk measures, the one-member population against the
single-wearer rollout, and CVaR tuning against nominal tuning on the tail of one seeded population."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers.pid_lqr import hybrid
from sts_jax.loop.rollout import Trajectory
from sts_jax.plant import model
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning import gain_space, population, risk
from sts_jax.tuning import robust_descent as robust_tuning

W1, W2 = 1.0, 1.0e-6
N_SHORT = 1200  # 1.2 s of the sit-to-stand: the wearer is lifted off the seat under full load


def _cfg(**wearer) -> config.Config:
    cfg = config.load(config.Path(__file__).resolve().parent.parent / "tuning" / "robust.toml")
    return dataclasses.replace(cfg, wearer=dataclasses.replace(cfg.wearer, **wearer))


def _short(scn: scenario.Scenario, n: int = N_SHORT) -> scenario.Scenario:
    f = scn.trajectory
    tau = None if f.tau_wearer is None else f.tau_wearer[:n]
    ref = dataclasses.replace(
        scn.reference, t=scn.reference.t[:n], q=scn.reference.q[:n], qd=scn.reference.qd[:n], qdd=scn.reference.qdd[:n]
    )
    return dataclasses.replace(
        scn, reference=ref, trajectory=Trajectory(f.t[:n], f.q[:n], f.qd[:n], f.t_motion_end, tau)
    )


@pytest.fixture(scope="module")
def scn():
    return _short(scenario.build(_cfg()))


def _base(scn):
    p = scn.presets
    return gain_space.make_base(p.hybrid_pid, p.lqr_weights, p.alpha, scn.linearization())


# ---- sampling -------------------------------------------------------------------------------------------


def test_sampling_is_seeded_and_within_ranges(scn):
    spec = dataclasses.replace(scn.config.population, size=200)
    a = population.sample(scn.plant, spec, jax.random.key(3))
    b = population.sample(scn.plant, spec, jax.random.key(3))
    c = population.sample(scn.plant, spec, jax.random.key(4))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    assert not np.allclose(a.body_mass_kg, c.body_mass_kg)
    for values, (lo, hi) in (
        (a.body_mass_kg, spec.body_mass_kg),
        (a.height_m, spec.height_m),
        (a.asymmetry, (-spec.asymmetry, spec.asymmetry)),
        (a.effort_fraction, spec.effort_fraction),
    ):
        v = np.asarray(values)
        assert v.shape == (200,) and v.min() >= lo and v.max() <= hi
        assert v.max() - v.min() > 0.8 * (hi - lo)  # the draws fill the range, not one corner of it
    np.testing.assert_allclose(a.params.body_mass, a.body_mass_kg)
    np.testing.assert_allclose(a.params.height_scale * 1.75, a.height_m)
    np.testing.assert_allclose(a.params.side_mass_scale, np.c_[1 + a.asymmetry / 2, 1 - a.asymmetry / 2])
    # Independent draws: mass and stature are not correlated by construction.
    assert abs(np.corrcoef(a.body_mass_kg, a.height_m)[0, 1]) < 0.2


def test_asymmetry_preserves_total_mass_and_shifts_it_between_sides(scn):
    plant = scn.plant
    sym = population.members(scn.plant_params, [60.0, 95.0], [1.6, 1.9], [0.0, 0.0], [0.0, 0.0])
    asym = population.members(scn.plant_params, [60.0, 95.0], [1.6, 1.9], [0.2, -0.15], [0.0, 0.0])
    mass, wearer, seg, side = plant.all_parts
    for i, a in enumerate((0.2, -0.15)):
        p_sym, p_asym = (jax.tree.map(lambda x, i=i: x[i], pop.params) for pop in (sym, asym))
        total_sym, total_asym = float(model.plant_mass(plant, p_sym)), float(model.plant_mass(plant, p_asym))
        assert total_asym == pytest.approx(total_sym, rel=1e-12)

        def side_mass(p, s):
            scale = p.body_mass / plant.nominal_mass * p.segment_mass_scale[seg] * p.side_mass_scale[side]
            return float(np.sum(np.where((wearer > 0) & (side == s), mass * scale, 0.0)))

        half = side_mass(p_sym, 0)
        assert side_mass(p_sym, 1) == pytest.approx(half, rel=1e-12)  # the model's wearer is symmetric
        assert side_mass(p_asym, 0) - side_mass(p_asym, 1) == pytest.approx(a * half, rel=1e-9)


# ---- risk measures --------------------------------------------------------------------------------------


def test_risk_measures_on_known_vectors():
    J = jnp.array([3.0, 1.0, 4.0, 2.0])
    assert float(risk.risk(J, "mean")) == pytest.approx(2.5)
    assert float(risk.risk(J, "worst")) == pytest.approx(4.0)
    assert float(risk.cvar(J, 0.5)) == pytest.approx(3.5)  # mean of the worst two
    assert float(risk.cvar(J, 0.6)) == pytest.approx((4 + 0.6 * 3) / 1.6)  # 1.6 members: 4 and 0.6 of 3
    assert float(risk.cvar(J, 0.0)) == pytest.approx(2.5)  # level 0: the mean
    assert float(risk.cvar(J, 0.9)) == pytest.approx(4.0)  # fewer than one member: the worst
    for kind in risk.RISKS:
        assert float(risk.mixture(J, risk.one_hot(kind), 0.5)) == pytest.approx(float(risk.risk(J, kind, 0.5)))
    with pytest.raises(ValueError, match="level"):
        risk.cvar(J, 1.0)
    with pytest.raises(ValueError, match="unknown risk"):
        risk.risk(J, "median")


def test_cvar_equals_the_rockafellar_uryasev_form_and_has_a_tail_gradient():
    rng = np.random.default_rng(0)
    for n, level in ((10, 0.8), (13, 0.75), (48, 0.9), (7, 0.3)):
        J = rng.exponential(size=n)
        # min_t t + E[(J - t)+] / (1 - level): piecewise linear in t, so the minimum is at a sample value.
        ru = min(t + np.sum(np.maximum(J - t, 0)) / ((1 - level) * n) for t in J)
        assert float(risk.cvar(J, level)) == pytest.approx(ru, rel=1e-12)
    g = np.asarray(jax.grad(lambda x: risk.cvar(x, 0.6))(jnp.array([0.1, 0.5, 0.3, 0.9, 0.2])))
    np.testing.assert_allclose(g, [0, 0.5, 0, 0.5, 0])  # the worst two share it; the rest get nothing


def test_fallen_members_make_the_risks_infinite_never_nan():
    J = jnp.array([0.2, jnp.inf, 0.3, 0.1])
    assert np.isinf(float(risk.risk(J, "mean"))) and np.isinf(float(risk.risk(J, "worst")))
    assert np.isinf(float(risk.cvar(J, 0.5)))
    q = risk.quantiles(J, (0.05, 0.5, 0.95))
    assert not np.isnan(q).any() and q[0] == pytest.approx(0.1) and q[1] == pytest.approx(0.2) and np.isinf(q[2])
    # The tuner's penalised J is finite for a fall, so its risk and gradient are too.
    c = robust_tuning.PopulationCosts(
        np.array([0.2, 0.9, 0.3]), np.array([1e4, 2e3, 1e4]), np.array([False, True, False])
    )
    assert np.isinf(c.J(1.0, 1e-6)[1]) and c.success_rate == pytest.approx(2 / 3)
    pen = c.penalized(1.0, 1e-6, 1.0)
    assert pen[1] == pytest.approx(0.9 + 2e-3 + 1.0) and np.isfinite(pen).all()


def test_the_tuners_answer_is_its_best_kept_iterate():
    # Iterate 2 has the lowest objective but was rolled back (more members fell): it is not the answer.
    path = robust_tuning.RobustPath(
        {"z": np.arange(4.0)},
        np.array([0.5, 0.2, 0.1, 0.3]),
        np.array([0.2, 0.1, 0.3, 0.1]),
        np.array([True, True, False, True]),
    )
    assert path.best_index == 1 and float(path.best_theta["z"]) == 1.0


# ---- population rollouts --------------------------------------------------------------------------------


def test_one_member_population_equals_the_single_wearer_rollout():
    """A population of one 90 kg / 1.85 m wearer who supplies 30 % of the torque, simulated through population
    cases and through the robust objective, against the plain rollout of the scenario built for that wearer."""
    scn1 = _short(scenario.build(_cfg(body_mass_kg=90.0, height_m=1.85, effort_fraction=0.3)))
    base = _base(scn1)
    theta = gain_space.initial_theta(("pid", "alpha"), base)
    ctrl = gain_space.to_params(theta, base)
    single = jax.jit(tuning.Evaluator(scn1, hybrid()).rollout)(ctrl)  # the scenario's own wearer torque
    # The population path gets the wearer only from its members: the scenario it runs on is passive.
    passive = dataclasses.replace(scn1, trajectory=scn1.trajectory._replace(tau_wearer=None))
    ev = tuning.Evaluator(passive, hybrid(), chunk=8)
    nominal = population.members(scn1.plant_params, 75.0, 1.75, 0.0, 0.0)
    one = population.members(jax.tree.map(lambda x: x[0], nominal.params), 90.0, 1.85, 0.0, 0.3)
    members = population.batch(scn1.sim, one, scn1.trajectory, scn1.reference.qdd)
    assert scn1.trajectory.tau_wearer is not None
    np.testing.assert_allclose(members.tau_wearer[0], scn1.trajectory.tau_wearer, rtol=0, atol=1e-10)
    pc = robust_tuning.population_costs(ev, ctrl, members)
    np.testing.assert_allclose(pc.rmse_total, single.rmse_total, rtol=1e-12)
    np.testing.assert_allclose(pc.effort, single.effort, rtol=1e-12)
    assert not pc.diverged[0] and not single.diverged
    path = robust_tuning.tune(
        ev,
        gain_space.to_params,
        theta,
        base,
        members,
        robust_tuning.Objective("cvar", 0.8),
        W1,
        W2,
        0.05,
        1,
        mode="forward",
    )
    J = W1 * float(single.rmse_total) + W2 * float(single.effort)
    assert path.objective[0] == pytest.approx(J, rel=1e-12)


def test_cvar_tuning_improves_the_tail_over_nominal_tuning(scn):
    """Both tuners start from the paper's design with the same budget; on the seeded population the CVaR
    tuner was given, its tail (penalised CVaR_0.75 of J) must end clearly below the nominal tuner's."""
    base = _base(scn)
    theta0 = gain_space.initial_theta(("pid", "alpha"), base)
    spec = dataclasses.replace(scn.config.population, size=8)
    pop = population.sample(scn.plant, spec, jax.random.key(0), scn.plant_params)
    members = population.batch(scn.sim, pop, scn.trajectory, scn.reference.qdd)
    nominal = population.batch(
        scn.sim, population.members(scn.plant_params, 75.0, 1.75, 0.0, 0.0), scn.trajectory, scn.reference.qdd
    )
    ev = tuning.Evaluator(scn, hybrid(), chunk=8)
    level, steps, lr = 0.75, 6, 0.1
    tuned = {}
    for name, (kind, on) in {"nominal": ("mean", nominal), "cvar": ("cvar", members)}.items():
        path = robust_tuning.tune(
            ev,
            gain_space.to_params,
            theta0,
            base,
            on,
            robust_tuning.Objective(kind, level),
            W1,
            W2,
            lr,
            steps,
            mode="forward",
        )
        tuned[name] = gain_space.to_params(jax.tree.map(np.asarray, path.best_theta), base)
    tail = {
        name: float(risk.cvar(robust_tuning.population_costs(ev, c, members).penalized(W1, W2, 1.0), level))
        for name, c in {"base": gain_space.to_params(theta0, base), **tuned}.items()
    }
    assert tail["cvar"] < tail["base"]
    assert tail["cvar"] < tail["nominal"] - 0.01, tail
