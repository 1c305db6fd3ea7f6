"""The alpha study on the contact plant (sts_jax.studies.alpha_contact): what it adds to the summary, on a short
rise of the paper protocol's controllers."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader as config
from sts_jax.controllers import linearize
from sts_jax.studies import alpha, alpha_contact, alpha_report
from sts_jax.tuning import evaluator as tuning

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def part():
    cfg = config.with_overrides(
        config.load(ROOT / "tuning" / "paper_contact.toml"),
        [
            config.parse_override(f"scenario.reference='{ROOT / 'sts_jax' / 'reference' / 'data' / 'default.csv'}'"),
            config.parse_override("scenario.motion_duration_s=1.0"),
            config.parse_override("scenario.hold_s=0.2"),
        ],
    )
    scn = scenario.build(cfg)
    ev = alpha.evaluator(scn)
    lqr = linearize.design_lqr(scn.linearization(), *tuning.lqr_weights_by_rule(scn, "paper"))
    base = tuning.as_hybrid(0.65, scn.presets.hybrid_pid, lqr)
    return scn, alpha_contact.compute(scn, ev, {"Hybrid": base}, base, 0.65, [float("nan")])


def test_a_controller_gets_physics_outcomes_and_the_seat_carries_the_seated_body(part):
    scn, p = part
    assert set(p.outcomes) == set(p.series) == {"Hybrid"}
    n = scn.trajectory.t.shape[0]
    for name, o in p.outcomes.items():
        # Seated at t = 0: the seat carries most of the body (with the controller's first torques acting, seat
        # and feet together carry more or less than W; tests/test_contact.py checks W at rest).
        assert o["seat_N"] > 0.5 * p.weight_N and o["support_over_weight"] == pytest.approx(1.0, abs=0.3)
        assert o["stood"] == (not o["fell"] and not o["reseated"] and np.isfinite(o["seat_off_s"]))
        assert all(len(v) == n for v in p.series[name].values())
        assert p.series[name]["seat_N"][0] == pytest.approx(o["seat_N"])


def test_the_alpha_gradient_is_checked_where_it_is_defined_and_reported(part):
    _, p = part
    assert list(p.gradient) == ["grid alpha*"]  # a NaN gradient-descent answer is not checked
    for g in p.gradient.values():
        assert isinstance(g["reliable"], bool) and (g["reliable"] == (g["reason"] == ""))
    s = alpha_contact.summary(p)
    assert s["gradient_reliable"] == all(g["reliable"] for g in p.gradient.values())
    md = alpha_report.contact_markdown({"contact": s})
    assert md.startswith("## On the contact plant") and "Hybrid" in md and "grid alpha*" in md
    assert alpha_report.contact_markdown({}) == ""  # the welded plant: no section


def test_the_ensemble_is_scored_on_the_contact_plant(part, monkeypatch):
    """Every batch of a contact study rolls out on the contact plant, the ensemble's included (it once used the
    welded design plant's simulator and so reported the welded stand rates)."""
    from sts_jax.tuning import ensemble

    scn, _ = part
    seen = []

    def spy(batch, *args, static, **kwargs):
        seen.append(static.sim)
        raise RuntimeError("stop before compiling")

    monkeypatch.setattr(ensemble, "_member_costs", spy)
    with pytest.raises(RuntimeError, match="stop before compiling"):
        ensemble.evaluate(alpha.evaluator(scn), ensemble.nominal(scn), scn.presets.hybrid_pid)
    assert seen == [scn.rollout_sim] and scn.rollout_sim is not scn.sim


def test_every_controller_and_gradient_point_shares_one_compile(part):
    """The study observes each controller and checks the gradient at each point through one compiled function
    apiece (an uncompiled rollout per controller once cost 20 s each on the contact plant)."""
    scn, p = part
    ev = alpha.evaluator(scn)
    lqr = linearize.design_lqr(scn.linearization(), *tuning.lqr_weights_by_rule(scn, "paper"))
    base = tuning.as_hybrid(0.3, scn.presets.hybrid_pid, lqr)  # another blend, built as the study builds its own
    n_obs, n_cost = alpha_contact._observed._cache_size(), alpha_contact._alpha_cost._cache_size()
    roll, obs = alpha_contact.observe(scn, ev, base)
    assert roll.q.shape == (scn.trajectory.t.shape[0], 6) and obs.seat_normal_N.shape == roll.t.shape
    assert alpha_contact._observed._cache_size() == n_obs == 1
    scene = (scn.plant_params, scn.trajectory, scn.loop_params, scn.key)
    J = alpha_contact._alpha_cost(jnp.asarray([0.3]), base, *scn.weights, *scene, static=ev.static)
    assert alpha_contact._alpha_cost._cache_size() == n_cost == 1 and np.isscalar(float(J))
