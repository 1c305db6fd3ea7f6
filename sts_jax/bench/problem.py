"""The benchmark problem: what to measure (:class:`BenchConfig`) and what is simulated (:func:`setup`).

One problem everywhere: the ``human_exo`` plant of the default scenario (:func:`sts_jax.scenario.build`), the
Hybrid law at alpha = 0.65 with the paper's presets (PID part ``presets.paper_pid("hybrid_pid")``, LQR from
:func:`~sts_jax.controllers.linearize.design_lqr` of the linearisation at the scenario's operating pose with
``presets.paper_lqr_weights()``), the default reference cut to ``steps`` steps at 1 kHz. The functions here
build the rollouts and costs that :mod:`sts_jax.bench.measure` times; they measure nothing themselves.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

DTYPES: tuple[str, ...] = ("float64", "float32")
"""The precisions a run may use (``jax_enable_x64`` on / off)."""

N_GAINS = 37
"""Parameters of the all-gains gradient: kp, ki, kd, Q11, Q22, R (6 each) and alpha."""

GRAD_MODES: tuple[str, ...] = (
    "J_alpha",
    "alpha_reverse",
    "alpha_reverse_checkpoint",
    "alpha_forward_mode",
    "J_gains",
    "gains_reverse",
    "gains_forward",
    "gains_jvp",
)
"""What the gradient section can time (:func:`sts_jax.bench.measure.bench_gradients`): J(alpha) and its
derivative three ways, J(37 gains) (the LQR designed inside), its gradient in reverse mode and in forward mode
(``jax.jacfwd``: 37 tangents carried along one rollout) and a forward-mode directional derivative."""

SECTIONS: tuple[str, ...] = ("gradients", "throughput", "native", "ensemble", "drift")
"""The benchmark's sections in their default order (gradients first: the device's peak-memory counter only
rises, so the smaller measurements go first where it matters)."""


def usable_cpus() -> int:
    """The number of CPU cores this process may run on (its affinity mask; ``os.cpu_count()`` where unknown)."""
    with contextlib.suppress(AttributeError, OSError):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


@dataclasses.dataclass(frozen=True)
class BenchConfig:
    """What to measure.

    Attributes:
        batches: Batch sizes of the throughput section (rollouts per vmapped call).
        backends: Simulator backends, in order; one that cannot be made is skipped (and says why).
        max_backends: Use at most this many of the available ``backends`` (``None``: all).
        dtype: ``"float64"`` or ``"float32"``; the process's ``jax_enable_x64`` must match.
        steps: Physics (= control) steps per rollout, at most the reference's length.
        repeats: Timed calls per measurement (median reported), after one warm-up call.
        grad_batch: A second batch size for the gradient section (0: B = 1 only).
        native_threads: Threads of ``mujoco.rollout`` (default: the cores this process may use).
        drift: Run the float32-vs-float64 comparison (a subprocess for the other precision).
        gradients: Run the gradient section (its compiles are the slowest part of a run).
        alpha: The blend weight of the B = 1 rollouts and the gradients.
        alpha_range: Lanes of a batch take alpha = linspace(*alpha_range, B) (B = 1: ``alpha``).
        tiny: Marks the CI configuration in the output.
        full_max_batch: The full-record path (every step's q, q', tau returned: what the native baselines
            replay and check) runs at batches up to this; larger ones run the reduced path only (per-lane
            scalars, :func:`batch_costs_fn`), since their records would not fit (B x steps x 25 numbers: t,
            q, q', tau, q_ref).
        reduce: Also time the reduced path at every batch the full path runs.
        steps_at: ``((B, steps), ...)``: a shorter (or longer) rollout at these batch sizes (both paths).
        native: Run the native baselines (at the full path's batches; they need its records).
        grad_modes: What the gradient section times (of :data:`GRAD_MODES`; the J each ratio divides by is
            added where missing).
        ensemble_sizes: Members of each ensemble the ensemble section times (the three paper controllers,
            one vmapped batch each; :mod:`sts_jax.bench.ensemble_cost`); empty: no ensemble section.
        ensemble_backends: Backends of the ensemble section (``None``: the first available one).
        sections: Which sections run, in this order (of :data:`SECTIONS`; the flags above switch them too).
        deadline_s: No measurement starts later than this many s after the run began; those left are marked
            ``"not measured: deadline"`` (``None``: no deadline).
        keep_going: A measurement that raises is recorded as ``"failed: ..."`` and the run goes on.
    """

    batches: tuple[int, ...] = (1, 16, 64, 256)
    backends: tuple[str, ...] = ("mjx", "planar")
    max_backends: int | None = None
    dtype: str = "float64"
    steps: int = 4000
    repeats: int = 3
    grad_batch: int = 16
    native_threads: int = dataclasses.field(default_factory=usable_cpus)
    drift: bool = True
    gradients: bool = True
    alpha: float = 0.65
    alpha_range: tuple[float, float] = (0.55, 0.75)
    tiny: bool = False
    full_max_batch: int = 4096
    reduce: bool = False
    steps_at: tuple[tuple[int, int], ...] = ()
    native: bool = True
    grad_modes: tuple[str, ...] = GRAD_MODES
    ensemble_sizes: tuple[int, ...] = (64,)
    ensemble_backends: tuple[str, ...] | None = None
    sections: tuple[str, ...] = SECTIONS
    deadline_s: float | None = None
    keep_going: bool = False

    def __post_init__(self) -> None:
        if self.dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {', '.join(DTYPES)}, got {self.dtype!r}")
        if not self.batches or any(b < 1 for b in self.batches):
            raise ValueError(f"batch sizes must be >= 1, got {self.batches}")
        if not self.backends:
            raise ValueError("no backend given")
        if self.steps < 2:
            raise ValueError(f"steps must be >= 2, got {self.steps}")
        if self.repeats < 1:
            raise ValueError(f"repeats must be >= 1, got {self.repeats}")
        if self.grad_batch < 0 or self.native_threads < 1:
            raise ValueError("grad_batch must be >= 0 and native_threads >= 1")
        if self.full_max_batch < 0:
            raise ValueError(f"full_max_batch must be >= 0, got {self.full_max_batch}")
        if any(b < 1 or n < 2 for b, n in self.steps_at):
            raise ValueError(f"steps_at needs batch sizes >= 1 and steps >= 2, got {self.steps_at}")
        bad = sorted(set(self.grad_modes) - set(GRAD_MODES))
        if bad:
            raise ValueError(f"unknown gradient mode(s) {bad}; modes are {', '.join(GRAD_MODES)}")
        if any(n < 1 for n in self.ensemble_sizes):
            raise ValueError(f"ensemble sizes must be >= 1, got {self.ensemble_sizes}")
        bad = sorted(set(self.sections) - set(SECTIONS))
        if bad or len(set(self.sections)) != len(self.sections):
            raise ValueError(f"sections must be distinct names of {', '.join(SECTIONS)}, got {self.sections}")
        s = self.sections
        if "native" in s and "throughput" in s and s.index("native") < s.index("throughput"):
            raise ValueError("the native section replays the throughput section's records: put it after throughput")
        if self.deadline_s is not None and not (0 < self.deadline_s < math.inf):
            raise ValueError(f"deadline_s must be a finite number > 0, got {self.deadline_s}")
        if not 0.0 <= self.alpha <= 1.0:  # NaN fails too
            raise ValueError(f"alpha must be in [0, 1], got {self.alpha}")

    def steps_for(self, B: int) -> int:
        """Steps per rollout at batch size ``B`` (``steps_at``'s, else ``steps``)."""
        return dict(self.steps_at).get(B, self.steps)

    def full_batches(self) -> tuple[int, ...]:
        """The batch sizes of the full-record path (at most ``full_max_batch``)."""
        return tuple(b for b in self.batches if b <= self.full_max_batch)

    def reduced_batches(self) -> tuple[int, ...]:
        """The batch sizes of the reduced path (those above ``full_max_batch``; every one with ``reduce``)."""
        return tuple(b for b in self.batches if self.reduce or b > self.full_max_batch)

    def runs(self, section: str) -> bool:
        """Whether ``section`` runs: listed in ``sections`` and not switched off by its flag."""
        switch = {
            "gradients": self.gradients and bool(self.grad_modes),
            "native": self.native,
            "ensemble": bool(self.ensemble_sizes),
            "drift": self.drift,
        }
        return section in self.sections and switch.get(section, True)


def tiny_config(**overrides: Any) -> BenchConfig:
    """The CI configuration: 200 steps, B in {1, 4} by both paths (full records and reduced), one repeat,
    gradients at B = 1 only (every mode but ``gains_jvp``, whose check the full forward-mode gradient
    ``gains_forward`` subsumes), a 4-member ensemble, one backend (the closed-form ``planar`` one, whose compiles
    are seconds; ``mjx`` where planar is unavailable).

    Args:
        **overrides: Fields of :class:`BenchConfig` to set instead.

    Returns:
        The configuration.
    """
    base = BenchConfig(
        batches=(1, 4),
        backends=("planar", "mjx"),
        max_backends=1,
        steps=200,
        repeats=1,
        grad_batch=0,
        tiny=True,
        reduce=True,
        ensemble_sizes=(4,),
        grad_modes=tuple(m for m in GRAD_MODES if m != "gains_jvp"),
    )
    return dataclasses.replace(base, **overrides)


class GainTheta(NamedTuple):
    """Every gain of the Hybrid as one differentiable pytree (37 scalars).

    Attributes:
        kp, ki, kd: PID gains per joint (6 each; N m/rad, N m/(rad s), N m s/rad).
        q11, q22, r: LQR cost weights per joint (6 each) on angle, angular velocity and torque.
        alpha: The blend weight (dimensionless; 1 is pure LQR).
    """

    kp: Any
    ki: Any
    kd: Any
    q11: Any
    q22: Any
    r: Any
    alpha: Any


@dataclasses.dataclass(frozen=True, eq=False)
class Problem:
    """The benchmark problem, built once.

    Attributes:
        scenario: The default scenario (human_exo, the configured precision).
        trajectory: Its reference cut to ``steps`` physics steps.
        sims: The simulator of each backend that could be made, in order.
        skipped: Backend -> why it was skipped.
        lin: Linearisation the LQR was designed on (on the first available backend).
        base: Hybrid parameters at ``alpha``: the paper's Hybrid PID part and LQR.
        theta: The same as a :class:`GainTheta`.
        w1, w2: Weights of J (1/rad and 1/(N^2 m^2 s), :func:`sts_jax.loop.rollout.composite_cost`).
    """

    scenario: Any
    trajectory: Any
    sims: dict[str, Any]
    skipped: dict[str, str]
    lin: Any
    base: Any
    theta: GainTheta
    w1: float
    w2: float

    @property
    def design_backend(self) -> str:
        """The backend the LQR was designed on (the first available one)."""
        return next(iter(self.sims))

    @property
    def dt(self) -> float:
        """The physics (= control) step in s."""
        return float(self.scenario.sim.dt)


def _check_precision(dtype: str) -> None:
    if bool(jax.config.read("jax_enable_x64")) != (dtype == "float64"):
        raise ValueError(
            f"dtype {dtype} needs jax_enable_x64 = {dtype == 'float64'}: call "
            f"jax.config.update('jax_enable_x64', {dtype == 'float64'}) before creating any array"
        )


def _cut(trajectory: Any, steps: int) -> Any:
    """The first ``steps`` samples of a ``Trajectory`` (its scoring window's end kept)."""
    from sts_jax.loop.rollout import Trajectory

    tr = trajectory
    return Trajectory(tr.t[:steps], tr.q[:steps], tr.qd[:steps], tr.t_motion_end)


def with_steps(problem: Problem, steps: int) -> Problem:
    """The same problem over the reference's first ``steps`` physics steps (the same gains and simulators)."""
    if steps == int(problem.trajectory.q.shape[0]):
        return problem
    return dataclasses.replace(problem, trajectory=_cut(problem.scenario.trajectory, steps))


def setup(cfg: BenchConfig) -> Problem:
    """Build the problem: scenario, simulators, linearisation and LQR design, the Hybrid's parameters.

    Args:
        cfg: What to measure; its ``dtype`` must match this process's ``jax_enable_x64``.

    Returns:
        The problem.

    Raises:
        ValueError: The precision does not match, ``steps`` exceeds the reference or no backend can be made.
    """
    from sts_jax import scenario
    from sts_jax.config import loader as config_mod
    from sts_jax.controllers import linearize, presets
    from sts_jax.controllers.pid_lqr import HybridParams
    from sts_jax.plant import simulator

    _check_precision(cfg.dtype)
    conf = config_mod.Config()
    conf = dataclasses.replace(conf, scenario=dataclasses.replace(conf.scenario, precision=cfg.dtype))
    scn = scenario.build(conf)
    n = int(scn.trajectory.q.shape[0])
    longest = max([cfg.steps, *(k for _, k in cfg.steps_at)])
    if longest > n:
        raise ValueError(f"steps = {longest} exceeds the reference's {n} steps")
    traj = _cut(scn.trajectory, cfg.steps)
    timestep = None if abs(scn.sim.dt - scn.plant.dt) <= 1e-12 else scn.sim.dt
    sims: dict[str, Any] = {}
    skipped: dict[str, str] = {}
    for name in cfg.backends:
        if cfg.max_backends is not None and len(sims) >= cfg.max_backends:
            skipped[name] = f"max_backends = {cfg.max_backends}"
            continue
        try:
            sims[name] = simulator.make(scn.plant, name, timestep)
        except Exception as e:  # noqa: BLE001  (a backend another change broke or lacks: say so, go on)
            skipped[name] = f"{type(e).__name__}: {e}"
    if not sims:
        raise ValueError(f"no backend available: {skipped}")
    lin = linearize.linearize(next(iter(sims.values())), scn.plant_params, scn.q_op)
    q11, q22, r = presets.paper_lqr_weights()
    lqr = linearize.design_lqr(lin, q11, q22, r)
    pid = presets.paper_pid("hybrid_pid")
    alpha = jnp.asarray(cfg.alpha, dtype=lqr.K.dtype)
    base = HybridParams(alpha, pid, lqr)
    theta = GainTheta(pid.kp, pid.ki, pid.kd, q11, q22, r, alpha)
    return Problem(scn, traj, sims, skipped, lin, base, theta, float(scn.weights.w1), float(scn.weights.w2))


def rollout(problem: Problem, backend: str, params: Any, checkpoint: bool = False) -> Any:
    """One closed-loop rollout of the Hybrid over the problem's reference.

    Args:
        problem: The problem.
        backend: One of ``problem.sims``.
        params: ``HybridParams``.
        checkpoint: Rematerialise each step in reverse mode (less memory, more compute).

    Returns:
        The ``Rollout`` (q in rad, tau in N m, ... per step).
    """
    from sts_jax.controllers.pid_lqr import hybrid
    from sts_jax.loop.rollout import rollout_closed_loop

    sc = problem.scenario
    return rollout_closed_loop(
        problem.sims[backend],
        hybrid(),
        params,
        sc.plant_params,
        problem.trajectory,
        loop=sc.loop,
        loop_params=sc.loop_params,
        key=sc.key,
        checkpoint=checkpoint,
    )


def batch_rollout_fn(problem: Problem, backend: str) -> Callable[[Any], Any]:
    """``alphas (B,) -> Rollout`` (batched): the vmapped closed loop of the Hybrid at each alpha."""
    return jax.vmap(lambda a: rollout(problem, backend, problem.base._replace(alpha=a)))


def batch_costs_fn(problem: Problem, backend: str) -> Callable[[Any], tuple[Any, Any, Any, Any]]:
    """``alphas (B,) -> (rmse_total rad, effort N^2 m^2 s, diverged, invalid)``, each (B,): the rollouts of
    :func:`batch_rollout_fn` reduced inside the compiled function to what
    :class:`~sts_jax.tuning.evaluator.Costs` holds (:func:`~sts_jax.tuning.evaluator.rollout_costs`). The
    per-step records are then dead code: the compiled function never stores them, so its memory does not
    grow with the rollout's length."""
    from sts_jax.tuning.evaluator import rollout_costs

    return jax.vmap(lambda a: rollout_costs(rollout(problem, backend, problem.base._replace(alpha=a))))


def alpha_cost_fn(problem: Problem, backend: str, checkpoint: bool = False) -> Callable[[Any], Any]:
    """``alpha -> J`` (scalar, dimensionless) of the Hybrid, the other gains fixed at the problem's."""
    from sts_jax.loop.rollout import composite_cost

    def J(alpha):
        return composite_cost(
            rollout(problem, backend, problem.base._replace(alpha=alpha), checkpoint), problem.w1, problem.w2
        )

    return J


def gains_cost_fn(problem: Problem, backend: str, checkpoint: bool = False) -> Callable[[GainTheta], Any]:
    """``GainTheta -> J``: the LQR designed inside (differentiable Riccati solve) from Q11, Q22, R."""
    from sts_jax.controllers import linearize
    from sts_jax.controllers.pid_lqr import HybridParams, PIDParams
    from sts_jax.loop.rollout import composite_cost

    def J(th: GainTheta):
        lqr = linearize.design_lqr(problem.lin, th.q11, th.q22, th.r)
        params = HybridParams(th.alpha, PIDParams(th.kp, th.ki, th.kd), lqr)
        return composite_cost(rollout(problem, backend, params, checkpoint), problem.w1, problem.w2)

    return J


def batch_alphas(cfg: BenchConfig, B: int, dtype: Any) -> jax.Array:
    """The alphas of a batch of ``B`` lanes: ``cfg.alpha`` at B = 1, else linspace over ``cfg.alpha_range``."""
    if B == 1:
        return jnp.full((1,), cfg.alpha, dtype=dtype)
    return jnp.linspace(cfg.alpha_range[0], cfg.alpha_range[1], B, dtype=dtype)
