"""The contact-design pipeline: the nominal's knots and re-plan, the study end to end (``--quick``), and its
exported law replayed by the NumPy runtime on native MuJoCo against the package's MJX rollout."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader
from sts_jax.controllers import lqg_law
from sts_jax.export import lqg_runtime
from sts_jax.plant.contact import ContactSimulator
from sts_jax.report.write import write_run
from sts_jax.studies import contact_design
from sts_jax.tuning import contact_nominal

jax.config.update("jax_enable_x64", True)


def test_knot_offsets_are_zero_seated_linear_between_knots_and_held_at_the_end():
    knots = contact_nominal.Knots(np.array([0.0, 0.4, 0.6, 1.0, 2.0]))
    theta = jnp.array([1.0, -2.0, 3.0, 2.0, 0.0, -1.0])  # deg, (hip, knee, ankle) at 0.6 s and 1.0 s
    t = jnp.arange(0, 2.0, 0.001)
    o, od = knots.offsets(theta, t)
    o, od = np.rad2deg(np.asarray(o)), np.rad2deg(np.asarray(od))
    assert np.all(o[t < 0.4] == 0.0)
    np.testing.assert_allclose(o[600, :3], [1.0, -2.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(o[800, :3], [1.5, -1.0, 1.0], atol=1e-9)  # halfway between the free knots
    np.testing.assert_allclose(o[1500:, :3], np.tile([2.0, 0.0, -1.0], (500, 1)), atol=1e-9)
    np.testing.assert_array_equal(o[:, :3], o[:, 3:])  # both sides the same
    off_knots = np.min(np.abs(np.asarray(t)[:, None] - knots.times[None]), axis=1) > 0.0015
    np.testing.assert_allclose(od[off_knots], np.gradient(o, 0.001, axis=0)[off_knots], atol=1e-6, rtol=0)
    assert np.isclose(od[700, 1], (0.0 - -2.0) / 0.4)  # knee: -2 deg at 0.6 s to 0 deg at 1.0 s


@pytest.fixture(scope="module")
def contact_scenario():
    cfg = loader.load(loader.config_dir() / "contact_design.toml")
    scn = scenario.build(cfg)
    sim = scn.contact_sim
    assert isinstance(sim, ContactSimulator)
    return cfg, scn, sim, sim.prepare(scn.plant_params)


def test_replan_takes_the_pelvis_out_of_the_seat_and_stays_near_the_reference(contact_scenario):
    """The Moco reference with the feet flat puts the pelvis tens of mm into the seat early in the rise; the
    re-plan's raw solution keeps every seat sphere within the allowance, moving the joints by degrees."""
    _, scn, sim, model = contact_scenario
    idx = np.arange(0, 1200, 50)
    q_ref, t = jnp.asarray(scn.trajectory.q)[idx], jnp.asarray(scn.trajectory.t)[idx]
    gaps = jax.jit(jax.vmap(lambda q: contact_nominal.posture(sim, model, q)[0]))(q_ref)
    assert float(jnp.min(gaps)) < -0.01  # the reference itself: over 10 mm inside the seat
    plan = contact_nominal.replan(sim, model, q_ref, t, seat_allowance_m=3e-4, smoothing_s=1e-3)
    assert plan.seat_gap_m.min() > -1e-3  # within 1 mm (a penalty, not a hard constraint)
    change = np.rad2deg(np.abs(plan.q - np.asarray(q_ref)))
    assert 0.5 < change.max() < 15.0
    np.testing.assert_array_equal(plan.q[:, :3] - np.asarray(q_ref)[:, :3], plan.q[:, 3:] - np.asarray(q_ref)[:, 3:])


@pytest.fixture(scope="module")
def quick_study(contact_scenario, tmp_path_factory):
    cfg = loader.load(loader.config_dir() / "contact_design.toml", quick=True)
    out = contact_design.run(cfg, "contact_design.toml", quick=True)
    folder = tmp_path_factory.mktemp("contact_design")
    write_run(folder, out.summary, out.files)
    return cfg, out, folder


def test_quick_study_writes_every_stage(quick_study):
    cfg, out, folder = quick_study
    s = out.summary
    assert s["experiment"] == "contact_design" and s["quick"] is True
    assert len(s["nominal"]["search"]["fitness_by_generation"]) == cfg.contact_design.generations
    assert np.all(np.diff(s["nominal"]["search"]["fitness_by_generation"]) <= 0)  # best so far
    loops = {(r["controller"], r["loop"]) for r in s["rollouts"]}
    assert ("Contact LQG", "ideal") in loops and ("Contact LQG", "realistic, seed 0") in loops
    assert ("Contact LQG", "ideal, 90 kg") in loops and ("PID (welded)", "ideal") in loops
    assert s["loops"]["realistic"]["delay_samples"] == 2 and s["loops"]["ideal"]["delay_samples"] == 0
    for name in ("summary.json", "tables.md", "rollouts.csv", "contact_design.png"):
        assert (folder / name).is_file(), name
    for loop in ("ideal", "realistic"):
        doc = json.loads((folder / "controllers" / f"contact_lqg_{loop}.json").read_text())
        assert doc["format"] == lqg_runtime.FORMAT and doc["delay_samples"] == s["loops"][loop]["delay_samples"]
    ideal = next(r for r in s["rollouts"] if r["loop"] == "ideal" and r["controller"] == "Contact LQG")
    assert ideal["rmse_vs_nominal_deg"] < 0.05  # the noise-free ideal loop retraces its nominal


def test_exported_law_replays_on_native_mujoco(quick_study, contact_scenario):
    """The NumPy runtime, reading only the export, on native mj_step of the shipped contact MJCF, retraces
    the package's MJX rollout of the same law (ideal and realistic loop's drive, noise-free) to 1e-9."""
    _, _, folder = quick_study
    _, scn, sim, model = contact_scenario
    mjcf = loader.config_dir().parent / "mjcf" / "human_exo_contact.xml"
    if not mjcf.is_file():
        from importlib.resources import files

        mjcf = files("sts_jax").joinpath("mjcf/human_exo_contact.xml")
    n = 400
    for loop in ("ideal", "realistic"):
        law = lqg_runtime.load(folder / "controllers" / f"contact_lqg_{loop}.json")
        native = lqg_runtime.replay(law, mjcf, n=n)
        params = lqg_law.LQGParams(
            *(jnp.asarray(getattr(law, k) if k != "command" else law.command_ff) for k in lqg_law.LQGParams._fields)
        )
        start = sim.init(model, jnp.zeros(6), jnp.zeros(6)).replace(
            qpos=jnp.asarray(law.start_qpos),
            qvel=jnp.asarray(law.start_qvel),
            qacc_warmstart=jnp.asarray(law.start_warmstart),
        )
        spec = contact_design.LoopSpec(loop, law.delay, float(law.a[0]), contact_design.estimated.noiseless())
        rec = contact_design._estimated(
            model,
            params,
            start,
            scn.plant_params.torque_limit,
            jnp.asarray(spec.a),
            spec.sensors,
            jax.random.key(0),
            sim=sim,
            delay=spec.delay,
        )
        x = np.asarray(rec.x)[:n]
        assert np.max(np.abs(native.x - x)) < 1e-9, loop
        np.testing.assert_allclose(native.tau, np.asarray(rec.tau)[:n], atol=1e-6)
