"""The main job: tuning on J (grid vs gradient descent) and `python -m sts_jax.tune --quick` end to end."""

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from small import REFERENCE, SMALL_JOB

from sts_jax import controllers as C
from sts_jax import scenario, tune
from sts_jax.config import loader as config
from sts_jax.controllers import linearize as L
from sts_jax.controllers import presets
from sts_jax.conventions import JOINTS
from sts_jax.loop.rollout import Trajectory
from sts_jax.studies import alpha_report as outputs
from sts_jax.tuning import descent
from sts_jax.tuning import evaluator as tuning

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def small_problem():
    """The first second of the sit-to-stand (1000 steps) with strong PID and inertia-scaled LQR gains:
    a J(alpha) with an interior minimum. On the planar backend (its dynamics equal MJX's to ~1e-10): the
    tuners, not the backend, are under test."""
    scn = scenario.build(config.from_dict({"scenario": {"backend": "planar"}}))
    full = scn.trajectory
    scn = dataclasses.replace(
        scn, trajectory=Trajectory(full.t[:1000], full.q[:1000], full.qd[:1000], full.t_motion_end)
    )
    q11, q22, r = tuning.lqr_weights_by_rule(scn, "inertia_scaled")
    lqr = L.design_lqr(L.linearize(scn.sim, scn.plant_params, scn.q_op), 10 * q11, 10 * q22, r)
    p = presets.paper_pid()
    base = tuning.as_hybrid(0.5, C.PIDParams(p.kp * 16, p.ki * 16, p.kd * 8), lqr)
    return tuning.Evaluator(scn, C.hybrid(), chunk=51), base


def test_grid_and_gradient_descent_agree(small_problem):
    ev, base = small_problem
    alphas = np.linspace(0.0, 1.0, 101)
    J = tuning.alpha_grid_search(ev, base, alphas).J(1.0, 1e-6)
    a_grid = alphas[int(np.argmin(J))]
    assert 0.05 < a_grid < 0.95, "the small problem should have an interior optimum"
    paths = descent.alpha_gradient_descent(ev, base, [0.1, 0.5, 0.9], 1.0, 1e-6, learning_rate=0.3, steps=30)
    best = [p.best_alpha for p in paths]
    print("\nalpha* grid", a_grid, "GD best", np.round(best, 4), "last", np.round([p.alpha[-1] for p in paths], 4))
    for p in paths:
        assert abs(p.best_alpha - a_grid) <= 0.02
        assert abs(p.alpha[-1] - a_grid) <= 0.05  # the last iterate is near too, still oscillating
        assert p.J.min() < p.J[0]  # descent
    assert max(best) - min(best) < 0.02


def test_alpha_star_vs_weight_ratio_moves_towards_less_effort():
    costs = tuning.Costs(
        rmse_total=np.array([0.3, 0.2, 0.1]), effort=np.array([1.0, 2.0, 4.0]), diverged=np.array([False, False, False])
    )
    alphas = np.array([0.0, 0.5, 1.0])
    a = tuning.alpha_star_vs_weight_ratio(alphas, costs, [1e-3, 0.07, 10.0])
    np.testing.assert_array_equal(a, [1.0, 0.5, 0.0])
    diverged = costs._replace(diverged=np.array([False, False, True]))
    assert tuning.alpha_star_vs_weight_ratio(alphas, diverged, [1e-3])[0] == 0.5


def test_pid_search_improves_on_the_paper_gains(small_problem):
    ev, base = small_problem
    res = tuning.tune_pid(
        ev, lambda g: tuning.as_hybrid(0.0, g, base.lqr), [1.0, 4.0, 16.0], [1.0, 4.0], passes=1, w1=1.0, w2=1e-6
    )
    paper = tuning.as_hybrid(0.0, presets.paper_pid(), base.lqr)
    tuned = tuning.as_hybrid(0.0, res.gains, base.lqr)
    J = ev.costs(tuning.stack([paper, tuned])).J(1.0, 1e-6)
    assert J[1] < J[0]
    assert len(res.history) == 1 + 3 and all(len(h["J"]) == 6 for h in res.history)


def _native_pid_J(plant, gains: dict, ref, w1: float, w2: float) -> tuple[float, bool]:
    """J of the PID law on native MuJoCo (the detailed MJCF, ``mj_step``, a numpy law): an independent
    computation of what the package reports (anti-windup by conditional integration, 1 kHz, zero-order hold)."""
    import mujoco

    m, j = plant.mj_model, plant.joints
    d = mujoco.MjData(m)
    kp, ki, kd = (np.tile(np.asarray(gains[k]), 2) for k in ("kp", "ki", "kd"))
    lim = m.actuator_ctrlrange[j.actuator, 1]
    lo, hi = plant.joint_range[:, 0], plant.joint_range[:, 1]
    q_ref, qd_ref, t = np.asarray(ref.q), np.asarray(ref.qd), np.asarray(ref.t)
    d.qpos[j.qpos], d.qvel[j.qvel] = q_ref[0] * j.sign, qd_ref[0] * j.sign
    integral, sq, eff, dt, ok = np.zeros(6), 0.0, 0.0, m.opt.timestep, True
    motion = t <= float(ref.t_motion_end) + 1e-3 * dt
    for k in range(t.size):
        q, qd = d.qpos[j.qpos] * j.sign, d.qvel[j.qvel] * j.sign
        e = q_ref[k] - q
        tau = kp * e + ki * integral + kd * (qd_ref[k] - qd)
        winding = (np.abs(tau) > lim) & (e * tau > 0)
        integral = np.where(winding, integral, integral + e * dt)
        tau = np.clip(tau, -lim, lim)
        sq += motion[k] * np.sum(e**2)
        eff += np.sum(tau**2) * dt
        d.ctrl[j.actuator] = tau * j.sign
        mujoco.mj_step(m, d)
        qn = d.qpos[j.qpos] * j.sign
        ok &= bool(np.all((qn > lo) & (qn < hi)))
    return w1 * np.sqrt(sq / (motion.sum() * 6)) + w2 * eff, ok


def test_quick_job_end_to_end(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    (out / "keep.txt").write_text("previous")
    (tmp_path / ".results.staging-999999999").mkdir()  # left by a killed run: cleaned
    # The retuned study also searches its PID gains on the training ensemble (paper.toml has no PID search).
    assert tune.main(["--quick", *SMALL_JOB, "--set", "pid_tuning.objective=ensemble", "--out", str(out)]) == 0
    for name in outputs.COMBINED_FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    for study in ("paper", "retuned"):
        for name in outputs.FILES:
            assert (out / study / name).is_file() and (out / study / name).stat().st_size > 0, (study, name)
    assert (out / "keep.txt").read_text() == "previous"
    assert not list(tmp_path.glob(".results*.staging-*"))
    top = json.loads((out / "summary.json").read_text())
    assert set(top["studies"]) == {"paper", "retuned"} and top["quick"] is True
    scn = scenario.build(config.with_overrides(config.Config(), [config.parse_override(o) for o in SMALL_JOB[3::2]]))
    for study in ("paper", "retuned"):
        s = json.loads((out / study / "summary.json").read_text())
        assert s["quick"] is True and s["study"] == study
        for name in C.CONTROLLER_NAMES:
            c = s["controllers"][name]
            for j in JOINTS:
                assert set(c["joints"][j]) == {
                    "rmse_deg",
                    "mae_deg",
                    "peak_error_deg",
                    "overshoot_pct",
                    "rise_time_s",
                    "settling_time_s",
                    "peak_torque_Nm",
                }
        a = s["alpha"]
        assert len(a["grid"]["alphas"]) == 11 and len(a["alpha_star_gd"]) == 3
        # the grid's argmin is what it reports, and the headline agrees with the study's file
        J = np.array([np.inf if x is None else x for x in a["grid"]["J"]])
        assert a["alpha_star_grid"] == pytest.approx(a["grid"]["alphas"][int(np.argmin(J))])
        assert top["studies"][study]["alpha_star_grid"] == a["alpha_star_grid"]
        # rollouts.gif where MuJoCo could render it here, else the summary says why not (one line)
        v = s["video"]
        assert (out / study / "rollouts.gif").is_file() == (v["file"] == "rollouts.gif")
        assert (v["file"] is None) == bool(v["skipped"]) and "\n" not in (v["skipped"] or "")
        # The reported PID J equals an independent numpy + native mj_step loop with the reported gains.
        w = s["weights"]
        J_native, ok = _native_pid_J(scn.plant, s["gains"]["PID"], scn.trajectory, w["w1_per_rad"], w["w2_per_N2m2s"])
        pid = s["controllers"]["PID"]
        assert pid["diverged"] == (not ok)
        if ok:
            assert pid["J"] == pytest.approx(J_native, rel=1e-9)
    tested = {study: json.loads((out / study / "summary.json").read_text())["ensemble"] for study in top["studies"]}
    assert "PID (ensemble-tuned search)" in tested["retuned"]["test_results"]
    assert "PID (ensemble-tuned search)" not in tested["paper"]["test_results"]
    scales = json.loads((out / "retuned" / "summary.json").read_text())["gains"]["PID_ensemble_tuned_scale_vs_paper"]
    assert set(scales) == {"kp_ki", "kd"} and len(scales["kd"]) == 3
    md = (out / "retuned" / "tables.md").read_text()
    assert "Paper vs sts_jax" in md and "--quick run" in md and "wearer 75 kg, 1.75 m" in md


@pytest.mark.parametrize("study", ["paper", "retuned"])
def test_committed_results_match_a_rerun_of_their_alpha_grid(study):
    """A cheap slice of the committed results, recomputed: 11 points of the alpha grid from the gains the
    summary reports. Stale numbers fail here."""
    root = Path(__file__).resolve().parent.parent
    s = json.loads((root / "results" / study / "summary.json").read_text())
    cfg = config.load(root / "tuning" / f"{study}.toml")
    scn = scenario.build(cfg)
    g = s["gains"]
    part = C.PIDParams(*(presets.per_joint(tuple(g["Hybrid_PID_part"][k])) for k in ("kp", "ki", "kd")))
    lq = g["LQR"]
    lin = L.linearize(scn.sim, scn.plant_params, scn.q_op)
    lqr = L.design_lqr(
        lin, presets.per_joint(tuple(lq["Q11"])), presets.per_joint(tuple(lq["Q22"])), presets.per_joint(tuple(lq["R"]))
    )
    np.testing.assert_allclose(np.diag(np.asarray(lqr.K)[:, :6])[:3], lq["K_position_diag_Nm_per_rad"], rtol=1e-9)
    a = s["alpha"]["grid"]
    idx = list(range(0, len(a["alphas"]), 10))
    ev = tuning.Evaluator(scn, C.hybrid(), chunk=len(idx))
    costs = tuning.alpha_grid_search(ev, tuning.as_hybrid(0.5, part, lqr), np.asarray(a["alphas"])[idx])
    J = costs.J(*scn.weights)
    committed = np.array([np.inf if a["J"][i] is None else a["J"][i] for i in idx])
    np.testing.assert_allclose(J, committed, rtol=1e-9)
    if study == "retuned":  # the retuned study reproduces the first release's alpha* (0.03 on its grid)
        assert abs(s["alpha"]["alpha_star_grid"] - 0.03) <= 0.01


def test_cli_rejects_bad_config(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[alpha_grid]\nstep = 2.0\n")
    assert tune.main(["--config", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert "alpha_grid.step" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_paper_protocol_grid_and_gradient_descent_agree():
    """The paper protocol (Table 3 gains fixed, LQR from the paper's Q and R, tracking-first J): J(alpha) has
    an interior optimum, and gradient descent from both sides finds the grid's (the 21-point grid is this
    test's, so "agree" means within its step). On the planar backend, as above."""
    cfg = config.load(Path(__file__).resolve().parent.parent / "tuning" / "paper.toml")
    cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, backend="planar"))
    scn = scenario.build(cfg)
    lin = L.linearize(scn.sim, scn.plant_params, scn.q_op)
    base = tuning.as_hybrid(0.5, presets.paper_pid("hybrid_pid"), L.design_lqr(lin, *presets.paper_lqr_weights()))
    ev = tuning.Evaluator(scn, C.hybrid(), chunk=21)
    alphas = np.linspace(0.0, 1.0, 21)
    J = tuning.alpha_grid_search(ev, base, alphas).J(*scn.weights)
    a_grid = alphas[int(np.argmin(J))]
    assert 0.2 < a_grid < 0.9 and J[int(np.argmin(J))] < J[-1]
    assert np.isinf(J[0])  # alpha = 0 is the Hybrid's PID part alone: it cannot hold the wearer
    paths = descent.alpha_gradient_descent(ev, base, [0.5, 0.9], *scn.weights, learning_rate=0.3, steps=12)
    for p in paths:
        assert abs(p.best_alpha - a_grid) <= 0.05  # the grid's step
    assert abs(paths[0].best_alpha - paths[1].best_alpha) < 0.02


def test_auto_gradient_mode_is_forward_for_few_parameters_and_reverse_for_many(monkeypatch):
    """The modes' agreement on a rollout is the benchmark's test (tests/test_bench.py, all three modes and the
    checkpointed rollout); here the rule that picks one, on a scalar's and on the full gains' pytrees, on a
    CPU and on a GPU (more parameters in forward mode there)."""
    f = lambda th: jnp.sum(jnp.stack([jnp.sum(x**2) for x in jax.tree.leaves(th)]))  # noqa: E731
    alpha, many = jnp.asarray(0.3), {"K": jnp.ones((6, 12)), "alpha": jnp.asarray(0.5)}
    assert descent.gradient_mode(alpha) == "forward" and descent.gradient_mode(many) == "reverse"
    assert descent.gradient_mode(jnp.ones(descent.FORWARD_MODE_MAX_PARAMS)) == "forward"
    assert descent.gradient_mode(jnp.ones(descent.FORWARD_MODE_MAX_PARAMS + 1)) == "reverse"
    assert descent.gradient_mode(many, "forward") == "forward"
    gains = jnp.ones(37)  # the full-gain study's parameters
    assert descent.gradient_mode(gains) == "reverse"
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert descent.gradient_mode(gains) == "forward" and descent.gradient_mode(many) == "reverse"
    assert descent.gradient_mode(jnp.ones(descent.FORWARD_MODE_MAX_PARAMS_GPU + 1)) == "reverse"
    assert descent.gradient_mode(gains, "reverse") == "reverse"
    monkeypatch.undo()
    for mode in ("auto", "forward", "reverse"):  # each mode's value and gradient of a closed form
        v, g = descent.value_and_grad_fn(f, many, mode)(many)
        assert float(v) == 72.25 and np.all(np.asarray(g["K"]) == 2.0) and float(g["alpha"]) == 1.0
    with pytest.raises(ValueError, match="unknown gradient mode"):
        descent.value_and_grad_fn(f, alpha, "sideways")


@pytest.mark.parametrize(
    "edit, message",
    [
        ({"scenario": {"model": "missing.xml"}}, "scenario.model: MJCF file not found"),
        ({"run": {"paper_preset_plants": ["human_exo", "nope.xml"]}}, "run.paper_preset_plants"),
        ({"scenario": {"reference": "no_such_motion.csv"}}, "scenario.reference: reference file not found"),
        ({"scenario": {"reference": "walk.txt"}}, "scenario.reference"),
    ],
)
def test_cli_input_errors_are_one_line_before_any_rollout(tmp_path, capsys, edit, message):
    (tmp_path / "walk.txt").write_text("time,hip,knee,ankle\n0,0,0,0\n1,1,1,1\n")  # too few rows
    lines = []
    for section, values in edit.items():
        lines.append(f"[{section}]")
        for k, v in values.items():
            lines.append(f"{k} = {json.dumps(v)}")
    cfg = tmp_path / "c.toml"
    cfg.write_text("\n".join(lines) + "\n")
    assert tune.main(["--config", str(cfg), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert str(cfg) in err[0] and not (tmp_path / "r").exists()


def test_cli_refuses_an_output_path_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "results.txt"
    f.write_text("mine")
    cfg = tmp_path / "c.toml"
    cfg.write_text("")
    assert tune.main(["--config", str(cfg), "--out", str(f)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err and f.read_text() == "mine"


def test_gradient_descent_rejects_a_step_into_a_diverged_rollout(small_problem, monkeypatch):
    """J = (theta - 2)^2 where the rollout survives (theta < 1) and +inf beyond: steps past 1 are rejected
    and retried at half length, so the descent creeps up to the boundary and never accepts a diverged point."""
    ev, _ = small_problem

    def fake(theta, extra, w1, w2, *arrays, static, to_params, mode):
        J = jnp.where(theta < 1.0, (theta - 2.0) ** 2, jnp.inf)
        return J, jnp.where(theta < 1.0, 2.0 * (theta - 2.0), 0.0)

    monkeypatch.setattr(descent, "_batch_value_and_grad", fake)
    (path,) = descent.gradient_descent(ev, lambda th: th, jnp.zeros(1), 1.0, 0.0, learning_rate=0.3, steps=15)
    rejected = ~np.isfinite(path.J)
    assert rejected.any()  # it did try to step past the boundary
    assert np.all(path.theta[~rejected] < 1.0)
    assert 0.9 < float(path.theta[path.best_index]) < 1.0
    (stuck,) = descent.gradient_descent(ev, lambda th: th, jnp.full(1, 1.5), 1.0, 0.0, learning_rate=0.3, steps=3)
    assert np.all(np.isinf(stuck.J)) and np.all(stuck.theta == 1.5)  # a start that diverges cannot move


def test_a_run_in_which_the_tuned_controller_diverged_fails(tmp_path, capsys):
    """Every rollout of this scenario falls (a 150 kg wearer: the knee needs more than its 200 N m motor); a
    small problem (the planar backend, a 1 s rise, 2 ensemble members): what is under test is the job's verdict."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'[scenario]\nname = "weak"\nbackend = "planar"\nreference = "{REFERENCE}"\nmotion_duration_s = 1.0\n'
        "hold_s = 0.2\n[ensemble]\nsize = 2\n[wearer]\nbody_mass_kg = 150.0\n[pid_tuning]\nenabled = false\n"
        '[lqr]\nrule = "paper"\nq_scale = [1.0]\n[hybrid]\npid_part = "paper"\n[alpha_grid]\nstep = 0.5\n'
        "[gradient]\nsteps = 1\n[weight_sweep]\npoints = 2\n[run]\nbatch_chunk = 3\n"
    )
    from sts_jax import job

    out = job.run(config.load(cfg), None, tmp_path / "r")
    s, fails = out.summary, job.failures(out)
    assert s["alpha"]["grid"]["diverged"] == [True, True, True]
    assert s["alpha"]["alpha_star_grid"] is None and s["alpha"]["grid"]["alpha_star"] is None  # not 0.0
    assert fails and "every rollout of the alpha grid diverged" in fails[0]
    assert all(x == float("inf") for x in s["alpha"]["grid"]["J"])
    # no alpha* to take: the study's Hybrid is the paper's blend (not alpha 0, the PID part alone)
    out.files["controllers/Hybrid.json"](tmp_path / "Hybrid.json")
    assert json.loads((tmp_path / "Hybrid.json").read_text())["alpha"] == 0.65


def test_cli_lists_the_required_names_for_a_custom_model(tmp_path, capsys):
    """A renamed joint, or feet renamed away (every study reports outcomes over the feet): one line naming the
    config, the key and what a model must name, before any rollout."""
    from sts_jax.plant import model

    renamed = tmp_path / "renamed.xml"
    renamed.write_text(model.mjcf_path("human_exo").read_text().replace('name="knee_r" axis', 'name="knee" axis'))
    footless = tmp_path / "footless.xml"
    footless.write_text(model.mjcf_path("exo").read_text().replace("exo_foot_", "exo_sole_"))
    for xml, problem in ((renamed, "renamed.xml has no joint 'knee_r'"), (footless, "has no foot geometry")):
        cfg = tmp_path / "c.toml"
        cfg.write_text(f'[scenario]\nmodel = "{xml.name}"\n')
        assert tune.main(["--config", str(cfg), "--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: {cfg}: scenario.model: ") and problem in err[0], err
        assert err[0].endswith(model.MJCF_REQUIREMENTS) and not (tmp_path / "r").exists()


class _Stop(Exception):
    """Raised by the stand-in for ``job.run``: the run stops after the preflight, with what it would run."""


def _capture_run(monkeypatch) -> dict:
    from sts_jax import job

    seen: dict = {}

    def run(cfg, label, out_dir, progress, quick=False, plan=None):
        seen.update(cfg=cfg, plan=plan)
        raise _Stop

    monkeypatch.setattr(job, "run", run)
    return seen


def test_cli_set_overrides_reach_the_run(tmp_path, monkeypatch):
    """``--set`` (repeatable) sets keys of the --config file, or of both default studies, validated like the
    file; ``--seed`` still applies after it. No study runs here: ``job.run`` is replaced."""
    seen = _capture_run(monkeypatch)
    sets = ["--set", "alpha_grid.step=0.05", "--set", "gradient.starts=[0.3, 0.7]", "--set", "run.seed=4"]
    with pytest.raises(_Stop):
        tune.main(["--config", "paper", *sets, "--seed", "9", "--out", str(tmp_path / "r")])
    cfg = seen["cfg"]
    assert cfg.scenario.name == "paper" and cfg.alpha_grid.step == 0.05 and cfg.gradient.starts == (0.3, 0.7)
    ((path, planned),) = seen["plan"]
    assert cfg.run.seed == 9 and planned == cfg and path.resolve() == (config.config_dir() / "paper.toml").resolve()
    with pytest.raises(_Stop):
        tune.main(["--set", "weights.w2_per_N2m2s=2e-6", "--quick", "--out", str(tmp_path / "r")])
    assert seen["cfg"] is None and [c.scenario.name for _, c in seen["plan"]] == ["paper", "retuned"]
    assert all(c.weights.w2_per_N2m2s == 2e-6 and c.alpha_grid.step == 0.1 for _, c in seen["plan"])  # quick too


@pytest.mark.parametrize(
    "args, message",
    [
        (["--set", "weights.w3=1"], "error: --set weights.w3=1: unknown key weights.w3; [weights] accepts"),
        (["--config", "paper", "--set", "alpha_grid.step=2"], "error: --set alpha_grid.step=2: alpha_grid.step must"),
        (["--set", "gradient.steps"], "error: --set gradient.steps: expected section.key=value"),
    ],
)
def test_cli_a_bad_set_is_one_line_before_any_work(tmp_path, args, message):
    """Refused while the arguments are parsed: one line, exit 2, nothing written, JAX never imported."""
    code = (
        "import sys; from sts_jax import tune; rc = tune.main(sys.argv[1:]); "
        "assert 'jax' not in sys.modules, 'jax imported'; sys.exit(rc)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *args, "--out", str(tmp_path / "r")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    err = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(err) == 1 and err[0].startswith(message), out.stderr[-1500:]
    assert not (tmp_path / "r").exists()


def test_cli_a_set_the_default_studies_refuse_stops_before_any_rollout(tmp_path, capsys, monkeypatch):
    _capture_run(monkeypatch)  # never reached
    assert tune.main(["--set", "weights.w1_per_rad=-1", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --set weights.w1_per_rad=-1: weights.w1_per_rad must be >= 0, got -1.0"]
    assert tune.main(["--set", "scenario.name=mine", "--out", str(tmp_path / "r")]) == 2
    assert "would share the name 'mine'" in capsys.readouterr().err and not (tmp_path / "r").exists()
