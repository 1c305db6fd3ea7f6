"""The benchmark (``python -m sts_jax.bench``): its tiny configuration end to end through the library.

Speed is reported, never asserted: these tests check that every section is there with finite numbers, that
the native baselines reproduce the package's trajectory and that the gradient modes agree.
"""

import json
import math

import jax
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
        "wall_time_s",
    ):
        assert data.get(section), section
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
        "gains_jvp",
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
    for k in ("alpha_reverse_vs_forward_mode", "alpha_reverse_vs_checkpoint", "gains_reverse_dot_v_vs_jvp"):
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
