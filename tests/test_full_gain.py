"""Full-gain tuning (sts_jax.tuning.search, the full_gain experiment): CMA-ES and gradient agree on a convex toy,
tuning lowers J below the paper presets on the same plant, the gain space reproduces the base design and
keeps every gain positive, and the configs are checked."""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize as L
from sts_jax.controllers.pid_lqr import hybrid
from sts_jax.loop import sensing
from sts_jax.loop.rollout import Trajectory
from sts_jax.studies import full_gain as experiment
from sts_jax.tuning import ensemble, gain_space
from sts_jax.tuning import evaluator as tuning
from sts_jax.tuning import search as fg

TUNING = Path(__file__).resolve().parents[1] / "tuning"
N = 400  # physics steps of the short plant: 0.4 s of the rise, enough for the gains to matter


@pytest.fixture(scope="module")
def short():
    """The cmaes.toml scenario (planar, paper presets, w2 = 1e-6) on its first N steps, and its base design."""
    scn = scenario.build(config.load(TUNING / "cmaes.toml"))
    f = scn.trajectory
    scn = dataclasses.replace(scn, trajectory=Trajectory(f.t[:N], f.q[:N], f.qd[:N], f.t_motion_end))
    return scn, experiment.base_design(scn, 3.0)


# ---- the convex toy: no rollouts --------------------------------------------------------------------------

OPTIMUM = {"log_kp": jnp.array([0.4, -0.8, 1.1]), "logit_alpha": jnp.asarray(0.3)}
CURVATURE = {"log_kp": jnp.array([1.0, 4.0, 0.5]), "logit_alpha": jnp.asarray(2.0)}


def _toy(theta):
    """An anisotropic quadratic in theta-space, minimum 0 at OPTIMUM."""
    return sum(jnp.sum(CURVATURE[k] * (theta[k] - OPTIMUM[k]) ** 2) for k in theta)


def _toy_batch(pop):
    """J of a population; +inf ("diverged") where log_kp[0] > 2.5, a region away from the optimum that the
    spread of the first generations reaches, so the penalty path is exercised."""
    J = np.asarray(jax.vmap(_toy)(pop))
    return np.where(np.asarray(pop["log_kp"][:, 0]) > 2.5, np.inf, J)


def test_cmaes_and_gradient_reach_the_same_optimum_on_a_convex_toy():
    theta0 = {"log_kp": jnp.zeros(3), "logit_alpha": jnp.asarray(0.0)}
    es = fg.cmaes_minimize(_toy_batch, theta0, budget=16 * 60, population_size=16, sigma_init=1.5, seed=3)
    gd = fg.adam_minimize(jax.jit(jax.value_and_grad(_toy)), theta0, learning_rate=0.1, steps=400)
    for k in OPTIMUM:
        np.testing.assert_allclose(np.asarray(es.theta[k]), np.asarray(OPTIMUM[k]), atol=2e-3)
        np.testing.assert_allclose(np.asarray(gd[k]), np.asarray(OPTIMUM[k]), atol=2e-3)
        np.testing.assert_allclose(np.asarray(es.theta[k]), np.asarray(gd[k]), atol=3e-3)
    assert es.J < 1e-5
    assert es.rollouts[-1] == 16 * 60 and np.all(np.diff(es.best_J) <= 0)


def test_ranking_puts_every_diverged_member_last_without_ties():
    J = np.array([0.3, np.inf, 0.1, np.inf, np.inf])
    flat = np.array([[0.0], [1.0], [0.0], [3.0], [2.0]])
    f = fg.ranking_fitness(J, flat, np.zeros(1))
    assert list(np.argsort(f)) == [2, 0, 1, 4, 3]  # finite by J, then diverged by distance from the mean
    assert len(set(f.tolist())) == len(f) and np.isfinite(f).all()


# ---- the gain space -------------------------------------------------------------------------------------


def test_initial_theta_reproduces_the_paper_design(short):
    scn, base = short
    p = scn.presets
    got = gain_space.to_params(gain_space.initial_theta(("pid", "lqr", "alpha"), base), base)
    want = L.design_lqr(scn.linearization(), *p.lqr_weights)
    np.testing.assert_allclose(np.asarray(got.lqr.K), np.asarray(want.K), rtol=1e-10, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(got.lqr.u_op), np.asarray(want.u_op))
    for a, b in zip(got.pid, p.hybrid_pid):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14)
    assert float(got.alpha) == pytest.approx(0.65, abs=1e-12)


def test_every_gain_stays_positive_and_bounded_for_wild_theta(short):
    _, base = short
    rng = np.random.default_rng(0)
    b = float(base.log_bound)
    for scale in (1.0, 30.0, 1e4):
        theta = {
            k: jnp.asarray(scale * rng.standard_normal(3))
            for k in ("log_kp", "log_ki", "log_kd", "log_q11", "log_q22", "log_r")
        }
        theta["logit_alpha"] = jnp.asarray(scale * rng.standard_normal())
        d = gain_space.describe(theta, base)
        for key in ("kp", "ki", "kd", "q11", "q22", "r"):
            v = np.asarray(d[key])
            assert np.all(np.isfinite(v)) and np.all(v > 0), key
        for key in ("kp", "ki", "kd", "q11", "q22", "r"):
            m = np.asarray(d[f"{key}_multiplier"])
            assert np.all(m >= np.exp(-b) * (1 - 1e-12)) and np.all(m <= np.exp(b) * (1 + 1e-12))
        assert 0.0 <= d["alpha"] <= 1.0  # sigmoid; at |z| = 1e4 it rounds to 0 or 1 in float64
        assert np.isfinite(np.asarray(gain_space.to_params(theta, base).lqr.K)).all()
    wild = {"log_kp": jnp.array([50.0, 0.0, -50.0])}
    assert fg.at_log_bound(wild, base) == ["kp[hip]", "kp[ankle]"]
    assert fg.bound_use(wild, base) == pytest.approx(1.0) and fg.bound_use({}, base) == 0.0


def test_quantiser_passes_gradients_straight_through():
    counts = jnp.asarray(16384.0)
    q = jnp.linspace(-1.0, 1.0, 7) + 1e-5
    res = 2 * jnp.pi / 16384.0
    np.testing.assert_array_equal(np.asarray(sensing.quantize(q, counts)), np.asarray(jnp.round(q / res) * res))
    g = jax.grad(lambda x: jnp.sum(sensing.quantize(x, counts)))(q)
    np.testing.assert_array_equal(np.asarray(g), np.ones(7))


# ---- tuning on the plant --------------------------------------------------------------------------------


def test_tuned_J_is_below_the_presets_on_the_same_plant(short):
    scn, base = short
    w1, w2 = scn.weights
    theta0 = gain_space.initial_theta(("pid", "lqr", "alpha"), base)
    ev = tuning.Evaluator(scn, hybrid(), chunk=8)
    preset = float(fg.batch_objective(ev, base, w1, w2)(jax.tree.map(lambda x: x[None], theta0))[0])
    assert np.isfinite(preset)
    grad = fg.tune_gradient(
        tuning.Evaluator(scn, hybrid(), chunk=8, checkpoint=True), base, theta0, w1, w2, budget=6, learning_rate=0.05
    )
    assert grad.best_J[0] == pytest.approx(preset, rel=1e-9)  # the first iterate is the preset
    assert grad.J < 0.97 * preset
    assert list(grad.rollouts) == [1, 2, 3, 4, 5, 6] and np.all(np.diff(grad.wall_s) > 0)
    again = fg.tune_cmaes(ev, base, theta0, w1, w2, budget=24, population_size=8, sigma_init=0.3, seed=1)
    es = fg.tune_cmaes(ev, base, theta0, w1, w2, budget=24, population_size=8, sigma_init=0.3, seed=1)
    assert es.J == again.J and list(es.rollouts) == [8, 16, 24]  # seeded: reproducible
    assert es.J < preset
    for k in theta0:
        np.testing.assert_array_equal(np.asarray(es.theta[k]), np.asarray(again.theta[k]))
    # the re-evaluated answer is the J the tuner reported
    assert float(fg.batch_objective(ev, base, w1, w2)(jax.tree.map(lambda x: x[None], es.theta))[0]) == pytest.approx(
        es.J, rel=1e-8
    )  # batch of 1 vs 8: the CARE differs by ~1e-11


# ---- configs --------------------------------------------------------------------------------------------


def test_ensemble_fitness_is_each_points_training_risk_and_never_picks_more_falls(short):
    scn, base = short
    ens = ensemble.sample(scn, dataclasses.replace(scn.config.ensemble, size=3), 1)
    ev = tuning.Evaluator(scn, hybrid(), chunk=4)
    w1, w2 = scn.weights
    fit = fg.EnsembleFitness(ev, base, ens, w1, w2, 0.5, 1.0)
    theta0 = gain_space.initial_theta(("pid", "alpha"), base, True)
    pts = jax.tree.map(lambda v: jnp.stack([v, v + 0.3]), theta0)
    risks = fit(pts)
    for i in range(2):
        point = jax.tree.map(lambda x, i=i: x[i], pts)
        c = ensemble.evaluate(ev, ens, gain_space.to_params(point, base))
        assert risks[i] == ensemble.training_risk(c, w1, w2, 0.5, 1.0)
    assert [s[1] for s in fit.seen] == list(risks) and risks[0] != risks[1]
    # The answer is the lowest risk among the points that fell no more members than the start.
    fit.seen = [({"x": 0}, 0.5, 1), ({"x": 1}, 0.1, 2), ({"x": 2}, 0.3, 0), ({"x": 3}, 0.4, 1)]
    assert fit.best(start_falls=1)[0] == {"x": 2} and fit.best(start_falls=2)[0] == {"x": 1}
    with pytest.raises(ValueError, match="evaluate the start"):
        fit.best(start_falls=-1)


@pytest.mark.parametrize("name", ["full_gain.toml", "cmaes.toml"])
def test_shipped_configs_load_full_and_quick(name):
    cfg = config.load(TUNING / name)
    assert cfg.experiment.kind == "full_gain" and cfg.experiment.realistic_loop.endswith("realism.toml")
    assert cfg.scenario.backend == "planar" and cfg.weights.w2_per_N2m2s == 1e-6
    quick = config.load(TUNING / name, quick=True)
    assert quick.full_gain.budget_rollouts < cfg.full_gain.budget_rollouts
    assert config.load(TUNING / "cmaes.toml").full_gain.methods == ("cmaes", "gradient")


@pytest.mark.parametrize(
    "section, key",
    [
        ({"methods": ["gradient", "nelder_mead"]}, "full_gain.methods"),
        ({"groups": ["pid", "feedforward"]}, "full_gain.groups"),
        ({"methods": ["cmaes"], "budget_rollouts": 8, "population_size": 16}, "full_gain.budget_rollouts"),
        ({"budget_rollouts_realistic": 0}, "full_gain.budget_rollouts_realistic"),
        ({"log_bound": 0.0}, "full_gain.log_bound"),
        ({"population_size": 2}, "full_gain.population_size"),
        ({"optimizer": "sgd"}, "full_gain.optimizer"),
        ({"gradient_starts": 0}, "full_gain.gradient_starts"),
    ],
)
def test_config_errors_name_the_key(section, key):
    with pytest.raises(config.ConfigError, match=key.replace(".", r"\.")):
        config.from_dict({"full_gain": section})


def test_config_groups_are_the_gain_space_groups():
    assert config.FULL_GAIN_GROUPS == tuple(gain_space.GROUPS)
