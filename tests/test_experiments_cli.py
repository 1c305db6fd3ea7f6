"""The research experiments run from the CLI on their shipped configs (``--quick``) and write what they say."""

import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

from sts_jax import tune


def test_phase_alpha_experiment_runs_and_is_no_worse_than_the_single_alpha(tmp_path):
    out = tmp_path / "phase"
    assert tune.main(["--config", "tuning/phase_alpha.toml", "--quick", "--out", str(out)]) == 0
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


def test_wearer_effort_experiment_sweeps_the_fraction(tmp_path):
    out = tmp_path / "effort"
    assert tune.main(["--config", "tuning/wearer_effort.toml", "--quick", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    fr = [lv["effort_fraction"] for lv in s["levels"]]
    assert fr == [0.0, 0.5]
    rm = [lv["controllers"]["Hybrid"]["rmse_total_deg"] for lv in s["levels"]]
    assert rm[1] < rm[0]  # a wearer who helps is easier to track
    u0, u1 = (np.asarray(lv["u_op_Nm"]) for lv in s["levels"])
    np.testing.assert_allclose(u1, 0.5 * u0, rtol=1e-9)  # the exo holds the rest of gravity
    assert (out / "wearer_effort.png").stat().st_size > 0 and (out / "levels.csv").stat().st_size > 0
