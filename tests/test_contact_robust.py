"""The population law on the contact plant: the blend's loop against the LQG's own, the law re-expressed for
another body's legs, the search's objective and design vector, the torque headroom, the config's checks."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader
from sts_jax.config.errors import ConfigError
from sts_jax.loop import estimated
from sts_jax.plant.contact import ContactSimulator
from sts_jax.studies import contact_design
from sts_jax.studies import contact_robust as study
from sts_jax.tuning import contact_nominal
from sts_jax.tuning import contact_robust as robust

jax.config.update("jax_enable_x64", True)

N = 60
"""Samples of the small law the loop tests design (a seated hold)."""


@pytest.fixture(scope="module")
def small_law():
    """A contact LQG about a 60-sample seated hold under the search's PD (delay 1, a motor lag), as the
    contact design makes one."""
    cfg = loader.load(loader.config_dir() / "contact_robust.toml")
    scn = scenario.build(cfg)
    sim = scn.contact_sim
    assert isinstance(sim, ContactSimulator)
    model = sim.prepare(scn.plant_params)
    limit = jnp.asarray(scn.plant_params.torque_limit)
    q0 = jnp.broadcast_to(jnp.asarray(scn.trajectory.q)[0], (N, 6))
    qd0 = jnp.zeros((N, 6))
    x, tau, ws, _, _ = jax.jit(contact_nominal.pd_rollout, static_argnums=0)(sim, model, q0, qd0, 1500.0, 10.0, limit)
    nom = contact_nominal.Nominal(
        np.zeros(3),
        np.asarray(q0),
        np.asarray(qd0),
        np.asarray(x),
        np.asarray(tau),
        np.asarray(ws),
        0.0,
        np.zeros(1),
        0.0,
    )
    start = sim.init(model, q0[0], qd0[0])
    A, B = jax.jit(sim.linearize_along)(model, start, jnp.asarray(x), jnp.asarray(ws), jnp.asarray(tau))
    noise = estimated.Sensors(jnp.deg2rad(0.05), jnp.deg2rad(0.1), jnp.deg2rad(0.5))
    spec = contact_design.LoopSpec("test", 1, 0.4, noise)
    law = contact_design.design(sim, model, nom, A, B, cfg, spec)
    return scn, sim, model, law, spec, start, limit, q0


def test_the_blend_at_alpha_one_is_the_lqg_loop_sample_for_sample(small_law):
    """With all weight on the LQG the blend's loop (its own measurement, estimate, delay queue and lag) is
    the contact LQG's loop: the same states and torques, whatever the PD part holds."""
    _, sim, model, law, spec, start, limit, q0 = small_law
    key = jax.random.key(3)
    ref = jax.jit(
        lambda: estimated.rollout(
            sim, model, law, start, tau_limit=limit, delay=1, a=jnp.asarray(spec.a), sensors=spec.sensors, key=key
        )
    )()
    pd = robust.PD(q0 + 0.1, jnp.zeros((N, 6)), jnp.full(6, 900.0), jnp.full(6, 9.0), jnp.full((N, 6), 5.0))

    def blend(alpha):
        return robust.rollout(
            sim,
            model,
            law,
            pd,
            alpha,
            start,
            tau_limit=limit,
            delay=1,
            a=jnp.asarray(spec.a),
            sensors=spec.sensors,
            key=key,
        )

    run = jax.jit(blend)
    one = run(jnp.asarray(1.0))
    np.testing.assert_allclose(np.asarray(one.x), np.asarray(ref.x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(one.tau), np.asarray(ref.tau), rtol=0, atol=1e-9)
    # all weight on the PD: its command is the target offset times the stiffness plus the feed-forward
    zero = run(jnp.asarray(0.0))
    assert not np.allclose(np.asarray(zero.tau), np.asarray(ref.tau), atol=1.0)
    assert np.all(np.abs(np.asarray(zero.tau)) <= np.asarray(limit) + 1e-9)


def test_member_law_puts_the_base_where_the_members_heels_match_the_nominals(small_law):
    scn, sim, model, law, *_ = small_law
    same = robust.member_law(sim, model, model, law)
    np.testing.assert_array_equal(np.asarray(same.X), np.asarray(law.X))
    longer = scn.plant_params._replace(segment_length_scale=jnp.asarray(scn.plant_params.segment_length_scale) * 1.05)
    member = sim.prepare(longer)
    moved = robust.member_law(sim, model, member, law)
    nq = model.nq
    for k in (0, N // 2, N - 1):
        np.testing.assert_allclose(
            np.asarray(sim.heel_points(member, moved.X[k, :nq])),
            np.asarray(sim.heel_points(model, law.X[k, :nq])),
            rtol=0,
            atol=1e-9,
        )
    base = np.asarray(sim.contacts.base)  # type: ignore[union-attr]
    assert float(moved.X[0, base[1]] - law.X[0, base[1]]) > 0.01  # longer legs lift the pelvis by centimetres
    np.testing.assert_array_equal(np.asarray(moved.X[:, base[2]]), np.asarray(law.X[:, base[2]]))  # pitch kept


def test_risk_counts_falls_before_scores():
    stood = jnp.array([True, True, False, True])
    score = jnp.array([0.0, 1.0, 12.0, 3.0])
    assert float(robust.risk(stood, score, 0.5)) == pytest.approx(10 * 0.25 + 0.1 * (12 + 3) / 2)
    better = robust.risk(jnp.ones(4, bool), jnp.array([5.0, 5.0, 5.0, 5.0]), 0.5)
    assert float(better) < float(robust.risk(stood, score, 0.5))


def test_design_vector_round_trips_and_the_feedforward_share_is_clipped():
    knots = contact_nominal.Knots(np.array([0.0, 0.4, 0.6, 1.0, 2.0]))
    assert robust.size(knots) == 2 * 3 + 3 + 1
    theta = jnp.arange(10.0)
    d = robust.unpack(theta, knots)
    assert float(d.feedforward) == 1.0  # 9 clipped to the share's upper end
    np.testing.assert_array_equal(np.asarray(robust.pack(d))[:9], np.arange(9.0))
    assert float(robust.mass_stature_scale(90.0, 1.75, 75.0, 1.75)) == pytest.approx(1.2)


def test_headroom_grows_with_the_body_and_study_alpha_star_prefers_standing(small_law):
    scn = small_law[0]
    cfg = scn.config
    plan = contact_nominal.Plan(np.asarray(scn.trajectory.q), np.asarray(scn.trajectory.qd), np.zeros(1), np.zeros(1))
    got = contact_design.Designed(*([None] * 5), plan, *([None] * 5))  # type: ignore[arg-type]
    got = got._replace(sim=small_law[1])
    light, heavy = (dataclasses.replace(cfg.wearer, body_mass_kg=m) for m in (55.0, 105.0))
    params = jax.tree.map(
        lambda a, b: jnp.stack([a, b]),
        scenario.wearer_params(scn.plant, light),
        scenario.wearer_params(scn.plant, heavy),
    )
    members = study.Members(params, [55.0, 105.0], [1.75, 1.75], jax.random.split(jax.random.key(0), 2))
    need = study.headroom(scn, got, members, 1.2)
    assert need.shape == (2, 6)
    assert np.all(need[1] > need[0]) and 0.2 < need[0].max() < need[1].max()
    rows = [
        {"stand_rate": 0.5, "objective": 1.0},
        {"stand_rate": 0.75, "objective": 9.0},
        {"stand_rate": 0.75, "objective": 3.0},
    ]
    assert study.best_alpha([0.0, 0.5, 1.0], rows) == 1.0


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("alpha_grid", [0.0, 1.5], "contact_robust.alpha_grid"),
        ("search_loops", ["noisy"], "contact_robust.search_loops"),
        ("population", 3, "contact_robust.population"),
        ("cvar_level", 1.0, "contact_robust.cvar_level"),
    ],
)
def test_bad_contact_robust_keys_name_themselves(key, value, message):
    with pytest.raises(ConfigError, match=message):
        loader.from_dict({"contact_robust": {key: value}})


def test_report_writes_tables_csv_and_figure_and_names_a_missed_target(tmp_path):
    """The study's report from outcomes of its shape: the held-out table with stand rates over all and over
    the members that fit, the targets (one reached, one missed: a failure the CLI reports), every file."""
    from sts_jax import job
    from sts_jax.report.write import write_run
    from sts_jax.studies import contact_robust_report as report
    from sts_jax.studies.contract import Output

    cfg = loader.load(loader.config_dir() / "contact_robust.toml")
    knots = contact_nominal.Knots(np.array([0.0, 0.4, *cfg.contact_design.free_knots_s, 4.0]))
    n = 4
    test = study.Members(None, np.array([55.0, 70.0, 90.0, 108.0]), np.array([1.6, 1.7, 1.8, 1.9]), None)
    need = np.full((n, 6), 0.8)
    need[3, 1] = 1.05  # the heaviest needs more than the knee's limit

    def outcome(stood):
        s = np.asarray(stood, bool)
        f = np.where(s, np.nan, 1.2)
        return {
            "stood": s,
            "fell": ~s,
            "fall_s": f,
            "seat_off_s": np.full(n, 0.9),
            "reseated": np.zeros(n, bool),
            "min_com_margin_m": np.full(n, 0.05),
            "saturated_share": np.zeros(n),
            "peak_torque_over_limit": np.ones(n),
            "rmse_vs_target_deg": np.ones(n),
            "rmse_vs_moco_deg": np.full(n, 2.0),
            "score": np.zeros(n),
        }

    theta = np.zeros(robust.size(knots))
    controllers = {"Robust PD (ideal)": ("ideal", theta, 0.0), "Contact LQG (realistic)": ("realistic", theta, 1.0)}
    outcomes = {"Robust PD (ideal)": outcome([1, 1, 1, 0]), "Contact LQG (realistic)": outcome([1, 0, 0, 0])}
    nominal = {k: {"stood": True, "seat_off_s": 0.9} for k in controllers}
    found = {"ideal": robust.Found(theta, 0.1, 1.0, np.array([0.5, 0.1]), 1.0)}
    grid = {"ideal": [{"alpha": 0.0, "stand_rate": 1.0, "objective": 0.1}]}
    grad = {
        "ideal": {
            "alpha": 0.05,
            "J": 3.0,
            "dJ_dalpha_autodiff": 1.0,
            "dJ_dalpha_central": 1.0,
            "reliable": True,
            "reason": "",
        }
    }
    welded = {"LQR (welded)": np.array([False, True, False, False])}
    fields = report.summary_fields(
        cfg, knots, theta, test, need, 0.9, controllers, outcomes, nominal, welded, found, grid, {"ideal": 0.0}, grad
    )
    held = fields["held_out"]
    assert held["Robust PD (ideal)"]["stand_rate"] == 0.75 and held["Robust PD (ideal)"]["stand_rate_feasible"] == 1.0
    assert held["LQR (welded)"]["stand_rate_feasible"] == pytest.approx(1 / 3)
    assert fields["headroom"]["feasible_members"] == 3
    assert fields["targets"]["ideal"]["reached"] and not fields["targets"]["realistic"]["reached"]
    assert fields["targets"]["realistic"]["missed_by"] == pytest.approx(0.9 - 1 / 3)
    out = Output(fields, report.files(fields, test, need, outcomes, welded))
    assert job.failures(out) == fields["failures"] and len(fields["failures"]) == 1
    assert "realistic loop" in fields["failures"][0]
    write_run(tmp_path, fields, out.files)
    assert {p.name for p in tmp_path.iterdir()} >= {"tables.md", "members.csv", "contact_robust.png", "summary.json"}
    assert "missed by 57 points" in (tmp_path / "tables.md").read_text()
    rows = (tmp_path / "members.csv").read_text().splitlines()
    assert len(rows) == n + 1 and "fits_limits" in rows[0]


def test_a_per_wearer_design_is_judged_as_the_study_judges_its_own(small_law):
    """A design passed to ``designed_members`` (one compile for every per-wearer design) gives the study's own
    outcome when it is the study's design, and a wearer's scenario keeps the package's segment proportions."""
    scn, sim, model, law, spec, start, limit, q0 = small_law
    q = np.asarray(q0)
    plan = contact_nominal.Plan(q, np.zeros_like(q), np.zeros(N), np.zeros(N))
    knots = contact_nominal.Knots(np.array([0.0, 0.02, 0.04, 0.06]))
    nominal = contact_nominal.Nominal(
        np.zeros(3), q, np.zeros_like(q), np.asarray(law.X), np.asarray(law.U), *([None] * 4)
    )
    got = contact_design.Designed(
        sim, model, np.asarray(limit), q, 900.0, plan, knots, nominal, start, (spec,), {spec.name: law}
    )
    bench = study.Bench(got, spec, scn)
    heavy = study.wearer_scenario(scn, 95.0, 1.85)
    assert float(heavy.plant_params.body_mass) == 95.0 and heavy.config.wearer.height_m == 1.85
    np.testing.assert_array_equal(
        np.asarray(heavy.plant_params.segment_length_scale), np.asarray(scn.plant_params.segment_length_scale)
    )
    params = jax.tree.map(lambda a, b: jnp.stack([a, b]), scn.plant_params, heavy.plant_params)
    members = study.Members(params, [75.0, 95.0], [1.75, 1.85], jax.random.split(jax.random.key(1), 2))
    theta = jnp.zeros(robust.size(knots)).at[3].set(-2.0)  # a knee offset: the PD part acts
    own = bench.members(theta, 0.5, members)
    again = bench.designed_members(got, (75.0, 1.75), theta, 0.5, members)
    for k in ("fall_s", "min_com_margin_m", "rmse_vs_target_deg", "saturated_share"):
        np.testing.assert_allclose(again[k], own[k], rtol=1e-12, atol=1e-12, equal_nan=True)
    with pytest.raises(ValueError, match="feed-forward share"):
        study.per_wearer(scn, knots, theta.at[-1].set(0.5), 95.0, 1.85)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--members", "0"], "--members must be >= 1"),
        (["--summary", "no/such/summary.json"], "not found"),
    ],
)
def test_the_per_wearer_bench_refuses_bad_arguments_before_any_work(argv, message, capsys):
    from sts_jax.bench import per_wearer

    with pytest.raises(SystemExit):
        per_wearer.main(argv)
    assert message in capsys.readouterr().err


def test_members_take_picks_and_repeats_members():
    params = {"body_mass": jnp.array([55.0, 70.0, 90.0])}
    members = study.Members(params, [55.0, 70.0, 90.0], [1.6, 1.7, 1.8], jax.random.split(jax.random.key(0), 3))
    two = members.take([2, 2])
    assert two.size == 2 and list(two.mass) == [90.0, 90.0] and list(two.height) == [1.8, 1.8]
    np.testing.assert_array_equal(np.asarray(two.params["body_mass"]), [90.0, 90.0])
    np.testing.assert_array_equal(jax.random.key_data(two.keys[0]), jax.random.key_data(members.keys[2]))
