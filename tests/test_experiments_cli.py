"""The research experiments run from the CLI on their shipped configs (``--quick``) and write what they say.

They run a small problem (:data:`SMALL`: the planar backend, whose dynamics equal MJX's to ~1e-10, a shorter
motion and hold, 4 ensemble members): what is under test here is each study's pipeline."""

import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np
from small import QUICK_MEMBERS, SMALL_JOB

from sts_jax import tune

SMALL = [
    *SMALL_JOB,
    "--set",  # the realistic loop's every stage at 1 kHz physics instead of 10 kHz: a tenth of its rollouts' cost
    f"experiment.realistic_loop='{Path(__file__).parent / 'data' / 'realistic_loop_small.toml'}'",
]
"""The CLI tests' small problem (tests/small.py) with a cheaper realistic loop."""


def _run(tmp_path, config: str) -> dict:
    out = tmp_path / config
    assert tune.main(["--config", f"tuning/{config}.toml", "--quick", *SMALL, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert "held-out test ensemble" in (out / "tables.md").read_text()
    return s


def _check_part(part: dict, controllers: set[str]) -> None:
    """One test ensemble: its members, and a stand rate in [0, 1] for every controller the study compares."""
    assert part["test"]["members"] == QUICK_MEMBERS
    assert set(part["test_results"]) == controllers
    for r in part["test_results"].values():
        assert 0.0 <= r["stand_rate"] <= 1.0 and r["members"] == QUICK_MEMBERS
        assert r["falls"] == round((1.0 - r["stand_rate"]) * QUICK_MEMBERS)


def _check_ensemble(s: dict, controllers: set[str]) -> dict:
    ens = s["ensemble"]
    assert ens["fall_criterion"] and 0.0 <= ens["cvar_level"] < 1.0
    if "test_results" in ens:
        _check_part(ens, controllers)
    return ens


def _check_margins(s: dict, controllers: set[str]) -> None:
    m = s["margins"]
    assert m["note"]
    poses = [p for p in m if p != "note"]
    assert poses
    for pose in poses:
        assert controllers <= set(m[pose]), (pose, set(m[pose]))
        for r in m[pose].values():
            assert r["spectral_radius"] >= 0.0 and r["delay_margin_samples"] >= -1


def test_phase_alpha_experiment_runs_and_is_no_worse_than_the_single_alpha(tmp_path):
    out = tmp_path / "phase"
    assert tune.main(["--config", "tuning/phase_alpha.toml", "--quick", *SMALL, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["experiment"] == "phase_alpha" and s["quick"] is True
    single, phase = s["controllers"]
    assert single["controller"] == "single alpha" and phase["controller"] == "phase alpha"
    # The phase search starts at the single alpha*, so its answer can only be as good or better.
    assert phase["J"] <= single["J"]
    assert single["alpha_1"] == single["alpha_2"] == single["alpha_3"] == s["single_alpha"]["alpha_star_grid"]
    assert s["phase_alpha"]["grid"]["n"] == 5**3  # --quick: grid step 0.25
    for f in ("phase_alpha.png", "tables.md", "controllers.csv"):
        assert (out / f).stat().st_size > 0
    assert set(s["outcomes"]) == {"single alpha", "phase alpha"}
    names = {"single alpha", "phase alpha", "single alpha (ensemble alpha*)", "phase alpha (ensemble-tuned)"}
    ens = _check_ensemble(s, names)
    assert ens["train"]["seed"] != ens["test"]["seed"]
    # The ensemble descent keeps its best iterate: never worse on the training risk than where it started.
    for start in ens["tuning"]["starts"].values():
        assert start["training_risk_best"] <= start["training_risk_start"]
    _check_margins(s, names)


def test_wearer_effort_experiment_sweeps_the_fraction(tmp_path):
    out = tmp_path / "effort"
    assert tune.main(["--config", "tuning/wearer_effort.toml", "--quick", *SMALL, "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    fr = [lv["effort_fraction"] for lv in s["levels"]]
    assert fr == [0.0, 0.5]
    rm = [lv["controllers"]["Hybrid"]["rmse_total_deg"] for lv in s["levels"]]
    assert rm[1] < rm[0]  # a wearer who helps is easier to track
    u0, u1 = (np.asarray(lv["u_op_Nm"]) for lv in s["levels"])
    np.testing.assert_allclose(u1, 0.5 * u0, rtol=1e-9)  # the exo holds the rest of gravity
    assert (out / "wearer_effort.png").stat().st_size > 0 and (out / "levels.csv").stat().st_size > 0
    ens = _check_ensemble(s, set())
    assert [lv["effort_fraction"] for lv in ens["levels"]] == fr
    for lv in ens["levels"]:  # each level's controllers on a test ensemble drawn around its own fraction
        _check_part(lv, {"PID", "LQR", "Hybrid", "Hybrid (ensemble alpha*)", "Hybrid (alpha(mass, stature))"})
        f, (lo, hi) = lv["effort_fraction"], lv["test"]["effort_fraction_actual"]
        assert lv["test"]["effort_fraction_assumed"] == f
        assert max(0.0, f - 0.1) - 1e-12 <= lo <= hi <= f + 0.1 + 1e-12
    _check_margins(s, {"PID", "LQR", "Hybrid"})


def test_full_gain_experiment_tunes_both_methods_on_the_training_ensemble_and_scores_them(tmp_path):
    s = _run(tmp_path, "cmaes")  # the full_gain kind with both methods
    names = {"paper presets (alpha 0.65)", "alpha-only (gradient)", "full-gain gradient", "full-gain CMA-ES"}
    tuned = {"full-gain gradient (ensemble-tuned)", "full-gain CMA-ES (ensemble-tuned)"}
    ens = _check_ensemble(s, names | tuned)
    _check_part(ens["realistic_loop"], names)
    _check_margins(s, names)
    et = s["ensemble_tuning"]  # each keeps its best point: never worse on the training risk than its start
    assert set(et) == {"gradient", "cmaes"} and et["gradient"]["steps"] == 2 and et["cmaes"]["generations"] == 1
    for t in et.values():
        assert t["training_risk_best"] <= t["training_risk_start"]
        assert t["training_fall_rate_best"] <= t["training_fall_rate_start"]
    assert et["cmaes"]["candidates"] == 4  # one generation of the quick population


def test_robust_experiment_keeps_its_population_and_adds_the_test_ensemble(tmp_path):
    s = _run(tmp_path, "robust")
    names = {"paper", "nominal", "mean", "cvar"}
    assert set(s["test"]) == names | {"per-member alpha*"}  # the [population] test population is still there
    _check_ensemble(s, names)
    assert isinstance(s["tail_claim_ensemble"]["holds"], bool)
    _check_margins(s, names)


def test_tvlqr_experiment_scores_every_law_on_the_test_ensemble(tmp_path):
    s = _run(tmp_path, "tvlqr")
    laws = ("LQR", "LQR+u_ff", "TVLQR", "TVLQR (discrete)", "LQR+u_ff+I", "TVLQR+I", "Hybrid", "TVLQR-Hybrid")
    searched = ("TVLQR (Q searched on J)", "TVLQR (Q searched on the training ensemble)")  # ideal loop only
    rules = ("paper", "inertia_scaled")
    names = {f"{n} ({rule} Q,R)" for n in laws for rule in rules}
    ens = _check_ensemble(s, names | {f"{n} ({rule} Q,R)" for n in searched for rule in rules})
    _check_part(ens["realistic_loop"], names)
    _check_margins(s, {n for n in names if "u_ff" not in n and "+I" not in n and "discrete" not in n})
    for rule in rules:  # the quick search: s = 1 (the rule's own weights) and 10
        ws = s["studies"][rule]["weight_search"]
        assert ws["q_scales"] == [1.0, 10.0] and len(ws["training_risk"]) == 2
        assert ws["q_scale_nominal_tuned"] == ws["q_scales"][int(np.argmin(ws["J_nominal"]))]
        falls = np.asarray(ws["training_fall_rate"])
        assert falls[ws["q_scales"].index(ws["q_scale_ensemble_tuned"])] <= falls[0]
