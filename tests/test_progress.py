"""The progress hook carries each search's best objective so far, and the CLI's bars show it.

No rollouts here: the tuners run on stand-in objectives (a fake evaluator batch, a fake gradient), so each test
checks only what reaches the hook.
"""

import math
from types import SimpleNamespace
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
import pytest

from sts_jax import tune
from sts_jax.tuning import descent, robust_descent, search
from sts_jax.tuning import evaluator as tuning

INF = math.inf


class Recorder:
    """A :class:`~sts_jax.tuning.evaluator.ProgressFn` that keeps every call."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, int, int, float | None]] = []

    def __call__(self, stage: str, done: int, total: int, best_J: float | None = None) -> None:
        self.calls.append((stage, done, total, best_J))

    def best(self) -> list[float | None]:
        return [c[3] for c in self.calls]


def test_lowest_ignores_what_is_not_finite():
    assert tuning.lowest([0.3, INF, np.nan, 0.5]) == 0.3
    assert tuning.lowest([INF, np.nan]) == INF
    assert tuning.lowest([0.4], best=0.2) == 0.2 and tuning.lowest(np.zeros((0,)), best=0.7) == 0.7


class _Costs(NamedTuple):
    rmse_total: Any
    effort: Any
    diverged: Any
    invalid: Any


class _FakeEvaluator(tuning.Evaluator):
    """Each candidate x of a batch is a rollout with RMSE x rad, no effort, fallen where x < 0."""

    def _rollouts(self, part: Any, scene: Any) -> Any:
        x = np.asarray(part)
        return _Costs(x, np.zeros_like(x), x < 0, np.zeros_like(x, dtype=bool))


def test_a_grid_reports_its_lowest_J_so_far_per_chunk():
    scn = SimpleNamespace(loop_params=None, plant_params=None, trajectory=None, key=None)
    ev = _FakeEvaluator(scenario=scn, controller=None, chunk=2)  # type: ignore[arg-type]
    batch = jnp.asarray([0.5, -1.0, 0.3, 0.4, 0.1])
    rec = Recorder()
    costs = ev.costs(batch, rec, "grid", weights=(1.0, 0.0))
    np.testing.assert_array_equal(costs.J(1.0, 0.0), [0.5, INF, 0.3, 0.4, 0.1])
    assert rec.calls == [("grid", 0, 5, None), ("grid", 2, 5, 0.5), ("grid", 4, 5, 0.3), ("grid", 5, 5, 0.1)]
    rec = Recorder()
    _, best = tuning.grid_search(ev, jnp.asarray([-1.0, -2.0]), 1.0, 0.0, rec, "all fall")
    assert best == -1 and rec.best() == [None, INF]  # every candidate fell: inf, not a number
    rec = Recorder()
    ev.costs(batch, rec, "evaluation")  # no weights: an evaluation scores nothing
    assert rec.best() == [None, None, None, None]


def _fake_gradient_descent(monkeypatch, J_of_theta):
    def fake(theta, extra, w1, w2, *arrays, static, to_params, mode):
        return J_of_theta(theta), jnp.ones_like(theta)

    monkeypatch.setattr(descent, "_batch_value_and_grad", fake)
    return SimpleNamespace(
        scenario=SimpleNamespace(loop_params=None, plant_params=None, trajectory=None, key=None), static=None
    )


def test_gradient_descent_reports_the_lowest_J_of_every_start_so_far(monkeypatch):
    """J = theta^2 where theta < 1.2, a fall beyond; two starts descend with a gradient of 1 (rprop)."""
    ev = _fake_gradient_descent(monkeypatch, lambda th: jnp.where(th < 1.2, th**2, jnp.inf))
    rec = Recorder()
    paths = descent.gradient_descent(ev, lambda th: th, jnp.asarray([1.0, 2.0]), 1.0, 0.0, 0.3, 4, progress=rec)
    J = np.stack([p.J for p in paths])  # (starts, steps + 1)
    expected = np.minimum.accumulate(np.where(np.isfinite(J), J, INF).min(axis=0))
    assert [c[:3] for c in rec.calls] == [("gradient descent", k, 4) for k in range(5)]
    np.testing.assert_allclose(rec.best(), expected, rtol=0, atol=0)
    assert rec.best()[-1] == min(p.J[p.best_index] for p in paths)


def test_the_full_gain_searches_report_their_best_J(monkeypatch):
    """CMA-ES per generation (its trace's best J), the timed gradient descent per evaluation."""
    rec = Recorder()

    def fitness(pop):
        return np.sum(np.asarray(pop["x"]) ** 2, axis=1)

    res = search.cmaes_minimize(fitness, {"x": jnp.full(2, 1.0)}, 16, 4, 0.3, seed=0, progress=rec)
    assert [c[:3] for c in rec.calls] == [("CMA-ES", g, 4) for g in range(5)]
    assert rec.best() == [None, *res.best_J.tolist()] and rec.best()[-1] == res.J

    ev = _fake_gradient_descent(monkeypatch, lambda th: (th - 0.5) ** 2)
    rec = Recorder()

    def descend(n, record):
        return descent.gradient_descent(ev, lambda th: th, jnp.asarray([0.0]), 1.0, 0.0, 0.2, n, progress=record)

    res = search._timed_descent("gradient", "full-gain gradient", descend, 3, lambda th: {"x": th}, rec)
    assert [c[:3] for c in rec.calls] == [("full-gain gradient", k, 4) for k in range(1, 5)]
    assert rec.best() == res.best_J.tolist()


def test_the_robust_descent_reports_the_best_kept_objective(monkeypatch):
    """The risk at kept iterates only: a step into a fall (inf) is rolled back and never reported as best."""
    values = iter([0.9, 0.5, np.inf, 0.4])

    def fake(theta, extra, batch, w1, w2, weights, level, penalty, *arrays, static, to_params, mode):
        return (jnp.asarray(next(values)), (None, None, jnp.zeros(3, bool))), jnp.ones_like(theta)

    monkeypatch.setattr(robust_descent, "_risk_value_and_grad", fake)
    ev = SimpleNamespace(
        scenario=SimpleNamespace(loop_params=None, plant_params=None, trajectory=None, key=None), static=None
    )
    rec = Recorder()
    path = robust_descent.tune(
        ev,
        lambda th, extra: th,
        jnp.asarray(0.0),
        None,
        tuning.Case(ctrl=None),
        robust_descent.Objective("mean"),
        1.0,
        0.0,
        0.1,
        3,
        progress=rec,
    )
    assert rec.best() == [None, 0.9, 0.5, 0.5, 0.4]
    assert path.objective[path.best_index] == 0.4


@pytest.mark.parametrize("best_J, text", [(0.23981, "best J 0.2398"), (INF, "best J inf (every candidate so far")])
def test_the_cli_bars_show_the_best_J(capsys, best_J, text):
    progress = tune._tqdm_progress()
    progress("alpha grid", 0, 3)
    progress("alpha grid", 2, 3, best_J=best_J)
    progress("alpha grid", 3, 3, best_J=best_J)  # the last update closes the bar, postfix included
    progress("evaluation", 0, 1)
    progress("evaluation", 1, 1)
    err = capsys.readouterr().err
    grid, evaluation = err[: err.index("evaluation")], err[err.index("evaluation") :]
    assert text in grid and "best J" not in evaluation
