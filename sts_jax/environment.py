"""Checks of the process environment that would otherwise end a command in a traceback.

The command-line tools (``python -m sts_jax.tune``, ``python -m sts_jax.view``) call these before any work, so
a variable set to something this machine cannot honour is one line naming the variable and exit status 2:

* :func:`check_mujoco_gl` before MuJoCo is first imported (MuJoCo reads ``MUJOCO_GL`` at import, and an
  unknown value raises there even for a run that renders nothing);
* :func:`check_jax_platforms` once JAX is imported (``JAX_PLATFORMS=cuda`` on a machine without a GPU
  otherwise fails at the first array, deep inside the run, as a bare ``AssertionError`` or a long
  ``RuntimeError``).
"""

from __future__ import annotations

import os
import platform

_OFF = ("disable", "disabled", "off", "false", "0")
_COMMON = ("enable", "enabled", "on", "true", "1", "glfw", "")
_BY_SYSTEM = {"Linux": ("glx", "egl", "osmesa"), "Windows": ("wgl",), "Darwin": ("cgl",)}


class EnvironmentFault(Exception):
    """An environment variable this machine cannot honour (the message is one line naming it)."""


def mujoco_gl_values(system: str | None = None) -> tuple[str, ...]:
    """The values of ``MUJOCO_GL`` MuJoCo accepts on ``system`` (``platform.system()`` by default)."""
    system = platform.system() if system is None else system
    return _OFF + _COMMON + _BY_SYSTEM.get(system, ())


def check_mujoco_gl(environ: dict[str, str] | None = None) -> None:
    """Raise :class:`EnvironmentFault` if ``MUJOCO_GL`` holds a value MuJoCo refuses on this system."""
    env = os.environ if environ is None else environ
    value = env.get("MUJOCO_GL")
    if value is None or value.lower().strip() in mujoco_gl_values():
        return
    named = ", ".join(v for v in mujoco_gl_values() if v in ("egl", "osmesa", "glfw", "glx", "wgl", "cgl"))
    raise EnvironmentFault(
        f"MUJOCO_GL={value!r} is not a value MuJoCo knows on {platform.system()}: use one of {named} or unset it"
    )


def check_jax_platforms() -> None:
    """Raise :class:`EnvironmentFault` if JAX cannot start the platform ``JAX_PLATFORMS`` asks for (call after
    importing JAX, before any work)."""
    import jax

    asked = os.environ.get("JAX_PLATFORMS", "")
    try:
        jax.devices()
    except (RuntimeError, AssertionError) as err:
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise EnvironmentFault(
            f"JAX_PLATFORMS={asked!r}: JAX cannot start that platform on this machine ({first[:200]}); "
            "unset it to run on the CPU"
        ) from None
