"""The contact-design pipeline: the nominal's knots and re-plan, the study end to end (``--quick``), and its
exported law replayed by the NumPy runtime on native MuJoCo against the package's MJX rollout."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from sts_jax import scenario
from sts_jax.config import loader
from sts_jax.controllers import lqg_law
from sts_jax.export import c_runtime, lqg_c, lqg_runtime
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


N_C = 300
"""Samples of the contact LQG's C tables in the C test (the study's export cut to them)."""

needs_cc = pytest.mark.skipif(
    c_runtime.compiler() is None, reason="no C compiler (cc or $CC) on this machine: the C export is not compiled"
)


def measurements(law: lqg_runtime.ContactLQG, n: int) -> np.ndarray:
    """y of the first n samples of the law's own replay on the shipped contact MJCF (noise-free sensors)."""
    m = mujoco.MjModel.from_xml_path(str(loader.config_dir().parent / "mjcf" / "human_exo_contact.xml"))
    nm = lqg_runtime.native_map(law.doc, m)
    d, scratch = mujoco.MjData(m), mujoco.MjData(m)
    d.qpos[nm.qpos], d.qvel[nm.qvel] = law.start_qpos, law.start_qvel  # type: ignore[attr-defined]
    d.qacc_warmstart[nm.qvel] = law.start_warmstart  # type: ignore[attr-defined]
    law.reset()
    held, tau_prev, ys = law.command_ff[: law.delay].copy(), law.U[0].copy(), []
    for k in range(n):
        ys.append(lqg_runtime.measure(m, d, nm, law.heels[k], scratch))
        c = law.command(k, ys[-1])
        queue = np.concatenate([held, np.clip(c, -law.limit, law.limit)[None]])
        tau = (1.0 - law.a) * tau_prev + law.a * queue[0]
        held, tau_prev = queue[1:], tau
        d.ctrl[nm.actuator] = tau * nm.sign
        mujoco.mj_step(m, d)
    return np.array(ys)


@needs_cc
@pytest.mark.parametrize("loop", ["ideal", "realistic"])
def test_the_c_lqg_is_the_runtime_over_a_replay(loop, quick_study, tmp_path):
    """The contact LQG in C (estimator, delay queue and motor-lag state included) computes what its NumPy
    runtime computes over a native replay's measurements of the study's export, to 1e-12 relative (tables cut
    to the first samples so the source compiles in seconds)."""
    path = quick_study[2] / "controllers" / f"contact_lqg_{loop}.json"
    law = lqg_runtime.load(path)
    y = measurements(law, N_C)
    c_law = lqg_c.build(path, tmp_path, samples=N_C)
    law.reset()
    want = np.array([law.command(k, y[k]) for k in range(N_C)])
    got = c_law.run(np.arange(N_C), y)
    keep = N_C - law.delay  # the cut tables' last samples stand in for the samples past them
    scale = np.abs(want[:keep]).max()
    err = np.abs(got[:keep] - want[:keep]).max() / scale
    print(f"\n{loop}: max |c_C - c_NumPy| / max |c| = {err:.1e} over {keep} samples (delay {law.delay})")
    assert err <= 1e-12 and scale > 1.0
    # one sample at a time, and the estimator's state, agree too
    c_law.reset()
    law.reset()
    for k in range(50):
        np.testing.assert_allclose(c_law.command(k, y[k]), law.command(k, y[k]), rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(c_law.estimate, law.estimate, rtol=1e-10, atol=1e-13)
    assert '#include "contact_lqg_' in (tmp_path / f"contact_lqg_{loop}.c").read_text()[:400]


def test_a_bad_cut_of_the_c_lqg_is_one_line(quick_study, tmp_path):
    with pytest.raises(ValueError, match="samples must be >= 1, got 0"):
        lqg_c.write(quick_study[2] / "controllers" / "contact_lqg_ideal.json", tmp_path, samples=0)
