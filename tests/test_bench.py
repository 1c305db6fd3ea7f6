"""The benchmark (``python -m sts_jax.bench``): its tiny configuration end to end through the library.

Speed is reported, never asserted: these tests check that every section is there with finite numbers, that
the native baselines reproduce the package's trajectory and that the gradient modes agree.
"""

import json
import math

import jax
import numpy as np
import pytest

from sts_jax import bench


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    assert jax.config.read("jax_enable_x64")  # tests/conftest.py: the tiny run is float64
    out = tmp_path_factory.mktemp("bench") / "tiny.json"
    res = bench.run(bench.tiny_config(), out=out)
    return res, json.loads(out.read_text())


def _positive(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _timing_ok(t: dict) -> None:
    for key in ("median_s", "compile_s", "compile_total_s", "first_call_s"):
        assert _positive(t[key]), (key, t[key])
    assert t["times_s"] and all(_positive(x) for x in t["times_s"])
    assert _positive(t["memory"]["peak"]) and _positive(t["bytes_per_rollout"])


def test_the_json_has_every_section(tiny):
    res, data = tiny
    assert data["schema"] == bench.SCHEMA and data["tiny"] is True and data["dtype"] == "float64"
    for section in (
        "config",
        "machine",
        "versions",
        "problem",
        "throughput",
        "gradients",
        "memory",
        "native",
        "ratios",
        "drift",
        "throughput_reduced",
        "ensemble",
        "stage_times_s",
        "wall_time_s",
    ):
        assert data.get(section), section
    assert data["finished"] is True and data["not_measured"] == 0 and bench.marks(data) == []
    assert data["machine"]["device_kind"] and data["machine"]["cpu_model"] is not None
    for pkg in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "numpy"):
        assert data["versions"][pkg], pkg
    backends = data["problem"]["backends"]
    assert len(backends) == 1 and data["batches"] == [1, 4] and data["problem"]["steps"] == 200
    b = backends[0]
    for B in ("1", "4"):
        t = data["throughput"][b][B]
        _timing_ok(t)
        assert _positive(t["rollouts_per_s"]) and _positive(t["steps_per_s"]) and t["diverged_lanes"] == 0
        for k, v in data["ratios"][b][B].items():
            assert _positive(v), k
    g = data["gradients"][b]["B1"]
    assert g["n_params_gains"] == bench.N_GAINS
    for name in (
        "J_alpha",
        "alpha_reverse",
        "alpha_reverse_checkpoint",
        "alpha_forward_mode",
        "J_gains",
        "gains_reverse",
        "gains_forward",
    ):
        _timing_ok(g[name])
    for k, v in g["ratios_to_forward"].items():
        assert k == "note" or _positive(v), k
    for label in ("forward", "reverse", "reverse_checkpoint"):
        assert _positive(data["memory"][b]["B1"][label]["bytes_per_rollout"]), label
    for which in ("detailed", "fused"):
        assert _positive(data["native"][which]["python_loop"]["steps_per_s"])
        for B in ("1", "4"):
            assert _positive(data["native"][which]["mujoco_rollout"][B]["steps_per_s"])
    d = data["drift"]
    assert d["float32"]["dtype"] == "float32" and d["float64"]["dtype"] == "float64"
    for part in ("own_design", "same_gains"):
        for k in ("max_abs_dq_deg", "J_abs_diff", "J_rel_diff"):
            assert math.isfinite(d[part][k]) and d[part][k] >= 0, (part, k)
        assert d[part]["max_abs_dq_deg"] < 5.0  # float32 drifts, but it is the same motion
    assert res["out"].endswith("tiny.json")
    table = bench.format_table(res)
    assert "rollouts/s" in table and "mujoco.rollout" in table and "float32" in table
    assert "reduced" in table and "Ensemble cost" in table and "Stage times" in table


def test_native_baselines_reproduce_the_package_trajectory(tiny):
    res, _ = tiny
    b = res["problem"]["backends"][0]
    for which in ("detailed", "fused"):
        nat = res["native"][which]
        assert nat["python_loop"]["max_abs_dq_rad"][b] < 1e-9
        assert nat["python_loop"]["max_abs_dtau_Nm"][b] < 1e-6
        for B in ("1", "4"):
            assert nat["mujoco_rollout"][B]["max_abs_dq_rad"] < 1e-9


def test_gradient_modes_agree(tiny):
    res, _ = tiny
    b = res["problem"]["backends"][0]
    a = res["gradients"][b]["B1"]["agreement"]
    assert a["max_rel_diff"] < 1e-8
    for k in (
        "alpha_reverse_vs_forward_mode",
        "alpha_reverse_vs_checkpoint",
        "gains_reverse_vs_forward",
    ):
        assert a[k] < 1e-8, k
    # the all-gains path (LQR designed inside the graph) and the alpha path agree on dJ/dalpha too
    assert a["gains_path_alpha_component_vs_alpha_reverse"] < 1e-6
    g = res["gradients"][b]["B1"]["values"]["dJ_dalpha_reverse"][0]
    assert math.isfinite(g) and g != 0.0


def test_cli_help(capsys):
    with pytest.raises(SystemExit) as e:
        bench.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--tiny", "--batches", "--backends", "--dtype", "--steps", "--repeats", "--out"):
        assert opt in out


def test_cli_arguments_become_a_config():
    args = bench.parser().parse_args(["--tiny", "--batches", "1,8", "--steps", "50", "--no-drift"])
    cfg = bench.config_from_args(args, "float64")
    assert cfg.tiny and cfg.batches == (1, 8) and cfg.steps == 50 and not cfg.drift and cfg.max_backends == 1
    args = bench.parser().parse_args(
        ["--reduce", "--steps-at", "64:500", "--ensemble", "0", "--grad-modes", "gains_reverse", "--no-native"]
    )
    cfg = bench.config_from_args(args, "float64")
    assert cfg.reduce and cfg.steps_for(64) == 500 and cfg.steps_for(16) == 4000 and cfg.ensemble_sizes == ()
    assert not cfg.runs("ensemble") and not cfg.runs("native") and cfg.runs("throughput")
    assert bench.grad_modes(cfg) == ("J_gains", "gains_reverse")  # the J the ratio divides by is added
    for bad in (["--grad-modes", "sideways"], ["--sections", "native,throughput"], ["--ensemble", "-3"]):
        with pytest.raises(ValueError):
            bench.config_from_args(bench.parser().parse_args(bad), "float64")
    args = bench.parser().parse_args(["--backends", "mjx"])
    cfg = bench.config_from_args(args, "float32")
    assert cfg.backends == ("mjx",) and cfg.max_backends is None and cfg.dtype == "float32" and cfg.steps == 4000
    with pytest.raises(SystemExit):
        bench.parser().parse_args(["--backends", "bullet"])
    with pytest.raises(ValueError, match="jax_enable_x64"):
        bench.setup(bench.tiny_config(dtype="float32"))


def test_dtype_both_runs_float32_in_a_child_with_its_own_file():
    from pathlib import Path

    argv = ["--tiny", "--dtype", "both", "--out", "r/x.json", "--batches=1,2"]
    assert bench.float32_child_argv(argv, Path("r/x_float32.json")) == [
        "--tiny",
        "--batches=1,2",
        "--out",
        "r/x_float32.json",
        "--dtype",
        "float32",
        "--no-drift",
    ]
    assert bench.float32_child_argv(["--dtype=both", "--steps", "10"], None) == [
        "--steps",
        "10",
        "--dtype",
        "float32",
        "--no-drift",
    ]


def test_reduced_path_equals_the_full_records_path(tiny):
    """The lanes reduced inside the compiled function score as the full records do, and store no records."""
    res, data = tiny
    b = res["problem"]["backends"][0]
    steps = data["problem"]["steps"]
    for B in ("1", "4"):
        full, red = data["throughput"][b][B], data["throughput_reduced"][b][B]
        _timing_ok(red)
        assert red["steps"] == full["steps"] == steps and len(red["J_lanes"]) == int(B)
        assert red["diverged"] == full["diverged"] and red["diverged_lanes"] == full["diverged_lanes"] == 0
        # XLA may fuse the loop differently once the records are dead code: the last bit can differ
        np.testing.assert_allclose(red["J_lanes"], full["J_lanes"], rtol=1e-12, atol=0)
        # the records alone (q, q', tau: 18 numbers a step) outweigh the reduced executable's whole peak
        assert red["bytes_per_rollout"] < steps * 18 * 8 < full["bytes_per_rollout"]


def test_ensemble_section_times_the_three_controllers(tiny):
    res, data = tiny
    b = res["problem"]["backends"][0]
    e = data["ensemble"][b]["N4"]
    assert e["members"] == 4 and e["steps"] == data["problem"]["steps"] and e["controllers"] == ["PID", "LQR", "Hybrid"]
    for key in ("sample_s", "first_call_s", "evaluation_warm_s", "cold_total_s", "rollouts_per_s", "steps_per_s"):
        assert _positive(e[key]), key
    assert math.isfinite(e["compile_s"]) and e["compile_s"] >= 0
    for c in e["controllers"]:
        assert _positive(e["warm_s"][c]) and e["outcomes"][c]["members"] == 4
        assert 0.0 <= e["outcomes"][c]["stand_rate"] <= 1.0
    st = data["stage_times_s"]
    for section in ("setup", "gradients", "throughput", "native", "ensemble", "drift"):
        assert _positive(st[section]["wall_s"]), section
    for section in ("gradients", "throughput", "ensemble"):
        assert _positive(st[section]["compile_s"]) and _positive(st[section]["execute_s"]), section


def test_a_partial_document_reads_and_prints(tiny):
    """What a run stopped early leaves (marks instead of results) still prints, and the GPU runner reads it."""
    import copy

    from sts_jax.bench import gpu

    _, data = tiny
    b = data["problem"]["backends"][0]
    part = copy.deepcopy(data)
    part["finished"] = False
    part["throughput_reduced"][b]["4"] = bench.NOT_MEASURED
    part["gradients"][b]["B1"]["gains_reverse"] = bench.NOT_MEASURED
    part["ensemble"][b]["N4"] = "failed: XlaRuntimeError: RESOURCE_EXHAUSTED"
    part["native"], part["drift"] = bench.NOT_MEASURED, bench.NOT_MEASURED
    table = bench.format_table(part)
    assert "STOPPED" in table and bench.NOT_MEASURED in table and "RESOURCE_EXHAUSTED" in table
    assert "5 planned measurements not made" in table and len(bench.marks(part)) == 5
    head = gpu.headline(part)
    assert head["throughput"][b]["reduced"]["4"] == bench.NOT_MEASURED
    assert _positive(head["throughput"][b]["reduced"]["1"]["steps_per_s"])
    assert head["ensemble"][b]["N4"].startswith("failed")


def test_session_marks_what_the_deadline_stopped():
    slots: dict = {}
    saved = []
    s = bench.Session(bench.Deadline(None), lambda: saved.append(dict(slots)))
    assert s.attempt(slots, "a", lambda: {"x": 1}) == {"x": 1}
    assert saved[0]["a"].startswith("not measured: started")  # the mark a killed process leaves
    with pytest.raises(ZeroDivisionError):
        s.attempt(slots, "b", lambda: 1 / 0)
    s.keep_going = True
    assert s.attempt(slots, "b", lambda: 1 / 0).startswith("failed: ZeroDivisionError")
    s.deadline = bench.Deadline(0.0)
    bench.plan(slots, ["a", "c"])
    assert slots["a"] == {"x": 1} and slots["c"] == bench.NOT_MEASURED
    assert s.attempt(slots, "c", lambda: {"x": 2}) == bench.NOT_MEASURED


def test_gpu_runner_plan_is_valid_and_fits_its_budget():
    from sts_jax.bench import gpu

    steps = gpu.plan("nvidia-h100", shrink=False)
    assert [s.name for s in steps] == ["tiny", "float32", "float64"]
    assert len({s.out for s in steps}) == 3 and all(s.out.endswith(".json") for s in steps)
    cfgs = {}
    for s in steps:
        args = bench.parser().parse_args([*s.argv, "--deadline", "100", "--out", "x.json"])
        cfgs[s.name] = bench.config_from_args(args, args.dtype)
    c = cfgs["float64"]
    assert c.dtype == "float64" and c.backends == ("mjx", "planar") and c.batches == (1, 4096, 65536)
    assert c.full_batches() == (1,) and c.reduced_batches() == (1, 4096, 65536)
    assert c.steps_for(4096) == 4000 and c.steps_for(65536) == 1000 and c.ensemble_sizes == (64, 10000)
    assert c.grad_batch == 64 and c.keep_going and c.deadline_s == 100 and not c.runs("native")
    assert cfgs["float32"].sections.index("gradients") < cfgs["float32"].sections.index("ensemble")
    assert c.sections.index("ensemble") < c.sections.index("gradients")
    # each step's time is a share of what is left; the shares never exceed the budget
    left, total = 390.0, 0.0
    names = [s.name for s in steps]
    for i, name in enumerate(names):
        t = gpu.step_time(name, left, names[i:])
        total += t
        left -= t
    assert total <= 390.0 + 1e-9 and gpu.step_time("tiny", 390.0, names) <= gpu.CAPS_S["tiny"]


def test_gpu_runner_stops_a_child_at_its_limit(tmp_path):
    from sts_jax.bench import gpu

    rc, wall = gpu._run_child(["--tiny", "--out", str(tmp_path / "x.json")], 1.0)
    assert rc is None and wall < 60.0 and not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(("field", "value"), [("alpha", float("nan")), ("alpha", 7.0), ("deadline_s", float("inf"))])
def test_bench_refuses_a_value_out_of_range_before_any_work(field, value):
    """``--alpha nan`` ran 38 s and crashed in the table writer; ``--alpha 7`` was accepted."""
    from sts_jax.bench.problem import BenchConfig

    with pytest.raises(ValueError, match=f"^{field} must be"):
        BenchConfig(**{field: value})
