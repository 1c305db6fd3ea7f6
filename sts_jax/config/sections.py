"""The core config sections: the problem (scenario, wearer, weights), the loop, the tuners and the run.

Each section is its fields (the unit in the key's name), its allowed choices, its range check and its
``--quick`` overlay, side by side (see :mod:`sts_jax.config.base`). Defaults are the values of
``tuning/retuned.toml``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Self

from sts_jax.config.base import Section, check_at_least_one, check_members, check_positive, check_seed, divides_unit
from sts_jax.config.errors import ConfigError
from sts_jax.conventions import BACKENDS, CONTACT_MODELS, MODELS, SEGMENTS

LQR_RULES: tuple[str, ...] = ("inertia_scaled", "paper")
"""Rules that choose the LQR's Q and R (``tuning.lqr_weights_by_rule``)."""


def _check_finite_nonnegative(key: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"{key} must be a finite number >= 0, got {value}")


def _check_positive_or_none(key: str, value: float) -> None:
    if not value > 0:  # inf allowed where the section lists the key in INFINITE: no filter / no rate limit
        raise ConfigError(f"{key} must be > 0 (inf for none), got {value}")


@dataclasses.dataclass(frozen=True)
class Scenario(Section):
    """``[scenario]``: the plant, the simulator and the reference motion.

    ``model``: a shipped plant (``conventions.MODELS``) or an MJCF file; ``reference``: a shipped reference
    or a CSV / .txt / .sto / .mot file; ``motion_duration_s``: 0 keeps a file's own duration, > 0 stretches
    the motion to that many s; ``hold_s``: the hold at the final pose after the motion, s;
    ``operating_point``: the LQR's linearisation pose ("end": standing, "start": seated). For a reference
    file: ``reference_units`` ("auto" reads the unit from the column names, else "deg" or "rad"),
    ``reference_flip`` the joints (of "hip", "knee", "ankle") whose file sign is opposite to flexion-positive
    (e.g. ``["knee"]`` for a gait2392-style knee), ``reference_cutoff_hz`` the zero-lag Butterworth cut-off.
    ``contact``: true simulates the rollouts on the plant's contact model (``conventions.CONTACT_MODELS``: a
    floating base on a floor and a seat, so the wearer can fall; MJX only) while the controllers are still
    designed on the welded plant; false (the default) keeps the feet welded.
    """

    name: str = "retuned"
    model: str = "human_exo"
    backend: str = "mjx"
    reference: str = "default"
    motion_duration_s: float = 0.0
    hold_s: float = 1.0
    operating_point: str = "end"
    precision: str = "float64"
    reference_units: str = "auto"
    reference_flip: tuple[str, ...] = ()
    reference_cutoff_hz: float = 6.0
    contact: bool = False

    CHOICES = {
        "backend": BACKENDS,
        "operating_point": ("end", "start"),
        "precision": ("float64", "float32"),
        "reference_units": ("auto", "deg", "rad"),
    }
    PATH_KEYS = ("model", "reference")

    def check(self) -> None:
        check_positive("scenario.hold_s", self.hold_s, strict=False)
        check_positive("scenario.motion_duration_s", self.motion_duration_s, strict=False)
        if not self.name.strip():
            raise ConfigError("scenario.name must not be empty")
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", self.name) or ".." in self.name:
            raise ConfigError(
                f"scenario.name {self.name!r} must be one folder name (letters, digits, _ . -; no '/' or '..'): "
                "it names the default output folder results/<name>; --out writes anywhere"
            )
        check_members("scenario.reference_flip", self.reference_flip, ("hip", "knee", "ankle"), "joint")
        check_positive("scenario.reference_cutoff_hz", self.reference_cutoff_hz)
        if self.contact and self.model not in CONTACT_MODELS:
            raise ConfigError(
                f"scenario.contact = true needs a plant with a contact model ({', '.join(CONTACT_MODELS)}); "
                f"{self.model!r} has none"
            )
        if self.contact and self.backend != "mjx":
            raise ConfigError(
                f"scenario.contact = true runs on backend 'mjx' (backend {self.backend!r} has no contacts)"
            )


_SEGMENTS: tuple[str, ...] = SEGMENTS
_SEGMENT_KEYS = ("segment_mass_scale", "segment_length_scale", "segment_com_scale")


@dataclasses.dataclass(frozen=True)
class Wearer(Section):
    """``[wearer]``: body mass, kg; height, m; passive joint damping, N m s/rad; ``effort_fraction``: the
    share of the inverse-dynamics torque the wearer's muscles supply, in [0, 1] (0: passive).

    The wearer's own segments (dimensionless factors on de Leva's wearer scaled by mass and stature, one per
    segment in the order head, trunk, upper_arm, forearm, hand, thigh, shank, foot; all 1: de Leva's):
    ``segment_mass_scale`` (renormalised so the wearer keeps ``body_mass_kg``), ``segment_length_scale`` (on
    top of the stature: trunk, thigh and shank move the joints; head and arms follow the trunk; the welded foot
    keeps its geometry) and ``segment_com_scale`` (each CoM's offset from its body's origin joint);
    ``side_mass_scale``: [right, left] factors on every wearer part of that side (left/right asymmetry; the
    total changes unless they average 1). ``anthropometrics``: a CSV file giving the three segment factors per
    segment instead (columns ``segment``, ``mass_scale``, ``length_scale``, ``com_scale``:
    :func:`sts_jax.plant.anthropometry.read_anthropometrics`); "" for none.
    """

    body_mass_kg: float = 75.0
    height_m: float = 1.75
    joint_damping_Nms_per_rad: float = 0.0
    effort_fraction: float = 0.0
    allow_implausible: bool = False  # true: accept a body mass or stature outside PLAUSIBLE
    segment_mass_scale: tuple[float, ...] = (1.0,) * len(_SEGMENTS)
    segment_length_scale: tuple[float, ...] = (1.0,) * len(_SEGMENTS)
    segment_com_scale: tuple[float, ...] = (1.0,) * len(_SEGMENTS)
    side_mass_scale: tuple[float, ...] = (1.0, 1.0)
    anthropometrics: str = ""

    PLAUSIBLE = {"body_mass_kg": (30.0, 200.0), "height_m": (1.0, 2.3)}
    FILE_KEYS = ("anthropometrics",)

    def check(self) -> None:
        check_positive("wearer.body_mass_kg", self.body_mass_kg)
        check_positive("wearer.height_m", self.height_m)
        for key, (lo, hi) in self.PLAUSIBLE.items():
            v = getattr(self, key)
            if not self.allow_implausible and not lo <= v <= hi:
                raise ConfigError(
                    f"wearer.{key} = {v:g} is outside the plausible range {lo:g}-{hi:g} (set "
                    "wearer.allow_implausible = true to run it anyway)"
                )
        check_positive("wearer.joint_damping_Nms_per_rad", self.joint_damping_Nms_per_rad, strict=False)
        if not 0.0 <= self.effort_fraction <= 1.0:
            raise ConfigError(
                f"wearer.effort_fraction must lie in [0, 1] (0: passive wearer), got {self.effort_fraction}"
            )
        names = {key: f"one per de Leva segment ({', '.join(_SEGMENTS)})" for key in _SEGMENT_KEYS}
        names["side_mass_scale"] = "right then left"
        for key, what in names.items():
            v = getattr(self, key)
            n = len(getattr(Wearer, key))
            if len(v) != n:
                raise ConfigError(f"wearer.{key} must list {n} factors, {what}; got {len(v)}: {list(v)}")
            for x in v:
                check_positive(f"wearer.{key}", x)
        if self.anthropometrics:
            if not self.anthropometrics.lower().endswith(".csv"):
                raise ConfigError(f"wearer.anthropometrics must name a .csv file, got {self.anthropometrics!r}")
            both = [k for k in _SEGMENT_KEYS if getattr(self, k) != getattr(Wearer, k)]
            if both:
                raise ConfigError(
                    f"wearer.anthropometrics and wearer.{both[0]} both give segment factors: give them in one place"
                )


@dataclasses.dataclass(frozen=True)
class Weights(Section):
    """``[weights]``: J = w1 RMSE_total + w2 effort; w1 per rad (RMSE over the motion), w2 per N^2 m^2 s
    (the integral of ||tau||^2 dt)."""

    w1_per_rad: float = 1.0
    w2_per_N2m2s: float = 1.0e-6

    def check(self) -> None:
        check_positive("weights.w1_per_rad", self.w1_per_rad, strict=False)
        check_positive("weights.w2_per_N2m2s", self.w2_per_N2m2s, strict=False)
        if self.w1_per_rad == 0 and self.w2_per_N2m2s == 0:
            raise ConfigError("weights.w1_per_rad and weights.w2_per_N2m2s cannot both be 0")


@dataclasses.dataclass(frozen=True)
class Loop(Section):
    """``[loop]``: control rate, Hz; physics steps per control sample; command delay, whole control samples."""

    control_hz: float = 1000.0
    physics_substeps: int = 1
    delay_samples: int = 0

    def check(self) -> None:
        if not (math.isfinite(self.control_hz) and self.control_hz > 0):
            raise ConfigError(f"loop.control_hz must be a finite number > 0, got {self.control_hz}")
        check_at_least_one("loop.physics_substeps", self.physics_substeps)
        if self.delay_samples < 0:
            raise ConfigError(f"loop.delay_samples must be >= 0, got {self.delay_samples}")


@dataclasses.dataclass(frozen=True)
class Sensing(Section):
    """``[sensing]``: "ideal" (the true state) or "encoder": angle noise, deg rms; counts per revolution (0:
    no quantisation); velocity from the measured angle, low-passed at ``velocity_cutoff_hz``, Hz (inf: none)."""

    model: str = "ideal"
    noise_std_deg: float = 0.0
    counts_per_rev: float = 0.0
    estimate_velocity: bool = False
    velocity_cutoff_hz: float = float("inf")

    CHOICES = {"model": ("ideal", "encoder")}
    INFINITE = frozenset({"velocity_cutoff_hz"})

    def check(self) -> None:
        _check_finite_nonnegative("sensing.noise_std_deg", self.noise_std_deg)
        _check_finite_nonnegative("sensing.counts_per_rev", self.counts_per_rev)
        _check_positive_or_none("sensing.velocity_cutoff_hz", self.velocity_cutoff_hz)


@dataclasses.dataclass(frozen=True)
class Actuation(Section):
    """``[actuation]``: "ideal" (the command, saturated) or "motor": first-order lag, s; torque rate limit,
    N m/s (inf: none); gear ratio; rotor inertia, kg m^2 (reflected to the joint as ratio^2 x inertia)."""

    model: str = "ideal"
    time_constant_s: float = 0.0
    rate_limit_Nm_per_s: float = float("inf")
    gear_ratio: float = 1.0
    rotor_inertia_kgm2: float = 0.0

    CHOICES = {"model": ("ideal", "motor")}
    INFINITE = frozenset({"rate_limit_Nm_per_s"})

    def check(self) -> None:
        _check_finite_nonnegative("actuation.time_constant_s", self.time_constant_s)
        _check_finite_nonnegative("actuation.rotor_inertia_kgm2", self.rotor_inertia_kgm2)
        _check_positive_or_none("actuation.rate_limit_Nm_per_s", self.rate_limit_Nm_per_s)
        _check_positive_or_none("actuation.gear_ratio", self.gear_ratio)


@dataclasses.dataclass(frozen=True)
class PIDTuning(Section):
    """``[pid_tuning]``: per joint type, a grid on J over multipliers (dimensionless) of the paper's Kp and
    Ki (ratio kept) and of its Kd, repeated ``passes`` times; ``enabled = false``: Table 3's gains as they are.
    ``objective = "ensemble"`` runs the same search a second time on the training ensemble's risk (CVaR of J +
    P x fell, ``[ensemble]``) and scores its answer on the held-out test ensemble beside the nominal-tuned PID
    (``"PID (ensemble-tuned search)"``); the study's PID, and the Hybrid's PID part, stay the nominal-tuned."""

    enabled: bool = True
    kp_scale: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    kd_scale: tuple[float, ...] = (1.0, 2.0, 4.0, 8.0, 16.0)
    passes: int = 2
    objective: str = "nominal"  # "ensemble": also the same search on the training ensemble's risk, scored apart

    CHOICES = {"objective": ("nominal", "ensemble")}
    QUICK = {"kp_scale": (2.0, 8.0, 32.0), "kd_scale": (2.0, 8.0), "passes": 1}

    def check(self) -> None:
        for key in ("kp_scale", "kd_scale"):
            for v in getattr(self, key):
                check_positive(f"pid_tuning.{key}", v)
        check_at_least_one("pid_tuning.passes", self.passes)


@dataclasses.dataclass(frozen=True)
class LQR(Section):
    """``[lqr]``: the rule for Q and R (:data:`LQR_RULES`) and the common multipliers of Q (dimensionless)
    chosen on J; a single ``1.0`` turns that search off."""

    rule: str = "inertia_scaled"
    q_scale: tuple[float, ...] = (1.0, 10.0, 100.0, 1000.0)

    CHOICES = {"rule": LQR_RULES}
    QUICK = {"q_scale": (1.0, 100.0)}

    def check(self) -> None:
        for v in self.q_scale:
            check_positive("lqr.q_scale", v)

    def quick(self) -> Self:
        """A protocol with one fixed Q (the paper's) keeps it: ``--quick`` coarsens searches, it never adds one."""
        return self if len(self.q_scale) == 1 else super().quick()


@dataclasses.dataclass(frozen=True)
class Hybrid(Section):
    """``[hybrid]``: the Hybrid's PID part: the tuned PID gains, those x the paper's Hybrid/PID gain ratios,
    or the paper's own Hybrid PID part (Table 3)."""

    pid_part: str = "tuned_pid"

    CHOICES = {"pid_part": ("tuned_pid", "paper_ratio", "paper")}


@dataclasses.dataclass(frozen=True)
class AlphaGrid(Section):
    """``[alpha_grid]``: the step of the grid over alpha in [0, 1] (dimensionless)."""

    step: float = 0.01

    QUICK = {"step": 0.1}

    def check(self) -> None:
        if not 1e-4 <= self.step <= 1:
            raise ConfigError(f"alpha_grid.step must be in (0, 1] and at least 1e-4, got {self.step}")
        if not divides_unit(self.step):
            raise ConfigError(f"alpha_grid.step must divide [0, 1] evenly (e.g. 0.01, 0.05), got {self.step}")


@dataclasses.dataclass(frozen=True)
class Gradient(Section):
    """``[gradient]``: gradient descent on theta = logit(alpha): initial alphas in (0, 1), the optimizer,
    its first step in theta units, the number of steps, per-step rematerialisation (reverse mode)."""

    starts: tuple[float, ...] = (0.1, 0.5, 0.9)
    optimizer: str = "rprop"
    learning_rate: float = 0.3
    steps: int = 40
    checkpoint: bool = False

    CHOICES = {"optimizer": ("rprop", "adam")}
    QUICK = {"steps": 4}

    def check(self) -> None:
        for a in self.starts:
            if not 0 < a < 1:
                raise ConfigError(f"gradient.starts values must lie in (0, 1) (alpha = sigmoid(theta)), got {a}")
        check_positive("gradient.learning_rate", self.learning_rate)
        check_at_least_one("gradient.steps", self.steps)


@dataclasses.dataclass(frozen=True)
class WeightSweep(Section):
    """``[weight_sweep]``: alpha*(w2/w1) at ``points`` log-spaced ratios w2/w1 (rad per N^2 m^2 s) in
    [min, max]."""

    w2_over_w1_min: float = 1.0e-8
    w2_over_w1_max: float = 1.0e-4
    points: int = 17

    QUICK = {"points": 5}

    def check(self) -> None:
        check_positive("weight_sweep.w2_over_w1_min", self.w2_over_w1_min)
        if self.w2_over_w1_max <= self.w2_over_w1_min:
            raise ConfigError("weight_sweep.w2_over_w1_max must exceed weight_sweep.w2_over_w1_min")
        if self.points < 2:
            raise ConfigError(f"weight_sweep.points must be >= 2, got {self.points}")


@dataclasses.dataclass(frozen=True)
class Run(Section):
    """``[run]``: the seed (sensing noise, populations), rollouts per vmapped batch, and the plants (shipped
    names or MJCF files) on which the paper's Table 3 presets run as they are."""

    seed: int = 0
    batch_chunk: int = 64
    paper_preset_plants: tuple[str, ...] = ("human_exo",)

    PATH_KEYS = ("paper_preset_plants",)
    QUICK = {"batch_chunk": 11}

    def check(self) -> None:
        check_seed("run.seed", self.seed)
        for name in self.paper_preset_plants:
            if name not in MODELS and not name.endswith(".xml"):
                raise ConfigError(
                    f"run.paper_preset_plants: unknown model {name!r}; use {', '.join(MODELS)} or an .xml path"
                )
        check_at_least_one("run.batch_chunk", self.batch_chunk)


@dataclasses.dataclass(frozen=True)
class Realism(Section):
    """``[realism]``: the studies (config files) rerun on the realistic loop, the swept angle-noise levels,
    deg rms, and command delays, whole control samples, and the alpha grid step of each level."""

    studies: tuple[str, ...] = ()
    noise_std_deg: tuple[float, ...] = (0.0, 0.01, 0.02, 0.05, 0.1, 0.2)
    delay_samples: tuple[float, ...] = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0)
    alpha_step: float = 0.02

    QUICK = {"noise_std_deg": (0.0, 0.1), "delay_samples": (0.0, 5.0)}

    def check(self) -> None:
        for v in self.noise_std_deg:
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"realism.noise_std_deg values must be finite and >= 0, got {v}")
        if not 1e-4 <= self.alpha_step <= 1 or not divides_unit(self.alpha_step):
            raise ConfigError(f"realism.alpha_step must divide [0, 1] evenly, got {self.alpha_step}")
        for v in self.delay_samples:
            if not (v >= 0 and float(v).is_integer()):
                raise ConfigError(f"realism.delay_samples values must be whole numbers >= 0, got {v}")


def _check_range(key: str, r: tuple[float, ...], lo_min: float, hi_max: float, strict_lo: bool = False) -> None:
    """A ``[lo, hi]`` pair with ``lo <= hi`` inside ``(lo_min or [lo_min, hi_max]``, in the key's unit."""
    if len(r) != 2 or not r[0] <= r[1]:
        raise ConfigError(f"{key} must be [lo, hi] with lo <= hi, got {list(r)}")
    if not (r[0] > lo_min if strict_lo else r[0] >= lo_min) or r[1] > hi_max:
        bounds = f"{'(' if strict_lo else '['}{lo_min:g}, {hi_max:g}]"
        raise ConfigError(f"{key} = {list(r)} is out of range {bounds}")


@dataclasses.dataclass(frozen=True)
class Ensemble(Section):
    """``[ensemble]``: the held-out wearers and loops every controller is scored on beside the nominal rollout.

    Each of ``size`` members is a wearer (body mass, stature, a mass, length and CoM-offset factor per de Leva
    segment, left/right
    asymmetry, the effort it actually supplies) and a loop (command delay, encoder noise with its own seed,
    motor lag), drawn uniformly and independently. The training ensemble (``train_seed``) is what tuners see;
    every reported ensemble number is on the test ensemble (``test_seed``), which no tuner sees. Ranges and
    why (docs, Results, held-out ensemble): 50-110 kg and 1.50-1.95 m span about the 5th-percentile woman to the
    95th-percentile man of adult anthropometric surveys; +-10 % per segment is the spread of segment mass
    fractions between de Leva's and Dempster's tables; +-5 % per segment length (beyond stature) and per CoM
    location (about 3 % sd) is the scatter of segment-length-to-stature ratios and of CoM locations about de
    Leva's means in cadaver and imaging samples; 10 % side asymmetry covers hemiparetic wearers'
    lean-mass differences; the wearer's effort is off by up to +-0.1 of what the controller assumes
    (``wearer.effort_fraction``); 0-2 samples of delay, up to 0.05 deg rms of angle noise and a 0-4 ms motor
    lag are the realism study's mid-range values.
    """

    size: int = 32  # members of each ensemble (training and test alike)
    train_seed: int = 1  # seeds the training ensemble (tuners see it)
    test_seed: int = 2  # seeds the held-out test ensemble (reports only)
    body_mass_kg: tuple[float, ...] = (50.0, 110.0)  # [lo, hi], uniform
    height_m: tuple[float, ...] = (1.50, 1.95)  # [lo, hi], uniform, independent of mass
    segment_mass_spread: float = 0.10  # s: each segment's mass x U(1 - s, 1 + s), total kept
    segment_length_spread: float = 0.05  # each segment's length x U(1 - s, 1 + s), on top of the stature
    com_offset_spread: float = 0.05  # each segment's CoM offset from its joint x U(1 - s, 1 + s)
    asymmetry: float = 0.10  # A: side mass scales (1 + a/2, 1 - a/2), a ~ U(-A, A)
    effort_error: float = 0.10  # actual effort = assumed + U(-e, e), clipped to [0, 1]
    delay_samples: tuple[float, ...] = (0.0, 2.0)  # [lo, hi] whole control samples added to the loop's
    noise_std_deg: tuple[float, ...] = (0.0, 0.05)  # [lo, hi] angle noise, deg rms, per member
    motor_lag_s: tuple[float, ...] = (0.0, 0.004)  # [lo, hi] first-order motor lag, s
    cvar_level: float = 0.8  # beta: CVaR = mean of the worst 1 - beta fraction
    fall_penalty: float = 1.0  # P: a fallen training member's J in tuning, units of J
    alpha_step: float = 0.05  # step of the ensemble alpha grid (training ensemble)

    QUICK = {"size": 8, "alpha_step": 0.25}

    def check(self) -> None:
        check_at_least_one("ensemble.size", self.size)
        check_seed("ensemble.train_seed", self.train_seed)
        check_seed("ensemble.test_seed", self.test_seed)
        if self.train_seed == self.test_seed:
            raise ConfigError(
                f"ensemble.train_seed and ensemble.test_seed must differ (the test members must be "
                f"held out), both are {self.train_seed}"
            )
        _check_range("ensemble.body_mass_kg", self.body_mass_kg, 0.0, math.inf, strict_lo=True)
        _check_range("ensemble.height_m", self.height_m, 0.0, math.inf, strict_lo=True)
        _check_range("ensemble.noise_std_deg", self.noise_std_deg, 0.0, math.inf)
        _check_range("ensemble.motor_lag_s", self.motor_lag_s, 0.0, 1.0)
        _check_range("ensemble.delay_samples", tuple(float(d) for d in self.delay_samples), 0.0, 1000.0)
        if not all(float(d).is_integer() for d in self.delay_samples):
            raise ConfigError(f"ensemble.delay_samples must be whole numbers, got {list(self.delay_samples)}")
        for key in ("segment_mass_spread", "segment_length_spread", "com_offset_spread", "asymmetry"):
            if not 0.0 <= getattr(self, key) < 1.0:
                raise ConfigError(f"ensemble.{key} must lie in [0, 1), got {getattr(self, key)}")
        if not 0.0 <= self.effort_error <= 1.0:
            raise ConfigError(f"ensemble.effort_error must lie in [0, 1], got {self.effort_error}")
        if not 0.0 <= self.cvar_level < 1.0:
            raise ConfigError(
                f"ensemble.cvar_level must lie in [0, 1) (the worst 1 - level fraction), got {self.cvar_level}"
            )
        check_positive("ensemble.fall_penalty", self.fall_penalty, strict=False)
        if not 1e-3 <= self.alpha_step <= 1 or not divides_unit(self.alpha_step):
            raise ConfigError(f"ensemble.alpha_step must divide [0, 1] evenly and be >= 1e-3, got {self.alpha_step}")


@dataclasses.dataclass(frozen=True)
class Hardware(Section):
    """``[hardware]``: the exoskeleton's limits that an exported controller's runtime enforces (the export's
    ``safety`` and ``start`` blocks; the torque limits are the plant's own).

    ``joint_range_margin_deg``: how far inside each MJCF joint range the runtime stops, deg;
    ``max_speed_deg_s``: the joints' speed limit, deg/s (a hardware figure: 360 deg/s = 60 rpm at the joint,
    the top of geared exoskeleton actuators' rated output speeds and about 3x the fastest joint of the
    package's rollouts, not the 50 rad/s fall detector); ``torque_rate_limit_Nm_per_s``: the largest change
    of command between samples, N m/s (5000: the knee's 200 N m in 40 ms; the package's rollouts reach about
    1500); ``safe_state``: what the motors get once the runtime trips, ``"hold"`` (the last good command) or
    ``"zero"`` (no torque); ``trip_after_samples``: consecutive faulty samples (each answered with the last good
    command) that trip the runtime into its safe state until reset; ``start_trigger``: what starts the law,
    ``"command"`` (an explicit start) or ``"trunk_lean"`` (the trunk's pitch from the joints, hip - knee +
    ankle, rising ``start_lean_deg`` deg above the reference's seated value).
    """

    joint_range_margin_deg: float = 5.0
    max_speed_deg_s: float = 360.0
    torque_rate_limit_Nm_per_s: float = 5000.0
    safe_state: str = "hold"
    trip_after_samples: int = 5
    start_trigger: str = "command"
    start_lean_deg: float = 5.0

    CHOICES = {"safe_state": ("hold", "zero"), "start_trigger": ("command", "trunk_lean")}

    def check(self) -> None:
        if not 0.0 <= self.joint_range_margin_deg < 45.0:
            raise ConfigError(
                f"hardware.joint_range_margin_deg must lie in [0, 45) deg, got {self.joint_range_margin_deg}"
            )
        check_positive("hardware.max_speed_deg_s", self.max_speed_deg_s)
        check_positive("hardware.torque_rate_limit_Nm_per_s", self.torque_rate_limit_Nm_per_s)
        check_at_least_one("hardware.trip_after_samples", self.trip_after_samples)
        check_positive("hardware.start_lean_deg", self.start_lean_deg)
