"""The config sections of the research studies (``experiment.kind``; the studies live in ``sts_jax.studies``).

Each section is its fields (the unit in the key's name or its comment), its allowed choices, its range check
and its ``--quick`` overlay, side by side (see :mod:`sts_jax.config.base`). Gains are tuned as log-multipliers
of a base design (dimensionless): a bound ``b`` keeps them within [e^-b, e^b] x base.
"""

from __future__ import annotations

import dataclasses
import math

from sts_jax.config.base import Section, check_at_least_one, check_members, check_positive, divides_unit
from sts_jax.config.errors import ConfigError
from sts_jax.config.sections import LQR_RULES
from sts_jax.conventions import EXPERIMENT_KINDS

FULL_GAIN_METHODS: tuple[str, ...] = ("gradient", "cmaes")
"""Tuners compared by the ``full_gain`` study."""

FULL_GAIN_GROUPS: tuple[str, ...] = ("pid", "lqr", "alpha")
"""Gain groups the ``full_gain`` study may tune (``sts_jax.tuning.gain_space.GROUPS``)."""

ROBUST_GROUPS: tuple[str, ...] = ("pid", "lqr", "alpha")
"""Gain groups the ``robust`` study may tune (``sts_jax.tuning.gain_space.GROUPS``)."""


def _check_alpha_step(key: str, step: float) -> None:
    """An alpha grid step (dimensionless) of at least 1e-3 that divides [0, 1] evenly."""
    if not 1e-3 <= step <= 1 or not divides_unit(step):
        raise ConfigError(f"{key} must divide [0, 1] evenly and be >= 1e-3, got {step}")


@dataclasses.dataclass(frozen=True)
class Experiment(Section):
    """``[experiment]``: which study runs ("": the alpha study; else one of ``conventions.EXPERIMENT_KINDS``)
    and the config file whose ``[loop]``, ``[sensing]``, ``[actuation]`` are the realistic preset."""

    kind: str = ""
    realistic_loop: str = ""

    CHOICES = {"kind": ("",) + EXPERIMENT_KINDS}
    FILE_KEYS = ("realistic_loop",)


@dataclasses.dataclass(frozen=True)
class FullGain(Section):
    """``[full_gain]``: every gain of a design tuned at once by the methods of :data:`FULL_GAIN_METHODS`."""

    methods: tuple[str, ...] = ("gradient",)  # of FULL_GAIN_METHODS
    groups: tuple[str, ...] = ("pid", "lqr", "alpha")  # of FULL_GAIN_GROUPS (sts_jax.tuning.gain_space.GROUPS)
    tie_sides: bool = True
    log_bound: float = 3.0  # |log multiplier| bound b: gains within [e^-b, e^b] x base
    budget_rollouts: int = 240  # rollouts per method on the ideal loop
    budget_rollouts_realistic: int = 48  # rollouts per method on experiment.realistic_loop
    optimizer: str = "adam"
    learning_rate: float = 0.05  # gradient step in log-multiplier units
    gradient_starts: int = 1  # start 0 the base design, others base + sigma_init N(0, I)
    population_size: int = 16
    sigma_init: float = 0.5  # CMA-ES initial std (log-multiplier units)
    ensemble_steps: int = 12  # descent steps of the ensemble-tuned gradient (training ensemble; 0: none)
    ensemble_generations: int = 4  # generations of the ensemble-tuned CMA-ES (training ensemble; 0: none)

    CHOICES = {"optimizer": ("adam", "rprop")}
    QUICK = {
        "budget_rollouts": 16,
        "budget_rollouts_realistic": 4,
        "population_size": 4,
        "gradient_starts": 1,
        "ensemble_steps": 2,
        "ensemble_generations": 1,
    }

    def check(self) -> None:
        check_members("full_gain.methods", self.methods, FULL_GAIN_METHODS, "method", twice="value")
        check_members("full_gain.groups", self.groups, FULL_GAIN_GROUPS, "group", twice="value")
        for key in ("log_bound", "learning_rate", "sigma_init"):
            check_positive(f"full_gain.{key}", getattr(self, key))
        check_at_least_one("full_gain.gradient_starts", self.gradient_starts)
        check_positive("full_gain.ensemble_steps", self.ensemble_steps, strict=False)
        check_positive("full_gain.ensemble_generations", self.ensemble_generations, strict=False)
        if self.population_size < 4:
            raise ConfigError(
                f"full_gain.population_size must be >= 4 (CMA-ES recombines the better half), got "
                f"{self.population_size}"
            )
        for key in ("budget_rollouts", "budget_rollouts_realistic"):
            budget = getattr(self, key)
            if "gradient" in self.methods and budget < self.gradient_starts:
                raise ConfigError(
                    f"full_gain.{key} = {budget} is below full_gain.gradient_starts = "
                    f"{self.gradient_starts} (one rollout per start and gradient evaluation)"
                )
            if "cmaes" in self.methods and budget < self.population_size:
                raise ConfigError(
                    f"full_gain.{key} = {budget} is below full_gain.population_size = "
                    f"{self.population_size} (one generation)"
                )


@dataclasses.dataclass(frozen=True)
class Population(Section):
    """``[population]``: the wearers of the ``robust`` study, drawn independently and uniformly."""

    size: int = 64  # wearers per population (train and test alike)
    body_mass_kg: tuple[float, ...] = (50.0, 110.0)  # [lo, hi], uniform
    height_m: tuple[float, ...] = (1.50, 1.95)  # [lo, hi], uniform (independent of mass)
    asymmetry: float = 0.20  # A: a ~ U(-A, A), side mass scales (1 + a/2, 1 - a/2)
    effort_fraction: tuple[float, ...] = (0.0, 0.5)  # [lo, hi], uniform: the wearer's share of the torque

    QUICK = {"size": 8}

    def check(self) -> None:
        check_at_least_one("population.size", self.size)
        for key, lo_min, hi_max in (
            ("body_mass_kg", 0.0, math.inf),
            ("height_m", 0.0, math.inf),
            ("effort_fraction", 0.0, 1.0),
        ):
            r = getattr(self, key)
            if len(r) != 2 or not (r[0] <= r[1]):
                raise ConfigError(f"population.{key} must be [lo, hi] with lo <= hi, got {list(r)}")
            if not (r[0] > lo_min if key != "effort_fraction" else r[0] >= lo_min) or r[1] > hi_max:
                raise ConfigError(
                    f"population.{key} = {list(r)} is out of range ({'[0, 1]' if key == 'effort_fraction' else '> 0'})"
                )
        if not 0.0 <= self.asymmetry < 1.0:
            raise ConfigError(
                f"population.asymmetry must lie in [0, 1) (side mass scales 1 +- a/2), got {self.asymmetry}"
            )


@dataclasses.dataclass(frozen=True)
class Robust(Section):
    """``[robust]``: one controller tuned for a population's mean J and its tail (``[population]``)."""

    risk: str = "cvar"  # the tail measure tuned beside the mean: "cvar" or "worst"
    cvar_level: float = 0.8  # beta: CVaR is the mean of the worst 1 - beta fraction
    groups: tuple[str, ...] = ("pid", "alpha")  # of ROBUST_GROUPS (sts_jax.tuning.gain_space.GROUPS)
    tie_sides: bool = True  # one gain per joint type (both sides equal)
    log_bound: float = 3.0  # |log multiplier| bound b: gains within [e^-b, e^b] x base
    steps: int = 30  # gradient steps per tuner (nominal, mean and tail: the same budget)
    optimizer: str = "rprop"
    learning_rate: float = 0.05  # first step, log-multiplier (and logit-alpha) units
    fall_penalty: float = 1.0  # P added to a fallen member's J in the objective, units of J
    gradient_mode: str = "auto"  # "forward", "reverse" or "auto" (tuning.gradient_mode)
    reject_new_falls: bool = True  # roll back a step after which more training members fall
    alpha_step: float = 0.02  # step of the per-member alpha grid (base gains)

    CHOICES = {
        "risk": ("mean", "cvar", "worst"),
        "optimizer": ("rprop", "adam"),
        "gradient_mode": ("auto", "forward", "reverse"),
    }
    QUICK = {"steps": 3, "alpha_step": 0.1}

    def check(self) -> None:
        if not 0.0 <= self.cvar_level < 1.0:
            raise ConfigError(
                f"robust.cvar_level must lie in [0, 1) (the worst 1 - level fraction), got {self.cvar_level}"
            )
        check_members("robust.groups", self.groups, ROBUST_GROUPS, "group")
        check_at_least_one("robust.steps", self.steps)
        for key in ("log_bound", "learning_rate"):
            check_positive(f"robust.{key}", getattr(self, key))
        check_positive("robust.fall_penalty", self.fall_penalty, strict=False)
        _check_alpha_step("robust.alpha_step", self.alpha_step)


@dataclasses.dataclass(frozen=True)
class TVLQR(Section):
    """``[tvlqr]``: the time-varying LQR along the reference (a Riccati ODE solved backwards in time)."""

    final_cost: str = "care"  # P(T): "care", the CARE solution at the last sample (= the fixed LQR's)
    rtol: float = 1.0e-10  # Riccati ODE (diffrax Tsit5, PID step control): relative tolerance
    atol: float = 1.0e-10  # absolute tolerance, units of P
    max_steps: int = 100000  # step cap of the Riccati solve (exhausted: NaN gains, an error)
    lqr_rules: tuple[str, ...] = ("paper", "inertia_scaled")  # Q, R rules compared (tuning.lqr_weights_by_rule)
    inertia_q_scale: float = 10.0  # common Q multiplier of the "inertia_scaled" rule
    alpha_step: float = 0.02  # alpha grid of both Hybrids, [0, 1]
    mismatch_body_mass_kg: tuple[float, ...] = (60.0, 90.0)  # wearers the nominal designs are also run on, kg
    integral_weight: float = 4.0  # LQI variants: Q on int (q - q_ref) dt = this x Q's angle block, 1/s^2
    weight_scales: tuple[float, ...] = (0.1, 0.3, 1.0, 3.0, 10.0)  # TVLQR's Q multipliers searched (1 added)

    CHOICES = {"final_cost": ("care",)}
    QUICK = {"alpha_step": 0.25, "weight_scales": (1.0, 10.0)}

    def check(self) -> None:
        for key in ("rtol", "atol", "inertia_q_scale", "integral_weight"):
            check_positive(f"tvlqr.{key}", getattr(self, key))
        for v in self.weight_scales:
            check_positive("tvlqr.weight_scales", v)
        check_at_least_one("tvlqr.max_steps", self.max_steps)
        check_members("tvlqr.lqr_rules", self.lqr_rules, LQR_RULES, "rule")
        _check_alpha_step("tvlqr.alpha_step", self.alpha_step)
        for m in self.mismatch_body_mass_kg:
            if not m > 0:
                raise ConfigError(f"tvlqr.mismatch_body_mass_kg values must be > 0, got {m}")


@dataclasses.dataclass(frozen=True)
class PhaseAlpha(Section):
    """``[phase_alpha]``: one alpha per sit-to-stand phase: the width of the smooth switch between phases,
    s; the step of the grid over the three alphas; gradient steps and first step on their logits."""

    blend_s: float = 0.05
    grid_step: float = 0.1
    steps: int = 40
    learning_rate: float = 0.3

    QUICK = {"grid_step": 0.25, "steps": 4}

    def check(self) -> None:
        check_positive("phase_alpha.blend_s", self.blend_s)
        check_positive("phase_alpha.learning_rate", self.learning_rate)
        check_at_least_one("phase_alpha.steps", self.steps)
        if not 0.02 <= self.grid_step <= 1 or not divides_unit(self.grid_step):
            raise ConfigError(
                f"phase_alpha.grid_step must divide [0, 1] evenly and be >= 0.02 (the grid has "
                f"(1/step + 1)^3 points), got {self.grid_step}"
            )


@dataclasses.dataclass(frozen=True)
class WearerEffort(Section):
    """``[wearer_effort]``: the wearer's shares of the inverse-dynamics torque, each in [0, 1], each a rerun
    of the study."""

    fractions: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 0.9)

    QUICK = {"fractions": (0.0, 0.5)}

    def check(self) -> None:
        for v in self.fractions:
            if not 0.0 <= v <= 1.0:
                raise ConfigError(f"wearer_effort.fractions values must lie in [0, 1], got {v}")


@dataclasses.dataclass(frozen=True)
class ContactDesign(Section):
    """``[contact_design]``: the law designed on the contact plant (:mod:`sts_jax.studies.contact_design`).

    The nominal: the seat-consistent re-plan (``seat_allowance_m``, ``replan_margin_m``, ``smoothing_s``) and
    the shooting search of a stiff PD's target offsets at ``free_knots_s`` (CMA-ES: ``generations`` x
    ``population``, initial ``std_deg``, a penalty of ``margin_penalty_per_m`` per metre of CoM margin short
    of ``margin_goal_m``). The LQG about it: Q on the joint angles, the base pitch and every velocity, R on
    the torques, the process noise of an unmodelled acceleration; the realistic loop's IMU noise (the encoder
    noise, delay and motor lag are ``experiment.realistic_loop``'s) and its noise seeds."""

    seat_allowance_m: float = 3.0e-4  # seat spheres may sink this far into the seat in the re-plan
    replan_margin_m: float = 0.06  # re-plan: CoM this far ahead of the heels once over the feet
    smoothing_s: float = 0.02  # Gaussian smoothing (std) of the re-plan's change to the reference
    kp_Nm_per_rad: float = 1500.0  # the shooting search's joint PD
    kd_Nms_per_rad: float = 10.0
    hold_until_s: float = 0.4  # offsets zero up to here (the seated start is the reference's)
    free_knots_s: tuple[float, ...] = (0.6, 0.85, 1.1, 1.35, 1.6, 1.85, 2.1, 2.35, 2.6)
    generations: int = 60
    population: int = 16
    std_deg: float = 1.0  # CMA-ES initial std of the knots' offsets
    margin_goal_m: float = 0.05
    margin_penalty_per_m: float = 200.0
    seated_foot_penalty: float = 0.0  # fitness per unit share of seated samples with a foot lifted
    joint_weight_per_rad2: float = 1.0e3  # Q: joint angles
    pitch_weight_per_rad2: float = 1.0e2  # Q: base pitch
    velocity_weight: float = 1.0  # Q: every velocity, per (rad/s)^2 or (m/s)^2
    torque_weight_per_N2m2: float = 1.0e-2  # R
    accel_noise_rad_s2: float = 1.0  # process noise: an unmodelled acceleration of this std on every velocity
    imu_pitch_noise_deg: float = 0.1  # realistic loop: pelvis IMU pitch noise (std per sample)
    imu_rate_noise_deg_s: float = 0.5  # and its pitch-rate noise
    seeds: int = 10  # realistic loop: noise seeds of the nominal wearer
    mismatch_body_mass_kg: tuple[float, ...] = (60.0, 90.0)  # other wearers the nominal design is run on
    horizon_s: float = math.inf  # design and roll out over the reference's first horizon_s (inf: all of it)

    INFINITE = frozenset({"horizon_s"})
    QUICK = {"generations": 2, "population": 4, "seeds": 1, "mismatch_body_mass_kg": (90.0,), "horizon_s": 1.0}

    def check(self) -> None:
        for key in (
            "replan_margin_m",
            "smoothing_s",
            "kp_Nm_per_rad",
            "std_deg",
            "margin_goal_m",
            "joint_weight_per_rad2",
            "pitch_weight_per_rad2",
            "velocity_weight",
            "torque_weight_per_N2m2",
            "accel_noise_rad_s2",
        ):
            check_positive(f"contact_design.{key}", getattr(self, key))
        for key in (
            "seat_allowance_m",
            "kd_Nms_per_rad",
            "margin_penalty_per_m",
            "hold_until_s",
            "seated_foot_penalty",
        ):
            check_positive(f"contact_design.{key}", getattr(self, key), strict=False)
        for key in ("imu_pitch_noise_deg", "imu_rate_noise_deg_s"):
            check_positive(f"contact_design.{key}", getattr(self, key), strict=False)
        for key in ("generations", "seeds"):
            check_at_least_one(f"contact_design.{key}", getattr(self, key))
        if self.population < 4:
            raise ConfigError(f"contact_design.population must be >= 4 (CMA-ES), got {self.population}")
        knots = (self.hold_until_s, *self.free_knots_s)
        if any(b <= a for a, b in zip(knots, knots[1:])):
            raise ConfigError(
                f"contact_design.free_knots_s must increase and start after hold_until_s = {self.hold_until_s}, "
                f"got {list(self.free_knots_s)}"
            )
        for m in self.mismatch_body_mass_kg:
            if not m > 0:
                raise ConfigError(f"contact_design.mismatch_body_mass_kg values must be > 0, got {m}")
        if not self.free_knots_s[0] < self.horizon_s:
            raise ConfigError(
                f"contact_design.horizon_s = {self.horizon_s} leaves no free knot (the first is at "
                f"{self.free_knots_s[0]} s)"
            )


@dataclasses.dataclass(frozen=True)
class ContactRobust(Section):
    """``[contact_robust]``: one law for the population on the contact plant
    (:mod:`sts_jax.studies.contact_robust`, :mod:`sts_jax.tuning.contact_robust`).

    The PD part of the blend (knots' offsets, gain factors, feed-forward share) searched by CMA-ES over the
    first ``train_members`` of the training ensemble (``generations`` x ``population``, initial std
    ``std_deg``, ``std_log_gain``, ``std_feedforward`` per kind of entry), the objective
    ``10 x (1 - stand rate) + 0.1 x CVaR_level(score)``; the blend's weight on the LQG on ``alpha_grid``;
    every controller then on the held-out test ensemble (``[ensemble]``'s test members) in the ideal and the
    realistic loop."""

    train_members: int = 12  # training members the search sees (the first of [ensemble]'s training ensemble)
    generations: int = 10
    population: int = 10
    std_deg: float = 1.0  # CMA-ES initial std of the knots' offsets, deg
    std_log_gain: float = 0.25  # of the gain factors' natural logarithms
    std_feedforward: float = 0.25  # of the feed-forward share
    cvar_level: float = 0.75
    alpha_grid: tuple[float, ...] = (0.0, 0.1, 0.3, 0.5, 1.0)  # the blend's weight on the LQG
    search_loops: tuple[str, ...] = ("ideal", "realistic")  # the loops a robust PD is searched for

    QUICK = {"train_members": 2, "generations": 1, "population": 4, "alpha_grid": (0.0, 1.0)}

    def check(self) -> None:
        check_at_least_one("contact_robust.train_members", self.train_members)
        check_at_least_one("contact_robust.generations", self.generations)
        if self.population < 4:
            raise ConfigError(f"contact_robust.population must be >= 4 (CMA-ES), got {self.population}")
        for key in ("std_deg", "std_log_gain", "std_feedforward"):
            check_positive(f"contact_robust.{key}", getattr(self, key))
        if not 0.0 <= self.cvar_level < 1.0:
            raise ConfigError(f"contact_robust.cvar_level must lie in [0, 1), got {self.cvar_level}")
        if not self.alpha_grid or any(not 0.0 <= a <= 1.0 for a in self.alpha_grid):
            raise ConfigError(f"contact_robust.alpha_grid values must lie in [0, 1], got {list(self.alpha_grid)}")
        for loop in self.search_loops:
            if loop not in ("ideal", "realistic"):
                raise ConfigError(f"contact_robust.search_loops values must be 'ideal' or 'realistic', got {loop!r}")
