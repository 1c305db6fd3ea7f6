"""Results you can trust: one staged swap per run (signals, locks, stale files), checked inputs, one-line errors."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sts_jax import scenario, tune
from sts_jax.config import loader as config
from sts_jax.controllers import presets
from sts_jax.controllers.base import check_params
from sts_jax.controllers.pid_lqr import HybridParams, LQRParams
from sts_jax.plant import mjcf_build, model
from sts_jax.report import write

ROOT = Path(__file__).resolve().parent.parent


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _text(s: str):
    return lambda path: path.write_text(s)


def test_a_run_replaces_what_the_previous_run_owned_and_nothing_else(tmp_path):
    out = tmp_path / "r"
    write.write_run(out, {"run": 1}, {"a.txt": _text("a"), "paper/fig.txt": _text("f"), "paper/x.txt": _text("x")})
    (out / "mine.txt").write_text("a user's own file")
    write.write_run(out, {"run": 2}, {"b.txt": _text("b"), "paper/fig.txt": _text("g")})
    tree = _tree(out)
    assert json.loads(tree["summary.json"]) == {"run": 2}
    assert "a.txt" not in tree and "paper/x.txt" not in tree  # the earlier study's files are gone
    assert tree["paper/fig.txt"] == b"g" and tree["b.txt"] == b"b" and tree["mine.txt"] == b"a user's own file"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".r.")]  # no staging folder, no lock file


def test_a_failing_renderer_leaves_the_previous_tree_byte_for_byte(tmp_path):
    out = tmp_path / "r"
    write.write_run(out, {"run": 1}, {"a.txt": _text("a")})
    before = _tree(out)

    def boom(path):
        raise RuntimeError("renderer failed")

    with pytest.raises(RuntimeError):
        write.write_run(out, {"run": 2}, {"a.txt": _text("new"), "b.txt": boom})
    assert _tree(out) == before


def test_a_second_run_into_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "r"
    with write.locked(out), pytest.raises(write.OutputBusy, match="another run"):
        write.write_run(out, {}, {})
    assert not (tmp_path / ".r.lock").exists()  # removed when the holder is done
    with write.locked(out):  # and the next run takes it anew
        assert (tmp_path / ".r.lock").read_text() == str(os.getpid())


def test_a_second_run_is_refused_before_it_computes_anything(tmp_path, monkeypatch):
    from sts_jax import job, studies

    computed = []
    monkeypatch.setattr(studies, "run", lambda *a, **k: computed.append(1))
    out = tmp_path / "r"
    with write.locked(out), pytest.raises(write.OutputBusy, match="another run"):
        job.run(None, None, out, plan=[])
    assert not computed


def test_the_output_folder_is_checked_before_any_work(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(write.OutputError, match="is not a folder"):
        write.check_writable(tmp_path / "file" / "out")
    with pytest.raises(write.OutputError, match="exists and is not a folder"):
        write.check_writable(tmp_path / "file")
    write.check_writable(tmp_path / "new" / "deeper")
    assert not (tmp_path / "new").exists()  # the probe leaves nothing behind


WRITER = textwrap.dedent("""
    import signal, sys, time
    from pathlib import Path
    from sts_jax.report import write
    signal.signal(signal.SIGTERM, lambda *a: sys.exit(143))  # as the CLI handles it
    out, run = Path(sys.argv[1]), int(sys.argv[2])
    def slow(text):
        def render(path):
            print("render", flush=True)
            time.sleep(0.4)
            path.write_text(text)
        return render
    files = {f"f{i}.txt": slow(f"{run}-{i}") for i in range(4)}
    files.update({f"paper/f{i}.txt": slow(f"{run}-p{i}") for i in range(2)})
    write.write_run(out, {"run": run}, files)
    print("swapped", flush=True)
    time.sleep(5)
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("after_renders", [0, 3, 6])
def test_a_signal_at_any_point_leaves_the_old_tree_or_the_new_one(tmp_path, sig, after_renders):
    out = tmp_path / "r"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    subprocess.run(
        [sys.executable, "-c", WRITER, str(out), "1"], env=env, check=True, timeout=120, stdout=subprocess.DEVNULL
    )
    old = _tree(out)
    with subprocess.Popen(
        [sys.executable, "-c", WRITER, str(out), "2"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    ) as proc:
        seen, line = 0, ""
        while seen < after_renders + 1:
            line = proc.stdout.readline()
            seen += line.startswith(("render", "swapped"))
        if after_renders == 6:
            while not line.startswith("swapped"):
                line = proc.stdout.readline()
        time.sleep(0.1)
        proc.send_signal(sig)
        proc.wait(timeout=60)
    new_tree = _tree(out)
    if after_renders < 6:
        assert new_tree == old
    else:
        assert json.loads(new_tree["summary.json"]) == {"run": 2} and new_tree["paper/f1.txt"] == b"2-p1"
    assert not [p for p in tmp_path.iterdir() if "staging" in p.name or "backup" in p.name or "swap" in p.name]


def test_a_custom_models_own_wearer_mass_and_stature_are_read(tmp_path):
    path = tmp_path / "heavy.xml"
    path.write_text(mjcf_build.human_exo_xml(body_mass=90.0, height=1.90))
    plant = model.load(str(path))
    assert plant.nominal_mass == pytest.approx(90.0, abs=1e-9)
    assert plant.nominal_height == pytest.approx(1.90, abs=1e-6)
    scn = scenario.build(
        config.from_dict(
            {"scenario": {"model": str(path), "backend": "planar"}, "wearer": {"body_mass_kg": 90.0, "height_m": 1.90}}
        )
    )
    exo = float(model.plant_mass(plant, scn.plant_params._replace(body_mass=jnp.asarray(0.0))))
    assert scn.plant_mass_kg == pytest.approx(90.0 + exo, abs=1e-9)
    assert float(scn.plant_params.height_scale) == pytest.approx(1.0, abs=1e-6)


def test_implausible_wearers_are_refused_unless_asked_for():
    with pytest.raises(config.ConfigError, match="wearer.height_m = 0.3 is outside the plausible range"):
        config.from_dict({"wearer": {"height_m": 0.3}})
    assert config.from_dict({"wearer": {"height_m": 0.3, "allow_implausible": True}}).wearer.height_m == 0.3


def test_control_parameters_are_checked_where_they_enter():
    pid = presets.paper_pid("pid")
    lqr = LQRParams(jnp.zeros((6, 12)), jnp.zeros(6))
    with pytest.raises(ValueError, match="kp must be finite and >= 0, got nan"):
        check_params(pid._replace(kp=pid.kp.at[0].set(jnp.nan)))
    with pytest.raises(ValueError, match="kd must be finite and >= 0"):
        check_params(pid._replace(kd=-pid.kd))
    with pytest.raises(ValueError, match=r"alpha must be in \[0, 1\], got 2.0"):
        check_params(HybridParams(jnp.asarray(2.0), pid, lqr))
    with pytest.raises(ValueError, match="lqr.K must be finite"):
        check_params(HybridParams(jnp.asarray(0.5), pid, lqr._replace(K=lqr.K.at[0, 0].set(jnp.inf))))
    assert check_params(HybridParams(jnp.asarray(1.0), pid, lqr)) is not None


def test_cli_input_errors_are_one_line_with_exit_2(tmp_path, capsys):
    utf16 = tmp_path / "u16.toml"
    utf16.write_bytes("[run]\nseed = 1\n".encode("utf-16"))
    cases = [
        (["--config", str(tmp_path)], "is a folder, not a config file"),
        (["--config", str(utf16)], "not a UTF-8 text file"),
        (["--seed", "99999999999999999999"], "--seed must be a whole number"),
        (["--config", str(tmp_path / "missing.toml")], "config file not found"),
    ]
    for argv, message in cases:
        assert tune.main(argv + ["--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()


def test_shipped_configs_can_be_named():
    assert tune._resolve_config(Path("robust")).name == "robust.toml"
    assert tune._resolve_config(Path("robust")).is_file()
    assert tune._resolve_config(Path("nothing_like_it")) == Path("nothing_like_it")
    # from the checkout, a shipped config is recorded as the repo path a summary can be compared with
    assert tune._resolve_config(Path("tvlqr")) == Path("tuning/tvlqr.toml")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.one_of(
        st.binary(max_size=200),
        st.text(max_size=200).map(str.encode),
        st.sampled_from(
            [
                b"[run]\nseed = -1\n",
                b"[wearer]\nbody_mass_kg = nan\n",
                b"[x]\n",
                b"[alpha_grid]\nstep = 0.3\n",
                b"\x00\x01",
                b"[ensemble]\nsize = 0\n",
            ]
        ),
    )
)
def test_fuzzed_configs_give_exit_0_or_a_one_line_exit_2(tmp_path, capsys, monkeypatch, data):
    from sts_jax import job

    ran = []
    monkeypatch.setattr(job, "preflight", lambda *a, **k: ran.append(1) or [])
    monkeypatch.setattr(job, "run", lambda *a, **k: (_ for _ in ()).throw(SystemExit(0)))
    path = tmp_path / "fuzz.toml"
    path.write_bytes(data)
    out = tmp_path / "out"
    try:
        code = tune.main(["--config", str(path), "--out", str(out)])
    except SystemExit as e:  # the run was reached: the input was valid
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code in (0, 2), (code, err)
    if code == 2:
        assert len(err) == 1 and err[0].startswith("error: "), err
    assert not out.exists()


def test_zero_lane_batches_are_empty_or_a_clear_error():
    from sts_jax.tuning import evaluator as tuning

    scn = scenario.build(config.from_dict({"scenario": {"backend": "planar"}}))
    from sts_jax.controllers.pid_lqr import pid

    ev = tuning.Evaluator(scn, pid())
    empty = jax.tree.map(lambda x: jnp.zeros((0,) + jnp.shape(x)), presets.paper_pid("pid"))
    costs = ev.costs(empty)
    assert costs.J(1.0, 1.0).shape == (0,)
    with pytest.raises(ValueError, match="the batch is empty"):
        ev.trajectories(empty)
    assert np.asarray(costs.diverged).dtype == bool


def test_quick_only_coarsens():
    q = config.from_dict({"gradient": {"steps": 2}, "alpha_grid": {"step": 0.5}}, quick=True)
    assert q.gradient.steps == 2 and q.alpha_grid.step == 0.5  # already coarser than the overlay: kept
    d = config.from_dict({}, quick=True)
    assert d.gradient.steps == config.QUICK["gradient"]["steps"]
    assert d.alpha_grid.step == config.QUICK["alpha_grid"]["step"]


def test_reference_sign_and_units_come_from_the_config(tmp_path):
    from sts_jax.reference import load as load_shipped

    ref = load_shipped()
    m = ref.motion
    path = tmp_path / "gait2392.csv"
    q = np.rad2deg(ref.q[m][:, :3]) * np.array([1.0, -1.0, 1.0])  # knee flexion negative, no unit suffix
    np.savetxt(
        path,
        np.column_stack([ref.t[m], q]),
        delimiter=",",
        header="time,hip_flexion,knee_angle,ankle_angle",
        comments="",
    )
    with pytest.raises(ValueError, match="scenario.reference_flip"):
        scenario.load_reference(config.from_dict({"scenario": {"reference": str(path), "reference_units": "deg"}}))
    cfg = config.from_dict({"scenario": {"reference": str(path), "reference_units": "deg", "reference_flip": ["knee"]}})
    back = scenario.load_reference(cfg)
    assert back.q[:, 1].max() > np.deg2rad(80)


def test_the_cli_resolves_configs_before_it_imports_mujoco():
    """MuJoCo picks its rendering backend when first imported: the CLI must parse, list and resolve configs
    first (the posture render needs the EGL backend chosen before the import)."""
    code = (
        "import sys; from pathlib import Path; from sts_jax import tune; tune._parser(); "
        "tune._resolve_config(Path('robust')); assert 'mujoco' not in sys.modules, 'mujoco imported'"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert out.returncode == 0, out.stderr[-1500:]


# ---- traced lanes, the sample rate under jit, asymmetric references ------------------------------------


def _short(scn, n=200):
    import dataclasses

    from sts_jax.loop.rollout import Trajectory

    f = scn.trajectory
    return dataclasses.replace(scn, trajectory=Trajectory(f.t[:n], f.q[:n], f.qd[:n], f.t_motion_end))


def test_invalid_lanes_of_a_traced_batch_are_neither_stands_nor_falls(planar_scenario):
    from sts_jax.controllers import linearize
    from sts_jax.controllers.pid_lqr import hybrid
    from sts_jax.tuning import evaluator as tuning

    scn = _short(planar_scenario)
    lqr = linearize.design_lqr(scn.linearization(), *presets.paper_lqr_weights())
    good = [tuning.as_hybrid(a, presets.paper_pid("hybrid_pid"), lqr) for a in (0.3, 0.8)]
    nan_kp = good[0]._replace(pid=good[0].pid._replace(kp=good[0].pid.kp.at[1].set(jnp.nan)))
    alpha_2 = good[1]._replace(alpha=jnp.asarray(2.0, lqr.K.dtype))
    negative_kd = good[1]._replace(pid=good[1].pid._replace(kd=-good[1].pid.kd))
    ev = tuning.Evaluator(scn, hybrid(), chunk=4)  # inside jit + vmap: check_params sees only tracers
    mixed = ev.costs(tuning.stack([good[0], nan_kp, alpha_2, good[1], negative_kd]))
    clean = ev.costs(tuning.stack(good))
    assert mixed.invalid.tolist() == [False, True, True, False, True]
    assert not mixed.diverged.any() and not clean.invalid.any()
    J = mixed.J(*scn.weights)
    assert np.isinf(J[[1, 2, 4]]).all() and np.isfinite(J[[0, 3]]).all()
    for field in ("rmse_total", "effort", "diverged"):  # the valid lanes, bit for bit
        assert getattr(mixed, field)[[0, 3]].tobytes() == getattr(clean, field).tobytes()
    # a search never picks an invalid lane, and the grid's best is the clean batch's
    assert tuning.grid_search(ev, tuning.stack([nan_kp, alpha_2]), *scn.weights)[1] == -1


def test_ensemble_statistics_count_invalid_members_apart():
    from sts_jax.studies import alpha_report
    from sts_jax.tuning import ensemble

    rmse_joint = np.tile(np.deg2rad([1.0, 1.0, 1.0, 3.0, 3.0, 3.0]), (4, 1))  # the left side tracks worse
    costs = ensemble.MemberCosts(
        rmse_total=np.deg2rad([2.0, 2.0, 9.0, 2.0]),
        effort=np.ones(4),
        diverged=np.array([False, True, False, False]),
        rmse_joint=rmse_joint,
        peak_torque=np.ones((4, 6)),
        saturated=np.zeros(4),
        invalid=np.array([False, False, True, False]),
    )
    s = ensemble.summary(costs, 1.0, 0.0, 0.5)
    assert (s["members"], s["falls"], s["invalid"]) == (4, 1, 1)
    assert s["stand_rate"] == pytest.approx(2 / 3)
    assert s["rmse_total_deg"]["worst"] == pytest.approx(2.0)  # the invalid member's 9 deg is not a number
    assert s["rmse_side_deg"]["r"]["median"] == pytest.approx(1.0)
    assert s["rmse_side_deg"]["l"]["median"] == pytest.approx(3.0)
    ens = {"cvar_level": 0.5, "test_results": {"Hybrid": s}}
    row = alpha_report.ensemble_rows(ens)[0]
    assert row["stand rate"] == "67% (2/3), 1 invalid"
    assert row["RMSE median right / left (deg)"] == "1 / 3"
    none = ensemble.summary(costs._replace(invalid=np.ones(4, bool)), 1.0, 0.0, 0.5)
    assert none["stand_rate"] is None and none["J"]["median"] is None and none["invalid"] == 4


def test_a_reference_at_the_wrong_rate_is_refused_under_jit(planar_scenario):
    from sts_jax.controllers.pid_lqr import pid
    from sts_jax.loop.rollout import Trajectory, rollout_closed_loop

    scn, n = planar_scenario, 20
    f = scn.trajectory
    right = Trajectory(f.t[:n], f.q[:n], f.qd[:n], f.t_motion_end)
    wrong = Trajectory(jnp.arange(n) * 2 * scn.sim.dt, f.q[:n], f.qd[:n], f.t_motion_end)
    assert wrong.sample_dt == pytest.approx(2e-3) and right._replace(tau_wearer=None).sample_dt == right.sample_dt

    @jax.jit
    def effort(traj):  # the trajectory is a traced argument: its times are tracers here
        return rollout_closed_loop(scn.sim, pid(), presets.paper_pid("pid"), scn.plant_params, traj).effort

    assert np.isfinite(effort(right))
    with pytest.raises(ValueError, match=r"^reference sampled every 0.002 s but the simulator steps 0.001 s; "):
        effort(wrong)


def _asymmetric_reference(tmp_path):
    from sts_jax.reference import load as load_shipped

    ref = load_shipped()
    m = ref.motion
    q = np.rad2deg(ref.q[m][:, :3])
    path = tmp_path / "asymmetric.csv"
    names = [f"{j}_{s}_deg" for s in ("r", "l") for j in ("hip_flexion", "knee_angle", "ankle_angle")]
    np.savetxt(
        path, np.column_stack([ref.t[m], q, 0.8 * q]), delimiter=",", header=",".join(["time", *names]), comments=""
    )
    return scenario.load_reference(config.from_dict({"scenario": {"reference": str(path)}}))


def test_an_asymmetric_reference_is_reported_per_side(tmp_path, capsys):
    from sts_jax.loop.rollout import Rollout
    from sts_jax.reference import load as load_shipped
    from sts_jax.report import tables as report
    from sts_jax.studies import alpha_report, alpha_summary

    ref = _asymmetric_reference(tmp_path)
    assert not ref.symmetric and load_shipped().symmetric
    n = 400
    q_ref = jnp.asarray(ref.q[:n])
    q = q_ref + jnp.deg2rad(jnp.array([1.0, 1.0, 1.0, 3.0, 3.0, 3.0]))  # the left side tracks worse
    zero = jnp.zeros((n, 6))
    sq = jnp.sum((q - q_ref) ** 2)
    out = Rollout(jnp.asarray(ref.t[:n]), q, zero, zero, q_ref, jnp.asarray(False), sq, 6.0 * n, 0.0, False)
    c = alpha_summary.controller_summary(out, float(ref.t[n - 1]), 1.0, 0.0)
    np.testing.assert_allclose(c["rmse_side_deg"]["r"], [1.0] * 3, rtol=1e-9)
    np.testing.assert_allclose(c["rmse_side_deg"]["l"], [3.0] * 3, rtol=1e-9)
    ctrl = {"PID": c, "LQR": c, "Hybrid": c}
    sides = report.sides_summary(ctrl, ref.symmetric)
    assert sides["differ"] and not sides["reference_symmetric"]
    assert sides["max_rmse_diff_deg"] == pytest.approx(2.0)
    note = report.paper_comparison_markdown(report.paper_comparison(ctrl), sides=sides)
    assert "are left/right symmetric" not in note and "the reference is left/right asymmetric" in note
    table = alpha_report.sides_markdown({"controllers": ctrl, "sides": sides})
    assert "| PID | left | 3.000 | 3.000 | 3.000 |" in table and "| PID | right | 1.000 |" in table
    study = {"alpha": {"alpha_star_grid": 0.5, "alpha_star_gd": [0.5]}, "controllers": ctrl, "sides": sides}
    tune._print_study("asym", study, ["PID"])
    printed = capsys.readouterr().out
    assert "right 1.00 / 1.00 / 1.00 left 3.00 / 3.00 / 3.00" in printed and "sides differ" in printed
    # symmetric sides (to rounding): the note and the CLI line as before
    same = {"PID": {**c, "joints": {**c["joints"], **{f"{j}_l": c["joints"][f"{j}_r"] for j in ("hip", "knee")}}}}
    same["PID"]["joints"]["ankle_l"] = {**c["joints"]["ankle_r"], "rmse_deg": c["joints"]["ankle_r"]["rmse_deg"] + 1e-9}
    sym = report.sides_summary(same, True)
    assert not sym["differ"] and report.side_note(sym) == report.SIDE_NOTE
    assert alpha_report.sides_markdown({"controllers": same, "sides": sym}) == ""


_PATH_PART = st.one_of(
    st.text(st.characters(exclude_characters="/\x00", exclude_categories=("Cs",)), min_size=1, max_size=12),
    st.sampled_from(["..", ".", "afile", "adir", "x" * 300, " ", "-", "~"]),
)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(_PATH_PART, min_size=1, max_size=4), st.sampled_from(["out", "config"]))
def test_fuzzed_paths_give_exit_0_or_a_one_line_exit_2(tmp_path, capsys, monkeypatch, parts, which):
    from sts_jax import job

    monkeypatch.setattr(job, "_check_inputs", lambda *a, **k: None)  # the plant and reference are not under test
    monkeypatch.setattr(job, "run", lambda *a, **k: (_ for _ in ()).throw(SystemExit(0)))
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir(exist_ok=True)
    good = tmp_path / "good.toml"
    good.write_text("[run]\nseed = 1\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    path = str(tmp_path.joinpath(*parts))
    argv = (
        ["--out", path, "--config", str(good)] if which == "out" else ["--config", path, "--out", str(tmp_path / "o")]
    )
    try:
        code = tune.main(argv)
    except SystemExit as e:  # the run was reached: the inputs were valid
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code in (0, 2), (code, err)
    if code == 2:
        assert len(err) == 1 and err[0].startswith("error: "), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # the checks leave nothing behind


def test_a_disk_that_fills_while_writing_is_one_line(tmp_path, capsys, monkeypatch):
    """ENOSPC while the results are written (after the whole run): one line, exit 1, not a traceback; another
    error of the run is not swallowed."""
    import errno

    from sts_jax import job

    monkeypatch.setattr(job, "preflight", lambda *a, **k: [])

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(job, "run", full)
    out = tmp_path / "out"
    assert tune.main(["--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: writing the results to {out}: No space left on device")

    def broken(*a, **k):
        raise OSError(errno.EBADF, "Bad file descriptor")

    monkeypatch.setattr(job, "run", broken)
    with pytest.raises(OSError, match="Bad file descriptor"):
        tune.main(["--out", str(out)])
