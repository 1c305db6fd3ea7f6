"""The one registry of control laws: a dict name -> :class:`Entry`, brax-style.

Every law the package knows is registered here, by name, with its factory (returning the
:class:`~sts_jax.controllers.base.Controller`), its parameter type and a one-line description::

    >>> from sts_jax.controllers import registry
    >>> registry.names()
    ('PID', 'LQR', 'Hybrid', 'TVLQR', 'TVLQR-Hybrid', 'LQI', 'Phase-Hybrid', 'Contact-LQG')
    >>> ctrl = registry.get("Hybrid")                  # the Controller (cached: one instance per law)
    >>> registry.entry("TVLQR").params                 # its parameter type, TVLQRParams

:data:`CONTROLLER_NAMES` are the entries flagged ``paper``: the paper's three laws, in the order reports and
figures list them. The CLI, the reports and the figures look names up here.

The built-in entries name their factory and parameter type as ``"module:attribute"``, imported on first use,
so importing the registry (as the reports do) imports neither JAX nor a law's dependencies (diffrax,
MuJoCo). :func:`register` adds a law written elsewhere.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sts_jax.controllers.base import Controller

Factory = Callable[[], "Controller[Any, Any]"]
"""A law's factory: no arguments, returns its :class:`~sts_jax.controllers.base.Controller`."""


def _resolve(ref: Any) -> Any:
    """``ref`` itself, or the object a ``"module:attribute"`` string names."""
    if not isinstance(ref, str):
        return ref
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


@dataclasses.dataclass(frozen=True)
class Entry:
    """A registered control law.

    Attributes:
        name: The law's name, as the CLI, reports and figures show it.
        description: One line: what the law computes (torques in N m).
        factory_ref: The factory, or ``"module:attribute"`` naming it (imported on first use).
        params_ref: The parameter type (a pytree class), or ``"module:attribute"`` naming it.
        paper: One of the paper's three laws (:data:`CONTROLLER_NAMES`).
        observes: What its ``torque`` reads: ``"joints"``, the joint-level
            :class:`~sts_jax.controllers.base.Observation` (the welded plant's loop,
            :mod:`sts_jax.loop.rollout`); ``"sensors"``, a
            :class:`~sts_jax.controllers.lqg_law.Reading` of an exoskeleton's encoders, IMU and kinematic base
            (the contact plant's loop, :mod:`sts_jax.loop.estimated`).
    """

    name: str
    description: str
    factory_ref: Factory | str = dataclasses.field(repr=False)
    params_ref: type | str = dataclasses.field(repr=False)
    paper: bool = False
    observes: str = "joints"

    @functools.cached_property
    def factory(self) -> Factory:
        """The factory: ``factory()`` is the law's :class:`~sts_jax.controllers.base.Controller`."""
        return _resolve(self.factory_ref)

    @functools.cached_property
    def params(self) -> type:
        """The law's parameter type (what ``init`` and ``torque`` take as ``params``)."""
        return _resolve(self.params_ref)

    def controller(self) -> Controller[Any, Any]:
        """The law's :class:`~sts_jax.controllers.base.Controller` (``factory()``)."""
        return self.factory()


_REGISTRY: dict[str, Entry] = {}

CONTROLLERS: Mapping[str, Entry] = MappingProxyType(_REGISTRY)
"""The registry, read-only: name -> :class:`Entry`, in registration order."""


def _add(entry: Entry) -> Entry:
    if entry.name in _REGISTRY:
        raise ValueError(f"controller {entry.name!r} is already registered")
    _REGISTRY[entry.name] = entry
    return entry


def register(name: str, factory: Factory | str, description: str, params: type | str) -> Entry:
    """Register a law as ``name``: ``factory()`` returns its Controller, ``params`` is its parameter type
    (either may be a ``"module:attribute"`` string, imported on first use); ``description`` is one line.
    ``ValueError`` if the name is taken. A registered law is not one of the paper's (:data:`CONTROLLER_NAMES`
    stays the paper's three)."""
    if not name or not description or "\n" in description:
        raise ValueError("a controller needs a name and a one-line description")
    return _add(Entry(name, description, factory, params))


def names() -> tuple[str, ...]:
    """Every registered law's name, in registration order."""
    return tuple(_REGISTRY)


def entry(name: str) -> Entry:
    """The :class:`Entry` registered as ``name``; ``ValueError`` naming the known laws otherwise."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; controllers are {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def get(name: str) -> Controller[Any, Any]:
    """The Controller registered as ``name`` (e.g. ``"PID"``, ``"TVLQR"``); ``ValueError`` if unknown. The
    built-in factories are cached, so compiled functions that take a controller as a static argument are
    shared."""
    return entry(name).controller()


for _entry in (
    Entry(
        "PID",
        "per-joint PID, Kp e + Ki int e dt + Kd e' (paper Eq. 2), saturated, conditional-integration anti-windup",
        "sts_jax.controllers.pid_lqr:pid",
        "sts_jax.controllers.pid_lqr:PIDParams",
        paper=True,
    ),
    Entry(
        "LQR",
        "LQR about the standing pose, u_op - K (x - x_ref), saturated",
        "sts_jax.controllers.pid_lqr:lqr",
        "sts_jax.controllers.pid_lqr:LQRParams",
        paper=True,
    ),
    Entry(
        "Hybrid",
        "alpha tau_LQR + (1 - alpha) tau_PID (paper Eq. 4), one alpha in [0, 1], saturated",
        "sts_jax.controllers.pid_lqr:hybrid",
        "sts_jax.controllers.pid_lqr:HybridParams",
        paper=True,
    ),
    Entry(
        "TVLQR",
        "time-varying LQR along the reference, u_ff(t) - K(t) (x - x_ref), inverse-dynamics feed-forward, saturated",
        "sts_jax.controllers.tvlqr:tvlqr",
        "sts_jax.controllers.tvlqr:TVLQRParams",
    ),
    Entry(
        "TVLQR-Hybrid",
        "alpha tau_TVLQR + (1 - alpha) tau_PID, saturated, PID anti-windup",
        "sts_jax.controllers.tvlqr:tvlqr_hybrid",
        "sts_jax.controllers.tvlqr:TVLQRHybridParams",
    ),
    Entry(
        "LQI",
        "u_ff(t) - K(t) (x - x_ref) - Kz(t) int (q - q_ref) dt: LQR / TVLQR with integral action, saturated",
        "sts_jax.controllers.integral:lqi",
        "sts_jax.controllers.integral:LQIParams",
    ),
    Entry(
        "Phase-Hybrid",
        "Hybrid with one alpha per sit-to-stand phase, smoothly switched (alpha(t))",
        "sts_jax.controllers.phase_hybrid:phase_hybrid",
        "sts_jax.controllers.phase_hybrid:PhaseHybridParams",
    ),
    Entry(
        "Contact-LQG",
        "time-varying LQG about a contact-plant nominal: Kalman estimate from encoders and IMU, "
        "command(t) - K(t) z, delay and motor lag in the model",
        "sts_jax.controllers.lqg_law:contact_lqg",
        "sts_jax.controllers.lqg_law:LQGParams",
        observes="sensors",
    ),
):
    _add(_entry)
del _entry

CONTROLLER_NAMES: tuple[str, ...] = tuple(name for name, e in _REGISTRY.items() if e.paper)
"""The paper's three laws, ``("PID", "LQR", "Hybrid")``: the registry's entries flagged ``paper``, in the order
reports and figures list them."""
