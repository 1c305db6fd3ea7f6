"""Tuning configuration: TOML files under ``tuning/``, validated into frozen dataclasses.

Every key is checked: an unknown key or section, a wrong type or an out-of-range value raises
:class:`ConfigError` naming the key (``weights.w2_per_N2m2s``). Defaults are the values of
``tuning/default.toml``; a file only needs the keys it changes.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path
from typing import Any, get_type_hints

from sts_jax.conventions import BACKENDS, EXPERIMENT_KINDS, MODELS


class ConfigError(ValueError):
    """A configuration problem; the message names the offending key."""


@dataclasses.dataclass(frozen=True)
class Scenario:
    name: str = "retuned"
    model: str = "human_exo"
    backend: str = "mjx"
    reference: str = "default"
    motion_duration_s: float = 0.0
    hold_s: float = 1.0
    operating_point: str = "end"
    precision: str = "float64"


@dataclasses.dataclass(frozen=True)
class Wearer:
    body_mass_kg: float = 75.0
    height_m: float = 1.75
    joint_damping_Nms_per_rad: float = 0.0
    effort_fraction: float = 0.0


@dataclasses.dataclass(frozen=True)
class Weights:
    w1_per_rad: float = 1.0
    w2_per_N2m2s: float = 1.0e-6


@dataclasses.dataclass(frozen=True)
class Loop:
    control_hz: float = 1000.0
    physics_substeps: int = 1
    delay_samples: int = 0


@dataclasses.dataclass(frozen=True)
class Sensing:
    model: str = "ideal"
    noise_std_deg: float = 0.0
    counts_per_rev: float = 0.0
    estimate_velocity: bool = False
    velocity_cutoff_hz: float = float("inf")


@dataclasses.dataclass(frozen=True)
class Actuation:
    model: str = "ideal"
    time_constant_s: float = 0.0
    rate_limit_Nm_per_s: float = float("inf")
    gear_ratio: float = 1.0
    rotor_inertia_kgm2: float = 0.0


@dataclasses.dataclass(frozen=True)
class PIDTuning:
    enabled: bool = True
    kp_scale: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    kd_scale: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0)
    passes: int = 2


@dataclasses.dataclass(frozen=True)
class LQR:
    rule: str = "inertia_scaled"
    q_scale: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0)


@dataclasses.dataclass(frozen=True)
class Hybrid:
    pid_part: str = "tuned_pid"


@dataclasses.dataclass(frozen=True)
class AlphaGrid:
    step: float = 0.01


@dataclasses.dataclass(frozen=True)
class Gradient:
    starts: tuple[float, ...] = (0.1, 0.5, 0.9)
    optimizer: str = "rprop"
    learning_rate: float = 0.3
    steps: int = 40
    checkpoint: bool = False


@dataclasses.dataclass(frozen=True)
class WeightSweep:
    w2_over_w1_min: float = 1.0e-8
    w2_over_w1_max: float = 1.0e-4
    points: int = 17


@dataclasses.dataclass(frozen=True)
class Run:
    seed: int = 0
    batch_chunk: int = 64
    paper_preset_plants: tuple[str, ...] = ("human_exo",)


@dataclasses.dataclass(frozen=True)
class Realism:
    studies: tuple[str, ...] = ()
    noise_std_deg: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
    delay_samples: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0)
    alpha_step: float = 0.02


@dataclasses.dataclass(frozen=True)
class Experiment:
    kind: str = ""                # "": the alpha study; else one of EXPERIMENT_KINDS (sts_jax.studies)
    realistic_loop: str = ""      # a config file whose [loop], [sensing], [actuation] are the realistic preset


@dataclasses.dataclass(frozen=True)
class FullGain:
    methods: tuple[str, ...] = ("gradient",)      # of FULL_GAIN_METHODS
    groups: tuple[str, ...] = ("pid", "lqr", "alpha")   # of FULL_GAIN_GROUPS (sts_jax.tuning.gain_space.GROUPS)
    tie_sides: bool = True
    log_bound: float = 3.0                        # |log multiplier| bound b: gains within [e^-b, e^b] x base
    budget_rollouts: int = 240                    # rollouts per method on the ideal loop
    budget_rollouts_realistic: int = 48           # rollouts per method on experiment.realistic_loop
    optimizer: str = "adam"
    learning_rate: float = 0.05                   # gradient step in log-multiplier units
    gradient_starts: int = 1                      # start 0 the base design, others base + sigma_init N(0, I)
    population_size: int = 16
    sigma_init: float = 0.5                       # CMA-ES initial std (log-multiplier units)


@dataclasses.dataclass(frozen=True)
class Population:
    size: int = 64                                      # wearers per population (train and test alike)
    body_mass_kg: tuple[float, ...] = (50.0, 110.0)     # [lo, hi], uniform
    height_m: tuple[float, ...] = (1.50, 1.95)          # [lo, hi], uniform (independent of mass)
    asymmetry: float = 0.20                             # A: a ~ U(-A, A), side mass scales (1 + a/2, 1 - a/2)
    effort_fraction: tuple[float, ...] = (0.0, 0.5)     # [lo, hi], uniform: the wearer's share of the torque


@dataclasses.dataclass(frozen=True)
class Robust:
    risk: str = "cvar"                    # the tail measure tuned beside the mean: "cvar" or "worst"
    cvar_level: float = 0.8               # beta: CVaR is the mean of the worst 1 - beta fraction
    groups: tuple[str, ...] = ("pid", "alpha")          # of ROBUST_GROUPS (sts_jax.tuning.gain_space.GROUPS)
    tie_sides: bool = True                # one gain per joint type (both sides equal)
    log_bound: float = 3.0                # |log multiplier| bound b: gains within [e^-b, e^b] x base
    steps: int = 30                       # gradient steps per tuner (nominal, mean and tail: the same budget)
    optimizer: str = "rprop"
    learning_rate: float = 0.05           # first step, log-multiplier (and logit-alpha) units
    fall_penalty: float = 1.0             # P added to a fallen member's J in the objective, units of J
    gradient_mode: str = "auto"           # "forward", "reverse" or "auto" (tuning.gradient_mode)
    reject_new_falls: bool = True         # roll back a step after which more training members fall
    alpha_step: float = 0.02              # step of the per-member alpha grid (base gains)


@dataclasses.dataclass(frozen=True)
class TVLQR:
    final_cost: str = "care"              # P(T): "care", the CARE solution at the last sample (= the fixed LQR's)
    rtol: float = 1.0e-10                 # Riccati ODE (diffrax Tsit5, PID step control): relative tolerance
    atol: float = 1.0e-10                 # absolute tolerance, units of P
    max_steps: int = 100000               # step cap of the Riccati solve (exhausted: NaN gains, an error)
    lqr_rules: tuple[str, ...] = ("paper", "inertia_scaled")   # Q, R rules compared (tuning.lqr_weights_by_rule)
    inertia_q_scale: float = 10.0         # common Q multiplier of the "inertia_scaled" rule
    alpha_step: float = 0.02              # alpha grid of both Hybrids, [0, 1]
    mismatch_body_mass_kg: tuple[float, ...] = (60.0, 90.0)    # wearers the nominal designs are also run on, kg


@dataclasses.dataclass(frozen=True)
class PhaseAlpha:
    blend_s: float = 0.05
    grid_step: float = 0.1
    steps: int = 40
    learning_rate: float = 0.3


@dataclasses.dataclass(frozen=True)
class WearerEffort:
    fractions: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 0.9)


@dataclasses.dataclass(frozen=True)
class Config:
    scenario: Scenario = Scenario()
    wearer: Wearer = Wearer()
    weights: Weights = Weights()
    loop: Loop = Loop()
    sensing: Sensing = Sensing()
    actuation: Actuation = Actuation()
    pid_tuning: PIDTuning = PIDTuning()
    lqr: LQR = LQR()
    hybrid: Hybrid = Hybrid()
    alpha_grid: AlphaGrid = AlphaGrid()
    gradient: Gradient = Gradient()
    weight_sweep: WeightSweep = WeightSweep()
    run: Run = Run()
    realism: Realism = Realism()
    experiment: Experiment = Experiment()
    full_gain: FullGain = FullGain()
    population: Population = Population()
    robust: Robust = Robust()
    tvlqr: TVLQR = TVLQR()
    phase_alpha: PhaseAlpha = PhaseAlpha()
    wearer_effort: WearerEffort = WearerEffort()


CHOICES = {
    "scenario.backend": BACKENDS,
    "scenario.operating_point": ("end", "start"),
    "sensing.model": ("ideal", "encoder"),
    "actuation.model": ("ideal", "motor"),
    "scenario.precision": ("float64", "float32"),
    "lqr.rule": ("inertia_scaled", "paper"),
    "hybrid.pid_part": ("tuned_pid", "paper_ratio", "paper"),
    "gradient.optimizer": ("rprop", "adam"),
    "experiment.kind": ("",) + EXPERIMENT_KINDS,
    "robust.risk": ("mean", "cvar", "worst"),
    "robust.optimizer": ("rprop", "adam"),
    "robust.gradient_mode": ("auto", "forward", "reverse"),
    "tvlqr.final_cost": ("care",),
    "full_gain.optimizer": ("adam", "rprop"),
}

FULL_GAIN_METHODS = ("gradient", "cmaes")
FULL_GAIN_GROUPS = ("pid", "lqr", "alpha")
ROBUST_GROUPS = ("pid", "lqr", "alpha")

QUICK: dict[str, dict[str, Any]] = {
    "pid_tuning": {"kp_scale": (2.0, 8.0, 32.0), "kd_scale": (2.0, 8.0), "passes": 1},
    "lqr": {"q_scale": (1.0, 100.0)},
    "alpha_grid": {"step": 0.1},
    "gradient": {"steps": 4},
    "weight_sweep": {"points": 5},
    "run": {"batch_chunk": 11},
    "full_gain": {"budget_rollouts": 16, "budget_rollouts_realistic": 4, "population_size": 4,
                  "gradient_starts": 1},
    "realism": {"noise_std_deg": (0.0, 0.1), "delay_samples": (0.0, 5.0)},
    "phase_alpha": {"grid_step": 0.25, "steps": 4},
    "wearer_effort": {"fractions": (0.0, 0.5)},
    "population": {"size": 8},
    "robust": {"steps": 3, "alpha_step": 0.1},
    "tvlqr": {"alpha_step": 0.25},
}
"""The ``--quick`` overlay: a smoke run of the whole job (coarse grids, few GD steps). It is applied after
the user's own values are validated, and only to the keys listed here; ``summary.json`` records
``quick: true``."""


INFINITE_ALLOWED = frozenset({"sensing.velocity_cutoff_hz", "actuation.rate_limit_Nm_per_s"})
"""Keys where ``inf`` means "none" (no velocity filter, no rate limit); every other number must be finite."""


def _coerce(key: str, value: Any, typ: Any) -> Any:
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} must be an integer, got {value!r}")
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key} must be a number, got {value!r}")
        try:
            x = float(value)
        except OverflowError:
            raise ConfigError(f"{key} = {value} is too large") from None
        base = key.split("[")[0]
        if math.isnan(x) or (math.isinf(x) and base not in INFINITE_ALLOWED):
            allowed = " (inf is allowed: none)" if base in INFINITE_ALLOWED else ""
            raise ConfigError(f"{key} must be a finite number{allowed}, got {value!r}")
        return x
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} must be a string, got {value!r}")
        return value
    if typ == tuple[str, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{key} must be a non-empty list of strings, got {value!r}")
        return tuple(_coerce(f"{key}[{i}]", v, str) for i, v in enumerate(value))
    if typ == tuple[float, ...]:
        if not isinstance(value, (list, tuple)) or not value:
            raise ConfigError(f"{key} must be a non-empty list of numbers, got {value!r}")
        return tuple(_coerce(f"{key}[{i}]", v, float) for i, v in enumerate(value))
    raise TypeError(typ)  # pragma: no cover


def _section(name: str, cls: type, data: dict[str, Any]) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"[{name}] must be a table")
    hints = get_type_hints(cls)
    unknown = sorted(set(data) - set(hints), key=str)
    if unknown:
        raise ConfigError(f"unknown key {name}.{unknown[0]}; [{name}] accepts {', '.join(hints)}")
    values = {k: _coerce(f"{name}.{k}", v, hints[k]) for k, v in data.items()}
    return dataclasses.replace(cls(), **values)


def _validate_full_gain(fg: FullGain) -> None:
    for key, values, allowed in (("methods", fg.methods, FULL_GAIN_METHODS), ("groups", fg.groups, FULL_GAIN_GROUPS)):
        for v in values:
            if v not in allowed:
                raise ConfigError(f"full_gain.{key}: unknown {key[:-1]} {v!r}; use {', '.join(map(repr, allowed))}")
        if len(set(values)) != len(values):
            raise ConfigError(f"full_gain.{key} lists a value twice: {list(values)}")
    for key in ("log_bound", "learning_rate", "sigma_init"):
        if not getattr(fg, key) > 0:
            raise ConfigError(f"full_gain.{key} must be > 0, got {getattr(fg, key)}")
    if fg.gradient_starts < 1:
        raise ConfigError(f"full_gain.gradient_starts must be >= 1, got {fg.gradient_starts}")
    if fg.population_size < 4:
        raise ConfigError(f"full_gain.population_size must be >= 4 (CMA-ES recombines the better half), got "
                          f"{fg.population_size}")
    for key in ("budget_rollouts", "budget_rollouts_realistic"):
        budget = getattr(fg, key)
        if "gradient" in fg.methods and budget < fg.gradient_starts:
            raise ConfigError(f"full_gain.{key} = {budget} is below full_gain.gradient_starts = "
                              f"{fg.gradient_starts} (one rollout per start and gradient evaluation)")
        if "cmaes" in fg.methods and budget < fg.population_size:
            raise ConfigError(f"full_gain.{key} = {budget} is below full_gain.population_size = "
                              f"{fg.population_size} (one generation)")


def _validate_population_robust(pop: Population, rb: Robust) -> None:
    if pop.size < 1:
        raise ConfigError(f"population.size must be >= 1, got {pop.size}")
    for key, lo_min, hi_max in (("body_mass_kg", 0.0, math.inf), ("height_m", 0.0, math.inf),
                                ("effort_fraction", 0.0, 1.0)):
        r = getattr(pop, key)
        if len(r) != 2 or not (r[0] <= r[1]):
            raise ConfigError(f"population.{key} must be [lo, hi] with lo <= hi, got {list(r)}")
        if not (r[0] > lo_min if key != "effort_fraction" else r[0] >= lo_min) or r[1] > hi_max:
            raise ConfigError(f"population.{key} = {list(r)} is out of range "
                              f"({'[0, 1]' if key == 'effort_fraction' else '> 0'})")
    if not 0.0 <= pop.asymmetry < 1.0:
        raise ConfigError(f"population.asymmetry must lie in [0, 1) (side mass scales 1 +- a/2), got {pop.asymmetry}")
    if not 0.0 <= rb.cvar_level < 1.0:
        raise ConfigError(f"robust.cvar_level must lie in [0, 1) (the worst 1 - level fraction), got {rb.cvar_level}")
    for g in rb.groups:
        if g not in ROBUST_GROUPS:
            raise ConfigError(f"robust.groups: unknown group {g!r}; use {', '.join(map(repr, ROBUST_GROUPS))}")
    if len(set(rb.groups)) != len(rb.groups):
        raise ConfigError(f"robust.groups lists a group twice: {list(rb.groups)}")
    if rb.steps < 1:
        raise ConfigError(f"robust.steps must be >= 1, got {rb.steps}")
    for key in ("log_bound", "learning_rate"):
        if not getattr(rb, key) > 0:
            raise ConfigError(f"robust.{key} must be > 0, got {getattr(rb, key)}")
    if not rb.fall_penalty >= 0:
        raise ConfigError(f"robust.fall_penalty must be >= 0, got {rb.fall_penalty}")
    if not 1e-3 <= rb.alpha_step <= 1 or abs(round(1.0 / rb.alpha_step) * rb.alpha_step - 1) > 1e-9:
        raise ConfigError(f"robust.alpha_step must divide [0, 1] evenly and be >= 1e-3, got {rb.alpha_step}")


def _validate_tvlqr(tv: TVLQR) -> None:
    for key in ("rtol", "atol", "inertia_q_scale"):
        if not getattr(tv, key) > 0:
            raise ConfigError(f"tvlqr.{key} must be > 0, got {getattr(tv, key)}")
    if tv.max_steps < 1:
        raise ConfigError(f"tvlqr.max_steps must be >= 1, got {tv.max_steps}")
    for rule in tv.lqr_rules:
        if rule not in CHOICES["lqr.rule"]:
            allowed = ", ".join(map(repr, CHOICES["lqr.rule"]))
            raise ConfigError(f"tvlqr.lqr_rules: unknown rule {rule!r}; use {allowed}")
    if len(set(tv.lqr_rules)) != len(tv.lqr_rules):
        raise ConfigError(f"tvlqr.lqr_rules lists a rule twice: {list(tv.lqr_rules)}")
    if not 1e-3 <= tv.alpha_step <= 1 or abs(round(1.0 / tv.alpha_step) * tv.alpha_step - 1) > 1e-9:
        raise ConfigError(f"tvlqr.alpha_step must divide [0, 1] evenly and be >= 1e-3, got {tv.alpha_step}")
    for m in tv.mismatch_body_mass_kg:
        if not m > 0:
            raise ConfigError(f"tvlqr.mismatch_body_mass_kg values must be > 0, got {m}")


def _validate(cfg: Config) -> None:
    for key, allowed in CHOICES.items():
        sec, field = key.split(".")
        value = getattr(getattr(cfg, sec), field)
        if value not in allowed:
            raise ConfigError(f"{key} = {value!r} is not one of {', '.join(map(repr, allowed))}")
    _validate_full_gain(cfg.full_gain)
    _validate_population_robust(cfg.population, cfg.robust)
    _validate_tvlqr(cfg.tvlqr)

    def positive(key: str, v: float, strict: bool = True) -> None:
        if not (v > 0 if strict else v >= 0):
            raise ConfigError(f"{key} must be {'> 0' if strict else '>= 0'}, got {v}")

    positive("scenario.hold_s", cfg.scenario.hold_s, strict=False)
    positive("scenario.motion_duration_s", cfg.scenario.motion_duration_s, strict=False)
    positive("wearer.body_mass_kg", cfg.wearer.body_mass_kg)
    positive("wearer.height_m", cfg.wearer.height_m)
    positive("wearer.joint_damping_Nms_per_rad", cfg.wearer.joint_damping_Nms_per_rad, strict=False)
    if not 0.0 <= cfg.wearer.effort_fraction <= 1.0:
        raise ConfigError(f"wearer.effort_fraction must lie in [0, 1] (0: passive wearer), got "
                          f"{cfg.wearer.effort_fraction}")
    positive("weights.w1_per_rad", cfg.weights.w1_per_rad, strict=False)
    positive("weights.w2_per_N2m2s", cfg.weights.w2_per_N2m2s, strict=False)
    if cfg.weights.w1_per_rad == 0 and cfg.weights.w2_per_N2m2s == 0:
        raise ConfigError("weights.w1_per_rad and weights.w2_per_N2m2s cannot both be 0")
    for k in ("kp_scale", "kd_scale"):
        for v in getattr(cfg.pid_tuning, k):
            positive(f"pid_tuning.{k}", v)
    if cfg.pid_tuning.passes < 1:
        raise ConfigError(f"pid_tuning.passes must be >= 1, got {cfg.pid_tuning.passes}")
    for v in cfg.lqr.q_scale:
        positive("lqr.q_scale", v)
    step = cfg.alpha_grid.step
    if not 1e-4 <= step <= 1:
        raise ConfigError(f"alpha_grid.step must be in (0, 1] and at least 1e-4, got {step}")
    if abs(round(1.0 / step) * step - 1.0) > 1e-9:
        raise ConfigError(f"alpha_grid.step must divide [0, 1] evenly (e.g. 0.01, 0.05), got {step}")
    for a in cfg.gradient.starts:
        if not 0 < a < 1:
            raise ConfigError(f"gradient.starts values must lie in (0, 1) (alpha = sigmoid(theta)), got {a}")
    positive("gradient.learning_rate", cfg.gradient.learning_rate)
    if cfg.gradient.steps < 1:
        raise ConfigError(f"gradient.steps must be >= 1, got {cfg.gradient.steps}")
    ws = cfg.weight_sweep
    positive("weight_sweep.w2_over_w1_min", ws.w2_over_w1_min)
    if ws.w2_over_w1_max <= ws.w2_over_w1_min:
        raise ConfigError("weight_sweep.w2_over_w1_max must exceed weight_sweep.w2_over_w1_min")
    if ws.points < 2:
        raise ConfigError(f"weight_sweep.points must be >= 2, got {ws.points}")
    for name in cfg.run.paper_preset_plants:
        if name not in MODELS and not name.endswith(".xml"):
            raise ConfigError(f"run.paper_preset_plants: unknown model {name!r}; use {', '.join(MODELS)} "
                              "or an .xml path")
    if cfg.run.batch_chunk < 1:
        raise ConfigError(f"run.batch_chunk must be >= 1, got {cfg.run.batch_chunk}")
    if not cfg.scenario.name.strip():
        raise ConfigError("scenario.name must not be empty")
    lp = cfg.loop
    if not (math.isfinite(lp.control_hz) and lp.control_hz > 0):
        raise ConfigError(f"loop.control_hz must be a finite number > 0, got {lp.control_hz}")
    if lp.physics_substeps < 1:
        raise ConfigError(f"loop.physics_substeps must be >= 1, got {lp.physics_substeps}")
    if lp.delay_samples < 0:
        raise ConfigError(f"loop.delay_samples must be >= 0, got {lp.delay_samples}")
    se, ac = cfg.sensing, cfg.actuation
    for key, v in (("sensing.noise_std_deg", se.noise_std_deg), ("sensing.counts_per_rev", se.counts_per_rev),
                   ("actuation.time_constant_s", ac.time_constant_s),
                   ("actuation.rotor_inertia_kgm2", ac.rotor_inertia_kgm2)):
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"{key} must be a finite number >= 0, got {v}")
    for key, v in (("sensing.velocity_cutoff_hz", se.velocity_cutoff_hz),
                   ("actuation.rate_limit_Nm_per_s", ac.rate_limit_Nm_per_s), ("actuation.gear_ratio", ac.gear_ratio)):
        if not v > 0:  # inf allowed: no filter / no rate limit
            raise ConfigError(f"{key} must be > 0 (inf for none), got {v}")
    for v in cfg.realism.noise_std_deg:
        if not (math.isfinite(v) and v >= 0):
            raise ConfigError(f"realism.noise_std_deg values must be finite and >= 0, got {v}")
    a_step = cfg.realism.alpha_step
    if not 1e-4 <= a_step <= 1 or abs(round(1.0 / a_step) * a_step - 1) > 1e-9:
        raise ConfigError(f"realism.alpha_step must divide [0, 1] evenly, got {cfg.realism.alpha_step}")
    ph = cfg.phase_alpha
    positive("phase_alpha.blend_s", ph.blend_s)
    positive("phase_alpha.learning_rate", ph.learning_rate)
    if ph.steps < 1:
        raise ConfigError(f"phase_alpha.steps must be >= 1, got {ph.steps}")
    if not 0.02 <= ph.grid_step <= 1 or abs(round(1.0 / ph.grid_step) * ph.grid_step - 1) > 1e-9:
        raise ConfigError(f"phase_alpha.grid_step must divide [0, 1] evenly and be >= 0.02 (the grid has "
                          f"(1/step + 1)^3 points), got {ph.grid_step}")
    for v in cfg.wearer_effort.fractions:
        if not 0.0 <= v <= 1.0:
            raise ConfigError(f"wearer_effort.fractions values must lie in [0, 1], got {v}")
    for v in cfg.realism.delay_samples:
        if not (v >= 0 and float(v).is_integer()):
            raise ConfigError(f"realism.delay_samples values must be whole numbers >= 0, got {v}")


def from_dict(data: dict[str, Any], quick: bool = False) -> Config:
    """Build and validate a :class:`Config` from nested dicts (a parsed TOML file).

    The user's values are validated first; ``quick`` then applies the :data:`QUICK` overlay.
    """
    if not isinstance(data, dict):
        raise ConfigError("a config must be a table of sections")
    hints = get_type_hints(Config)
    unknown = sorted(set(data) - set(hints), key=str)
    if unknown:
        raise ConfigError(f"unknown section [{unknown[0]}]; sections are {', '.join(hints)}")
    sections = {name: _section(name, cls, data.get(name, {})) for name, cls in hints.items()}
    cfg = Config(**sections)
    _validate(cfg)
    return apply_quick(cfg) if quick else cfg


def apply_quick(cfg: Config) -> Config:
    """The :data:`QUICK` overlay on a validated config (coarse grids, few GD steps)."""
    overlay = {k: v for k, v in QUICK.items() if not (k == "lqr" and len(cfg.lqr.q_scale) == 1)}
    # A protocol with one fixed Q (the paper's) keeps it: --quick coarsens searches, it never adds one.
    sections = {name: dataclasses.replace(getattr(cfg, name), **values) for name, values in overlay.items()}
    out = dataclasses.replace(cfg, **sections)
    _validate(out)
    return out


def load(path: str | Path, quick: bool = False) -> Config:
    """Read a TOML file into a validated :class:`Config` (``quick`` applies :data:`QUICK`)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {e}") from None
    try:
        return resolve_paths(from_dict(data, quick=quick), path.parent)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


PATH_SUFFIXES = (".xml", ".csv", ".txt", ".sto", ".mot")
"""Values of ``scenario.model``, ``scenario.reference`` and ``run.paper_preset_plants`` ending so (any case)
are file paths, resolved against the config file's folder (as is ``experiment.realistic_loop``, always a file)."""


def _is_path(value: str) -> bool:
    return value.lower().endswith(PATH_SUFFIXES) or "/" in value or "\\" in value


def resolve_paths(cfg: Config, base: Path) -> Config:
    """``cfg`` with relative file paths (model, reference, preset plants) made absolute against ``base``."""

    def fix(v: str) -> str:
        return str((base / v).resolve()) if _is_path(v) and not Path(v).is_absolute() else v

    sc = dataclasses.replace(cfg.scenario, model=fix(cfg.scenario.model), reference=fix(cfg.scenario.reference))
    run = dataclasses.replace(cfg.run, paper_preset_plants=tuple(fix(v) for v in cfg.run.paper_preset_plants))
    loop_file = cfg.experiment.realistic_loop
    ex = dataclasses.replace(cfg.experiment, realistic_loop=str((base / loop_file).resolve()) if loop_file and not
                             Path(loop_file).is_absolute() else loop_file)
    return dataclasses.replace(cfg, scenario=sc, run=run, experiment=ex)


def to_dict(cfg: Config) -> dict[str, Any]:
    """The config as nested plain dicts (lists for tuples), as written into ``summary.json``."""
    out = dataclasses.asdict(cfg)
    return {s: {k: list(v) if isinstance(v, tuple) else v for k, v in sec.items()} for s, sec in out.items()}


def with_seed(cfg: Config, seed: int | None, backend: str | None = None) -> Config:
    """``cfg`` with ``run.seed`` and ``scenario.backend`` replaced (``None``: unchanged): the CLI's overrides."""
    if seed is not None:
        cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, seed=seed))
    if backend is not None:
        if backend not in BACKENDS:
            raise ConfigError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
        cfg = dataclasses.replace(cfg, scenario=dataclasses.replace(cfg.scenario, backend=backend))
    return cfg
