"""What every research study shares: the realistic loop preset, the summary header, and the held-out test
ensemble and stability-margins sections beside the nominal numbers.

Ensemble sections (:mod:`sts_jax.tuning.ensemble`): :func:`ensemble_section` scores named controllers of one
law (an :class:`~sts_jax.tuning.evaluator.Evaluator`) on a scenario's held-out test ensemble and returns the
summary's ``"ensemble"`` dict, ``{"fall_criterion", "cvar_level", "test", "test_results"}``; a study with
several loops or wearers composes :func:`ensemble_part` (one test ensemble's ``"test"`` and
``"test_results"``) itself. Margins sections (:mod:`sts_jax.loop.margins`): :func:`margins_at` at one pose,
:func:`margins_section` at the standing operating pose and the seated start.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sts_jax.config import loader as config_mod
from sts_jax.config.loader import Config
from sts_jax.controllers import linearize
from sts_jax.loop import margins as margins_mod
from sts_jax.report import tables as report
from sts_jax.scenario import Scenario
from sts_jax.studies import alpha_report
from sts_jax.studies import alpha_summary as summary
from sts_jax.tuning import ensemble
from sts_jax.tuning import evaluator as tuning


def realistic(cfg: Config) -> Config:
    """``cfg`` with the ``[loop]``, ``[sensing]`` and ``[actuation]`` of ``experiment.realistic_loop`` (a config
    file, e.g. ``realism.toml``) and ``_realistic`` appended to its name; ``ConfigError`` if none is set."""
    path = cfg.experiment.realistic_loop
    if not path:
        raise config_mod.ConfigError(
            "experiment.realistic_loop is not set (a config file with the realistic "
            '[loop], [sensing] and [actuation], e.g. "realism.toml")'
        )
    other = config_mod.load(path)
    return dataclasses.replace(
        cfg,
        loop=other.loop,
        sensing=other.sensing,
        actuation=other.actuation,
        scenario=dataclasses.replace(cfg.scenario, name=f"{cfg.scenario.name}_realistic"),
    )


def header(cfg: Config, config_path: Path | str, quick: bool) -> dict[str, Any]:
    """The fields every experiment summary starts with: what ran, from which config, where and with what."""
    return {
        "sts_jax_version": __import__("sts_jax").__version__,
        "experiment": cfg.experiment.kind,
        "study": cfg.scenario.name,
        "quick": quick,
        "config_file": str(config_path),
        "config": config_mod.to_dict(cfg),
        "machine": summary.machine(),
        "scenario": {
            "model": cfg.scenario.model,
            "backend": cfg.scenario.backend,
            "wearer_mass_kg": cfg.wearer.body_mass_kg,
            "wearer_height_m": cfg.wearer.height_m,
            "wearer_effort_fraction": cfg.wearer.effort_fraction,
            "weights": {"w1_per_rad": cfg.weights.w1_per_rad, "w2_per_N2m2s": cfg.weights.w2_per_N2m2s},
        },
    }


# ---- the held-out test ensemble -------------------------------------------------------------------------


def held_out(scn: Scenario) -> ensemble.Ensemble:
    """The held-out test ensemble of ``scn``'s ``[ensemble]`` (the second of :func:`sts_jax.tuning.ensemble.pair`;
    the training one is not drawn)."""
    spec = scn.config.ensemble
    return ensemble.sample(scn, spec, spec.test_seed)


def training(scn: Scenario) -> ensemble.Ensemble:
    """The training ensemble of ``scn``'s ``[ensemble]`` (what tuners see; the first of
    :func:`sts_jax.tuning.ensemble.pair`)."""
    spec = scn.config.ensemble
    return ensemble.sample(scn, spec, spec.train_seed)


def ensemble_costs(
    ev: tuning.Evaluator,
    ens: ensemble.Ensemble,
    named_params: Mapping[str, Any],
    progress: tuning.ProgressFn = tuning.no_progress,
    stage: str = "ensemble test members",
) -> dict[str, ensemble.MemberCosts]:
    """Every named controller (parameters of ``ev``'s law) on every member of ``ens``, one batch each."""
    out = {}
    progress(stage, 0, len(named_params))
    for i, (name, params) in enumerate(named_params.items()):
        out[name] = ensemble.evaluate(ev, ens, params)
        progress(stage, i + 1, len(named_params))
    return out


def penalized_key(level: float) -> str:
    """The key of the tuners' objective on the test members in each ``test_results`` entry."""
    return f"J_penalized_cvar_{level:g}"


def ensemble_part(
    ens: ensemble.Ensemble, costs: Mapping[str, ensemble.MemberCosts], w1: float, w2: float, spec: Any
) -> dict[str, Any]:
    """One test ensemble's members (``"test"``) and each controller's :func:`sts_jax.tuning.ensemble.summary`
    (``"test_results"``), with the tuners' objective on the test members beside it (:func:`penalized_key`:
    CVaR of J + fall_penalty x fell, finite where members fall)."""
    level = spec.cvar_level
    results = {}
    for name, c in costs.items():
        r = ensemble.summary(c, w1, w2, level)
        r[penalized_key(level)] = ensemble.training_risk(c, w1, w2, level, spec.fall_penalty)
        results[name] = r
    return {"test": ensemble.describe(ens), "test_results": results}


def ensemble_header(spec: Any) -> dict[str, Any]:
    """The fields every ``"ensemble"`` section starts with."""
    return {"fall_criterion": ensemble.FALL_CRITERION, "cvar_level": spec.cvar_level, "fall_penalty": spec.fall_penalty}


def ensemble_section(
    ev: tuning.Evaluator,
    scn: Scenario,
    named_params: Mapping[str, Any],
    w1: float,
    w2: float,
    progress: tuning.ProgressFn = tuning.no_progress,
    test: ensemble.Ensemble | None = None,
) -> dict[str, Any]:
    """The summary's ``"ensemble"`` section: every named controller (``ev``'s law) on ``scn``'s held-out test
    ensemble (``test``, default :func:`held_out`)."""
    spec = scn.config.ensemble
    test = held_out(scn) if test is None else test
    return {
        **ensemble_header(spec),
        **ensemble_part(test, ensemble_costs(ev, test, named_params, progress), w1, w2, spec),
    }


def ensemble_table(part: Mapping[str, Any], level: float) -> str:
    """One test ensemble's controllers as a Markdown table (:func:`~sts_jax.studies.alpha_report.ensemble_rows`
    and the tuners' objective on the test members)."""
    rows = alpha_report.ensemble_rows({**part, "cvar_level": level})
    for row, r in zip(rows, part["test_results"].values()):
        row[f"J + P fell, CVaR {level:g}"] = report.format_value(r[penalized_key(level)], ".4g")
    return report.markdown_table(rows)


def ensemble_intro(section: Mapping[str, Any], test: Mapping[str, Any]) -> str:
    """The paragraph above an ensemble table: the members, the fall criterion, the columns."""
    level = section["cvar_level"]
    return (
        f"{test['members']} held-out members (seed {test['seed']}; no tuner saw them), beside the nominal "
        f"numbers above: {alpha_report.ensemble_ranges(test)} Fall: {section['fall_criterion']}. J is inf for "
        f'a member who fell (n/a in a CVaR or worst column that reaches one); "J + P fell, CVaR {level:g}" is '
        f"the ensemble tuners' objective on these members (the fall keeps its frozen J plus P = "
        f"{section['fall_penalty']:g})."
    )


def ensemble_markdown(section: Mapping[str, Any], heading: str = "## On the held-out test ensemble") -> str:
    """A one-ensemble ``"ensemble"`` section (:func:`ensemble_section`) as Markdown."""
    return "\n".join(
        [heading, "", ensemble_intro(section, section["test"]), "", ensemble_table(section, section["cvar_level"])]
    )


# ---- stability margins ----------------------------------------------------------------------------------

DELAY_SEARCH_SAMPLES = 20
"""Largest delay the research studies' margins search, control samples (20 ms at 1 kHz; the alpha study searches
:data:`sts_jax.loop.margins.D_MAX`): a loop stable at every delay up to it is reported as ">= 20 (search
bound)". The search's cost grows as the fourth power of the bound (one eigenvalue problem of 18 + 6 d states per
delay d), and a seated-pose loop that holds 50 samples costs ~10 s on two cores."""

STANDING, SEATED = "standing (operating pose)", "seated (t = 0)"
"""The poses margins are reported at (the alpha study's, :data:`sts_jax.studies.alpha_report.MARGIN_POSE`)."""


def poses(scn: Scenario) -> dict[str, linearize.Linearization]:
    """The linearisations margins are taken at: the scenario's operating pose and the seated start."""
    return {STANDING: scn.linearization(), SEATED: linearize.linearize(scn.sim, scn.plant_params, scn.trajectory.q[0])}


def margins_at(
    scn: Scenario, lin: linearize.Linearization, named_params: Mapping[str, Any]
) -> dict[str, dict[str, Any]]:
    """:func:`sts_jax.loop.margins.margins` of each named controller (PID, LQR or Hybrid parameters) at ``lin``
    with the scenario's control period, command delay and motor lag (delays searched up to
    :data:`DELAY_SEARCH_SAMPLES`)."""
    cfg = scn.config
    dt_c = float(scn.sim.dt * scn.loop.physics_substeps)
    lag = (
        cfg.actuation.time_constant_s if cfg.actuation.model == "motor" and cfg.actuation.time_constant_s > 0 else None
    )
    return {
        n: margins_mod.margins(lin, p, dt_c, cfg.loop.delay_samples, lag, d_max=DELAY_SEARCH_SAMPLES).to_dict()
        for n, p in named_params.items()
    }


def margins_note(extra: str = "", d_max: int = DELAY_SEARCH_SAMPLES) -> str:
    """The note of a ``"margins"`` section: what the numbers are, the search bounds, then ``extra``."""
    return (
        f"{summary.MARGINS_NOTE}; delays searched up to {d_max} samples and gains up to "
        f"{margins_mod.K_MAX:g}: a delay margin of {d_max} or a gain margin of {margins_mod.K_MAX:g} means at "
        "least that (the search bound)" + (f"; {extra}" if extra else "")
    )


def margins_section(scn: Scenario, named_params: Mapping[str, Any], note: str = "") -> dict[str, Any]:
    """The summary's ``"margins"`` section: each named controller at the standing operating pose and at the
    seated start (``note`` appended to the common note, :func:`margins_note`)."""
    return {
        "note": margins_note(note),
        **{pose: margins_at(scn, lin, named_params) for pose, lin in poses(scn).items()},
    }


def margins_markdown(section: Mapping[str, Any] | None) -> str:
    """A ``"margins"`` section as Markdown (:func:`~sts_jax.studies.alpha_report.margins_markdown`)."""
    return alpha_report.margins_markdown({"margins": section}) if section else ""
