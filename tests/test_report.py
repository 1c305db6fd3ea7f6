"""Reporting stage: atomic writes, tables, paper comparison, figures (synthetic data; real human_exo)."""

import csv
import json
import math
import os

import mujoco
import numpy as np
import pytest

from sts_jax.plant.model import JOINT_TYPES, JOINTS, mjcf_path
from sts_jax.report import figures, posture
from sts_jax.report import tables as report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
NAN = float("nan")


def _summary(offset: float = 0.0, left_shift: float = 0.0) -> dict:
    """Synthetic summary: metric k of joint type i = 1 + i + 10 k + offset (+ left_shift on the left)."""
    joints = {}
    for j in JOINTS:
        jt, side = j.split("_")
        base = 1.0 + JOINT_TYPES.index(jt) + offset + (left_shift if side == "l" else 0.0)
        joints[j] = {m: base + 10 * k for k, m in enumerate(report.JOINT_METRICS)}
    return {"joints": joints, "rmse_total_deg": 1.5 + offset, "effort_N2m2s": 1e4, "J": 2.0, "diverged": False}


@pytest.fixture
def controllers():
    return {"PID": _summary(0.0), "LQR": _summary(0.5), "Hybrid": _summary(-0.5, left_shift=2.0)}


# ------------------------------------------------------------------------------------------- stage clock
def test_clock_splits_each_stage_into_compile_and_execute(tmp_path):
    """A stage that compiles reports its compile time within its wall time; the same call again (compiled)
    reports none; a jitted function traced inside another's trace counts once; write_run adds the files'
    rendering as a stage of the summary it writes."""
    import time

    import jax
    import jax.numpy as jnp

    from sts_jax.report.clock import Clock
    from sts_jax.report.write import write_run

    inner = jax.jit(lambda x: jnp.sin(x) * 2.0)
    outer = jax.jit(lambda x: jax.lax.fori_loop(0, 50, lambda i, y: inner(y) + 1.0, x))
    x = jnp.arange(64.0)
    clock = Clock()
    outer(x).block_until_ready()
    clock.mark("first_s")
    outer(x).block_until_ready()
    time.sleep(0.05)
    clock.mark("second_s")
    st = clock.stage_times()
    first, second = st["first_s"], st["second_s"]
    assert 0.0 < first["compile_s"] <= first["wall_s"] + 1e-3
    assert first["execute_s"] == pytest.approx(first["wall_s"] - first["compile_s"], abs=2e-3)
    assert second["compile_s"] == 0.0 and second["execute_s"] >= 0.05
    assert st["total_s"]["compile_s"] == pytest.approx(first["compile_s"], abs=2e-3)
    assert set(clock.wall_times()) == {"first_s", "second_s", "total_s"}

    write_run(tmp_path / "out", {"stage_times_s": st}, {"a.txt": lambda p: p.write_text("a")})
    written = json.loads((tmp_path / "out" / "summary.json").read_text())["stage_times_s"]
    assert set(written) == {"first_s", "second_s", "total_s", "write_files_s"}
    assert written["write_files_s"]["wall_s"] >= 0.0


# ------------------------------------------------------------------------------------------- atomic writes
def test_write_json_roundtrip_nan_to_null(tmp_path):
    p = tmp_path / "sub" / "s.json"
    obj = {
        "a": np.float32(1.5),
        "b": NAN,
        "c": np.array([1.0, np.inf, 2.0]),
        "d": (np.int64(3), True),
        "e": np.bool_(False),
        "f": {"g": -np.inf},
    }
    report.write_json(p, obj)
    text = p.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {
        "a": 1.5,
        "b": None,
        "c": [1.0, None, 2.0],
        "d": [3, True],
        "e": False,
        "f": {"g": None},
    }


def test_write_json_failure_keeps_previous_file(tmp_path):
    p = tmp_path / "s.json"
    report.write_json(p, {"v": 1})
    with pytest.raises(TypeError):
        report.write_json(p, {"v": 2, "bad": object()})
    assert json.loads(p.read_text()) == {"v": 1}
    assert sorted(os.listdir(tmp_path)) == ["s.json"]


def test_write_text_failure_mid_write_removes_temp(tmp_path, monkeypatch):
    p = tmp_path / "t.md"
    report.write_text(p, "old\n")

    def boom(src, dst):
        with open(src) as f:
            assert f.read() == "new\n"  # the temp file is complete before the rename
        raise OSError("disk gone")

    monkeypatch.setattr(report.os, "replace", boom)
    with pytest.raises(OSError, match="disk gone"):
        report.write_text(p, "new\n")
    assert p.read_text() == "old\n"
    assert os.listdir(tmp_path) == ["t.md"]


# ------------------------------------------------------------------------------------------- tables
def test_metrics_table_and_csv_nan_empty(tmp_path, controllers):
    controllers["LQR"]["joints"]["ankle_l"]["settling_time_s"] = NAN
    rows = report.metrics_table(controllers)
    assert len(rows) == 3 * len(JOINTS)
    assert [r["joint"] for r in rows[:6]] == list(JOINTS)
    p = tmp_path / "m.csv"
    report.write_csv(p, rows)
    with open(p, newline="") as f:
        read = list(csv.DictReader(f))
    assert list(read[0]) == ["controller", "joint", *report.JOINT_METRICS]
    row = next(r for r in read if r["controller"] == "LQR" and r["joint"] == "ankle_l")
    assert row["settling_time_s"] == ""
    assert float(row["rmse_deg"]) == pytest.approx(3.5)


def test_markdown_nan_na_and_headers(controllers):
    rows = [
        {"controller": "PID", "x": 1.23456, "y": NAN, "ok": True},
        {"controller": "LQR", "x": None, "y": 2.0, "ok": False},
    ]
    md = report.markdown_table(rows, float_fmt={"x": ".2f"})
    lines = md.strip().splitlines()
    assert lines[0] == "| controller | x | y | ok |"
    assert lines[1].count("---") == 4
    assert lines[2] == "| PID | 1.23 | n/a | yes |"
    assert lines[3] == "| LQR | n/a | 2.000 | no |"
    assert "nan" not in report.markdown_table(report.summary_table(controllers)).lower()


# ------------------------------------------------------------------------------------------- paper comparison
def _paper_numbers():
    return [(m, c, jt) for m, bc in report.PAPER_RESULTS.items() for c, bj in bc.items() for jt in bj]


def test_paper_results_transcribed():
    assert len(_paper_numbers()) == 42  # 9 RMSE + 6 MAE + 9 overshoot + 9 rise + 9 settling
    assert report.PAPER_RESULTS["rmse_deg"]["Hybrid"] == {"hip": 1.06, "knee": 1.38, "ankle": 0.58}
    assert set(report.PAPER_RESULTS["mae_deg"]) == {"PID", "Hybrid"}
    assert report.PAPER_RESULTS["settling_time_s"]["PID"]["ankle"] == 2.849
    # the paper's "up to 72.3 % / 52.2 %" claims follow from its own RMSE table
    r = report.PAPER_RESULTS["rmse_deg"]
    best = {b: max(100 * (1 - r["Hybrid"][jt] / r[b][jt]) for jt in JOINT_TYPES) for b in ("PID", "LQR")}
    assert best["PID"] == pytest.approx(report.PAPER_RMSE_REDUCTION_PCT["PID"], abs=0.05)
    assert best["LQR"] == pytest.approx(report.PAPER_RMSE_REDUCTION_PCT["LQR"], abs=0.05)


def test_paper_comparison_covers_each_number_once_with_ratio(controllers):
    rows = report.paper_comparison(controllers)
    keys = [(r["metric"], r["controller"], r["joint"]) for r in rows]
    assert sorted(keys) == sorted(_paper_numbers()) and len(set(keys)) == len(keys)
    for r in rows:
        k = report.JOINT_METRICS.index(r["metric"])
        i = JOINT_TYPES.index(r["joint"])
        off = {"PID": 0.0, "LQR": 0.5, "Hybrid": -0.5 + 1.0}[r["controller"]]  # Hybrid: mean of +0 and +2
        expected = 1.0 + i + 10 * k + off
        assert r["paper"] == report.PAPER_RESULTS[r["metric"]][r["controller"]][r["joint"]]
        assert r["sts_jax"] == pytest.approx(expected)
        assert r["ratio"] == pytest.approx(expected / r["paper"])


def test_paper_comparison_missing_controller_and_nan_side(controllers):
    del controllers["LQR"]
    controllers["PID"]["joints"]["knee_l"]["rmse_deg"] = NAN
    rows = {(r["metric"], r["controller"], r["joint"]): r for r in report.paper_comparison(controllers)}
    assert len(rows) == 42
    assert math.isnan(rows[("rmse_deg", "LQR", "hip")]["sts_jax"])
    assert math.isnan(rows[("rmse_deg", "PID", "knee")]["ratio"])
    assert not math.isnan(rows[("rmse_deg", "PID", "hip")]["ratio"])
    md = report.paper_comparison_markdown(list(rows.values()))
    assert "| metric | joint | PID paper | PID sts_jax | PID ratio | LQR paper | LQR sts_jax | LQR ratio |" in md
    assert "n/a" in md and "—" in md and "right and left" in md
    assert md.count("\n| ") == 15  # header + 15 (metric, joint) lines, first line has no leading newline


def test_rmse_reduction(controllers):
    # Hybrid (mean of sides) = PID + 0.5 -> negative reduction; the largest is at the ankle (largest base)
    expected = max(100 * (1 - (1.0 + i + 0.5) / (1.0 + i)) for i in range(3))
    assert report.rmse_reduction(controllers, "PID") == pytest.approx(expected)


# ------------------------------------------------------------------------------------------- figures
def _is_png(path):
    with open(path, "rb") as f:
        data = f.read()
    return len(data) > 1000 and data[:8] == PNG_MAGIC


@pytest.fixture
def series():
    t = np.arange(0.0, 4.0, 0.01)
    s = np.clip(t / 3.0, 0, 1)
    q_ref = np.outer(1 - s, [88, 98, 15, 88, 98, 15.0])
    q = {"PID": q_ref - 3 * np.sin(np.pi * s)[:, None], "LQR": q_ref - 1.0, "Hybrid": q_ref * 0.99}
    tau = {k: 50 * np.sin(t)[:, None] * np.ones(6) + i for i, k in enumerate(q)}
    return t, q_ref, q, tau


def test_line_figures_write_png(tmp_path, series):
    t, q_ref, q, tau = series
    fig = figures.plot_tracking(t, q_ref, q, (0.99, 1.98), 3.0, path=tmp_path / "track.png")
    assert len(fig.axes) == 6 and fig.axes[0].get_ylabel() == "angle (deg)"
    assert _is_png(tmp_path / "track.png")
    fig = figures.plot_torques(t, tau, path=tmp_path / "tau.png", torque_limits=(150, 200, 150))
    assert fig.axes[1].get_ylim()[1] > 200  # limit lines drawn
    assert _is_png(tmp_path / "tau.png")
    with pytest.raises(ValueError):
        figures.plot_tracking(t, q_ref[:, :3], q, (0.99, 1.98), 3.0)


def test_metric_bars_png(tmp_path, controllers):
    controllers["LQR"]["joints"]["hip_r"]["settling_time_s"] = NAN
    fig = figures.plot_metric_bars(
        controllers, ["overshoot_pct", "rise_time_s", "settling_time_s"], paper=True, path=tmp_path / "fig7.png"
    )
    assert len(fig.axes) == 3 and _is_png(tmp_path / "fig7.png")
    # paper markers: one line per controller the paper reports (3) on the settling-time axes
    assert sum(1 for ln in fig.axes[2].lines if ln.get_marker() == "D") == 3
    assert "n/a" in [tx.get_text() for tx in fig.axes[2].texts]
    fig = figures.plot_metric_bars(controllers, ["rmse_deg", "mae_deg"], paper=True, path=tmp_path / "f6.png")
    assert sum(1 for ln in fig.axes[1].lines if ln.get_marker() == "D") == 2  # MAE: PID and Hybrid only
    assert _is_png(tmp_path / "f6.png")


def test_tuning_figures_png(tmp_path):
    a = np.linspace(0, 1, 101)
    J = (a - 0.6) ** 2 + 1
    paths = [np.linspace(0.1, 0.6, 10), (np.array([0.9, 0.62]), np.array([1.09, 1.0]))]
    fig = figures.plot_cost_curve(a, J, 0.6, paths, path=tmp_path / "J.png")
    assert _is_png(tmp_path / "J.png")
    assert any(list(ln.get_xdata()) == [0.65, 0.65] for ln in fig.axes[0].lines)  # paper alpha
    r = np.logspace(-6, -2, 9)
    fig = figures.plot_alpha_vs_weight_ratio(r, np.linspace(0.9, 0.1, 9), path=tmp_path / "a.png")
    assert fig.axes[0].get_xscale() == "log" and _is_png(tmp_path / "a.png")
    with pytest.raises(ValueError):
        figures.plot_alpha_vs_weight_ratio([0.0, 1.0], [0.5, 0.5])


@pytest.fixture(scope="module")
def human_exo():
    m = mujoco.MjModel.from_xml_path(str(mjcf_path("human_exo")))
    idx = [int(m.jnt_qposadr[m.joint(j).id]) for j in ("hip_r", "knee_r", "ankle_r")]
    return m, idx


def test_posture_sequence_real_model(tmp_path, human_exo):
    m, idx = human_exo
    frames = np.deg2rad([[88, 98, 15], [60, 60, 12], [0, 0, 0]])
    pts = posture.posture_points(m, idx, frames)
    seated, standing = pts[0], pts[-1]
    assert seated["hip"][0] < seated["knee"][0] - 0.2  # seated: hip well behind the knee
    assert abs(standing["hip"][0] - standing["ankle"][0]) < 1e-9  # standing: vertical chain
    assert standing["head"][1] > standing["shoulder"][1] > standing["hip"][1] > seated["hip"][1]
    assert seated["toe"][0] > seated["ankle"][0] > seated["heel"][0]
    fig = posture.plot_posture_sequence(m, idx, frames, ["0 %", "50 %", "100 %"], path=tmp_path / "p.png")
    assert _is_png(tmp_path / "p.png")
    ax = fig.axes[0]
    legs = {ln.get_gid(): ln for ln in ax.lines if (ln.get_gid() or "").startswith("leg_")}
    assert set(legs) == {"leg_0", "leg_1", "leg_2"}
    x_ankle, x_knee, x_hip = legs["leg_0"].get_xdata()
    assert x_hip < x_knee and x_ankle < x_knee
    assert legs["leg_2"].get_xdata()[0] > legs["leg_0"].get_xdata()[0] + 0.3  # frames side by side
    assert {"0 %", "50 %", "100 %"} <= {tx.get_text() for tx in ax.texts}


def test_render_posture_sequence_returns_figure_or_none(tmp_path, human_exo):
    m, idx = human_exo
    out = posture.render_posture_sequence(m, idx, np.deg2rad([[88, 98, 15]]), path=tmp_path / "r.png")
    if out is None:  # no GL backend here: callers fall back to the stick figure
        assert not (tmp_path / "r.png").exists()
    else:
        assert _is_png(tmp_path / "r.png")
