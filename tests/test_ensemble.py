"""Evaluation ensembles: seeded, held out, and at nominal values the nominal rollout bit for bit."""

import dataclasses

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize as L
from sts_jax.controllers import pid_lqr as controllers
from sts_jax.controllers import presets
from sts_jax.loop.rollout import Trajectory
from sts_jax.plant import model
from sts_jax.tuning import ensemble, population
from sts_jax.tuning import evaluator as tuning

N = 500  # steps: short rollouts, the planar backend (the backend is not under test here)


@pytest.fixture(scope="module")
def scn():
    cfg = config.from_dict({"scenario": {"backend": "planar"}, "ensemble": {"size": 6}})
    s = scenario.build(cfg)
    full = s.trajectory
    return dataclasses.replace(s, trajectory=Trajectory(full.t[:N], full.q[:N], full.qd[:N], 0.4))


@pytest.fixture(scope="module")
def gains(scn):
    lin = L.linearize(scn.sim, scn.plant_params, scn.q_op)
    return controllers.HybridParams(
        jnp.asarray(0.65), presets.paper_pid("hybrid_pid"), L.design_lqr(lin, *presets.paper_lqr_weights())
    )


def test_an_ensemble_of_one_nominal_member_is_the_nominal_rollout_bit_for_bit(scn, gains):
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=1)
    out = jax.tree.map(lambda x: x[0], ev.trajectories(tuning.stack([gains])))  # the studies' nominal rollout
    costs = ensemble.evaluate(ev, ensemble.nominal(scn), gains)
    assert costs.rmse_total[0] == np.asarray(out.rmse_total)
    assert costs.effort[0] == np.asarray(out.effort)
    assert bool(costs.diverged[0]) == bool(out.diverged)
    # The peak is reduced inside the ensemble's compiled function, whose fusion may differ in the last bit.
    np.testing.assert_allclose(costs.peak_torque[0], np.max(np.abs(np.asarray(out.tau)), axis=0), rtol=1e-12)


def test_members_are_seeded_held_out_and_keep_their_body_mass(scn):
    spec = scn.config.ensemble
    train, test = ensemble.pair(scn)
    again = ensemble.sample(scn, spec, spec.train_seed)
    np.testing.assert_array_equal(np.asarray(train.wearers.body_mass_kg), np.asarray(again.wearers.body_mass_kg))
    np.testing.assert_array_equal(train.delay_samples, again.delay_samples)
    assert not np.any(np.isin(np.asarray(train.wearers.body_mass_kg), np.asarray(test.wearers.body_mass_kg)))
    lo, hi = spec.body_mass_kg
    m = np.asarray(test.wearers.body_mass_kg)
    assert np.all((m >= lo) & (m <= hi)) and test.size == spec.size
    # segment factors move mass between segments, never the body's total
    exo = float(model.plant_mass(scn.plant, scn.plant_params._replace(body_mass=jnp.asarray(0.0))))
    for i in range(test.size):
        p = jax.tree.map(lambda x, i=i: x[i], test.wearers.params)
        assert not np.allclose(np.asarray(p.segment_mass_scale), 1.0)
        for factors, spread in (
            (p.segment_length_scale, spec.segment_length_spread),
            (p.segment_com_scale, spec.com_offset_spread),
        ):
            x = np.asarray(factors)
            assert x.shape == (8,) and np.all(np.abs(x - 1.0) <= spread) and not np.allclose(x, 1.0)
        assert float(model.plant_mass(scn.plant, p)) == pytest.approx(m[i] + exo, rel=1e-12)
    f = np.asarray(test.wearers.effort_fraction)
    assert np.all((f >= 0) & (f <= spec.effort_error + 1e-12))  # around the assumed 0, clipped at 0
    d = test.delay_samples
    assert np.all((d >= spec.delay_samples[0]) & (d <= spec.delay_samples[1]))


def test_each_member_sees_its_own_noise_seed(scn, gains):
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=1)
    w = ensemble.nominal(scn).wearers
    two = jax.tree.map(lambda x: jnp.concatenate([x, x]), w)
    keys = jax.random.split(jax.random.key(3), 2)
    c = ensemble.evaluate(ev, ensemble.build(scn, two, [0, 0], [0.05, 0.05], [0.0, 0.0], keys), gains)
    one_key = jnp.stack([keys[0], keys[0]])
    same = ensemble.evaluate(ev, ensemble.build(scn, two, [0, 0], [0.05, 0.05], [0.0, 0.0], one_key), gains)
    assert c.rmse_total[0] != c.rmse_total[1] and same.rmse_total[0] == same.rmse_total[1]


def test_a_large_ensemble_goes_in_calls_of_a_few_members_with_the_same_costs(scn, gains, monkeypatch):
    """Members beyond ``MEMBERS_PER_CALL`` go in further calls of the same shape (the last padded): every
    member's costs equal those of one call with them all."""
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=1)
    train, _ = ensemble.pair(scn)  # 6 members
    whole = ensemble.evaluate(ev, train, gains)
    monkeypatch.setattr(population, "MEMBERS_PER_CALL", 4)  # 6 members = 4 + 2 (+ 2 padding), torques too
    train_parts, _ = ensemble.pair(scn)
    assert np.abs(train.tau_wearer).max() > 1.0  # the members carry some of their own weight
    np.testing.assert_allclose(train_parts.tau_wearer, train.tau_wearer, rtol=1e-12, atol=1e-12)
    parts = ensemble.evaluate(ev, train_parts, gains)
    for a, b in zip(whole, parts):
        assert a.shape == b.shape and a.shape[0] == 6
        np.testing.assert_allclose(b, a, rtol=1e-12)


def _alpha_of_logit(theta, base):
    return base._replace(alpha=jax.nn.sigmoid(theta))


def test_the_ensemble_descent_scores_the_members_as_evaluate_does(scn, gains):
    """The descent's objective at its start is the training risk of :func:`ensemble.evaluate`'s per-member
    costs: the same wearers, wearer torques, loops and noise keys, through the gradient's rollouts."""
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=1)
    train, _ = ensemble.pair(scn)
    spec = scn.config.ensemble
    w1, w2 = 1.0, 1e-6
    path = ensemble.descend(ev, _alpha_of_logit, jnp.asarray(0.5), gains, train, spec, w1, w2, 0.1, 1)
    costs = ensemble.evaluate(ev, train, _alpha_of_logit(jnp.asarray(0.5), gains))
    expected = ensemble.training_risk(costs, w1, w2, spec.cvar_level, spec.fall_penalty)
    assert path.objective[0] == pytest.approx(expected, rel=1e-9)
    assert path.fall_rate[0] == pytest.approx(float(np.mean(costs.diverged)))
    assert path.objective[path.best_index] <= path.objective[0]


def test_ensemble_config_errors_name_the_key():
    for bad, match in [
        ({"size": 0}, "ensemble.size must be >= 1"),
        ({"train_seed": 3, "test_seed": 3}, "ensemble.train_seed and ensemble.test_seed must differ"),
        ({"body_mass_kg": [90.0, 50.0]}, r"ensemble.body_mass_kg must be \[lo, hi\] with lo <= hi"),
        ({"delay_samples": [0.5, 2.0]}, "ensemble.delay_samples must be whole numbers"),
        ({"segment_length_spread": 1.0}, r"ensemble.segment_length_spread must lie in \[0, 1\)"),
    ]:
        with pytest.raises(config.ConfigError, match=match):
            config.from_dict({"ensemble": bad})


@pytest.fixture(scope="module")
def full_scn():
    cfg = config.from_dict(
        {
            "scenario": {"backend": "planar"},
            "ensemble": {"size": 8, "alpha_step": 0.1, "body_mass_kg": [60.0, 90.0], "delay_samples": [3.0, 6.0]},
        }
    )
    return scenario.build(cfg)


def test_ensemble_tuned_alpha_beats_the_nominal_one_on_the_held_out_tail_and_never_sees_it(full_scn):
    """The loop has 3-6 samples of delay, which the ideal loop the nominal alpha* is tuned on has not: an
    ensemble tuner that uses its training members must do at least as well on the held-out members' tail."""
    scn = full_scn
    lin = L.linearize(scn.sim, scn.plant_params, scn.q_op)
    base = controllers.HybridParams(
        jnp.asarray(0.5), presets.paper_pid("hybrid_pid"), L.design_lqr(lin, *presets.paper_lqr_weights())
    )
    ev = tuning.Evaluator(scn, controllers.hybrid(), chunk=11)
    w1, w2 = scn.weights
    alphas = np.linspace(0, 1, 11)
    nominal = float(alphas[np.argmin(tuning.alpha_grid_search(ev, base, alphas).J(w1, w2))])
    spec = scn.config.ensemble
    train, test = ensemble.pair(scn)
    res = ensemble.alpha_study(
        ev, train, test, {"Hybrid": base._replace(alpha=jnp.asarray(nominal))}, base, spec, w1, w2
    )
    risk = {n: ensemble.training_risk(c, w1, w2, spec.cvar_level, spec.fall_penalty) for n, c in res.test_costs.items()}
    assert risk["Hybrid (ensemble alpha*)"] <= risk["Hybrid"], (nominal, res.alpha_star, risk)
    # The tuner never sees the test members: another test ensemble leaves alpha* and its curve as they were.
    other = ensemble.sample(scn, spec, 99)
    again = ensemble.alpha_study(ev, train, other, {}, base, spec, w1, w2)
    assert again.alpha_star == res.alpha_star
    np.testing.assert_array_equal(again.training_risk, res.training_risk)
    assert set(res.test_costs) >= {"Hybrid", "Hybrid (ensemble alpha*)", "Hybrid (alpha(mass, stature))"}
    assert 0.0 <= res.adaptive.alpha(80.0, 1.8) <= 1.0
