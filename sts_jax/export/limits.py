"""The exoskeleton's limits as an export's ``safety`` and ``start`` blocks, from the config's ``[hardware]``.

:func:`safety_block` turns the hardware spec (:class:`sts_jax.config.sections.Hardware`) and the plant's joint
ranges into what :mod:`sts_jax.export.runtime` enforces: the joint range (the MJCF's less a margin), the
hardware's joint speed and torque-rate limits, the safe state and how many faulty samples in a row trip it;
the package's own fall criterion (the MJCF range and the 50 rad/s bound) is kept beside them, under
``fall_criterion``. :func:`start_block` states what starts the law and at which of its samples.
:func:`harden` gives an export written before these blocks existed (its ``safety`` block then held only the
fall criterion) the hardware's blocks, so the files of earlier studies run under the same limits.

NumPy and the config section only.
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sts_jax.config.sections import Hardware
from sts_jax.export.runtime import trunk_lean

QD_FALL_RAD_S = 50.0
"""Joint speed beyond which the package counts a fall (``rollout_closed_loop``'s default ``qd_bound``), rad/s."""


def safety_block(hardware: Hardware, mjcf_range_rad: Any, fall_speed_rad_s: float = QD_FALL_RAD_S) -> dict[str, Any]:
    """The export's ``safety`` block.

    Args:
        hardware: The exoskeleton's spec.
        mjcf_range_rad: Each joint's range in the model, (6, 2) rad, the export's order and sign.
        fall_speed_rad_s: The package's fall detector's speed bound, rad/s.

    Returns:
        ``joint_range_rad`` (6, 2), ``joint_range_margin_rad``, ``max_speed_rad_s``, ``max_torque_rate_Nm_per_s``,
        ``safe_state``, ``trip_after_samples``, ``fall_criterion`` and a ``note``.

    Raises:
        ValueError: the margin leaves a joint no range.
    """
    rng = np.asarray(mjcf_range_rad, dtype=np.float64)
    margin = float(np.deg2rad(hardware.joint_range_margin_deg))
    inner = np.stack([rng[:, 0] + margin, rng[:, 1] - margin], axis=1)
    if (inner[:, 0] >= inner[:, 1]).any():
        raise ValueError(
            f"hardware.joint_range_margin_deg = {hardware.joint_range_margin_deg:g} leaves a joint no range "
            f"(the narrowest is {np.rad2deg(np.min(rng[:, 1] - rng[:, 0])):.4g} deg)"
        )
    return {
        "joint_range_rad": inner,
        "joint_range_margin_rad": margin,
        "max_speed_rad_s": float(np.deg2rad(hardware.max_speed_deg_s)),
        "max_torque_rate_Nm_per_s": float(hardware.torque_rate_limit_Nm_per_s),
        "safe_state": hardware.safe_state,
        "trip_after_samples": int(hardware.trip_after_samples),
        "fall_criterion": {"joint_range_rad": rng, "max_speed_rad_s": float(fall_speed_rad_s)},
        "note": "the runtime checks every sample: a reading outside joint_range_rad (the model's range less the "
        "margin) or past max_speed_rad_s, a command that is not finite or that moves more than "
        "max_torque_rate_Nm_per_s x dt from the last good one (not checked on the first sample after the start) "
        "is a fault: that sample sends the last good command; trip_after_samples faults in a row trip it into "
        "safe_state (hold: the last good command; zero: no torque) until reset. fall_criterion is where the "
        "package counts a fall",
    }


def start_block(hardware: Hardware, q_ref: Any) -> dict[str, Any]:
    """The export's ``start`` block: the trigger, the law's sample at the start (``event_sample``) and, for
    the trunk-lean trigger, its threshold (rad: the reference's seated lean plus ``start_lean_deg``, the
    sample where the reference itself first reaches it the event sample).

    Raises:
        ValueError: the reference never leans that far (a trunk-lean trigger could never fire).
    """
    q_ref = np.asarray(q_ref, dtype=np.float64)
    out: dict[str, Any] = {
        "trigger": hardware.start_trigger,
        "event_sample": 0,
        "before_start": "zero torque (the exoskeleton transparent while the wearer sits)",
        "phase": "k = event_sample + round((t - t_start) / dt), t on the loop's monotonic clock",
        "past_the_end": "the last row of every array indexed by k (the standing pose held)",
    }
    if hardware.start_trigger == "trunk_lean":
        lean = np.array([trunk_lean(q) for q in q_ref])
        threshold = float(lean[0] + np.deg2rad(hardware.start_lean_deg))
        hits = np.flatnonzero(lean >= threshold)
        if not hits.size:
            raise ValueError(
                f"hardware.start_lean_deg = {hardware.start_lean_deg:g}: the reference's trunk never leans that "
                f"far past its seated {np.rad2deg(lean[0]):.3g} deg (it peaks {np.rad2deg(lean.max()):.3g} deg)"
            )
        out.update(
            event_sample=int(hits[0]),
            lean_threshold_rad=threshold,
            lean="trunk pitch from the joints, hip - knee + ankle (mean of the sides), rad, forward positive",
        )
    return out


def harden(doc: Mapping[str, Any], q_ref: Any, hardware: Hardware | None = None) -> dict[str, Any]:
    """A copy of the export ``doc`` (with ``q_ref``, its reference angles (N, 6) rad) whose ``safety`` and
    ``start`` blocks come from ``hardware`` (default: the section's defaults). The model's range is the old
    block's ``fall_criterion`` or, in an export written before it, the block's own ``joint_range_rad`` (then
    the fall criterion).

    Raises:
        ValueError: the old block has no joint range to take the model's from.
    """
    hw = Hardware() if hardware is None else hardware
    out = copy.deepcopy(dict(doc))
    old = dict(out.get("safety", {}))
    fall = old.get("fall_criterion", old)
    if "joint_range_rad" not in fall:
        raise ValueError("safety.joint_range_rad: the export has no joint range to take the model's range from")
    out["safety"] = safety_block(hw, fall["joint_range_rad"], float(fall.get("max_speed_rad_s", QD_FALL_RAD_S)))
    out["start"] = start_block(hw, q_ref)
    return out


def harden_file(controller: str | os.PathLike, out: str | os.PathLike, hardware: Hardware | None = None) -> Path:
    """The export at ``controller`` (its JSON, the ``.npz`` beside it) copied into the folder ``out``, with
    ``hardware``'s ``safety`` and ``start`` blocks (:func:`harden`) where it has no hardware limits yet (an
    export written before them); one that has them is copied as it is. Returns the copy's JSON (written
    atomically, checked by :func:`sts_jax.export.runtime.load`).

    Raises:
        ValueError: the export does not load (one line naming the file and the field).
    """
    from sts_jax.export.runtime import load
    from sts_jax.fileio import write_bytes, write_text

    controller, out = Path(controller), Path(out)
    ctrl = load(controller)
    doc = json.loads(controller.read_text(encoding="utf-8"))
    if "max_torque_rate_Nm_per_s" not in ctrl.safety or hardware is not None:
        doc = harden(doc, ctrl.q_ref, hardware)
    npz = controller.with_name(doc["arrays"]["file"])
    out.mkdir(parents=True, exist_ok=True)
    if npz.resolve() != (out / npz.name).resolve():
        write_bytes(out / npz.name, npz.read_bytes())
    path = out / controller.name
    write_text(path, json.dumps(doc, indent=1, default=lambda a: np.asarray(a).tolist()) + "\n")
    load(path)
    return path


def load_hardware(path: str | os.PathLike) -> Hardware:
    """The ``[hardware]`` table of the TOML file at ``path`` as a checked :class:`Hardware` (the defaults for
    keys it leaves out, all of them where it has no such table).

    Raises:
        ConfigError: an unknown key, a value of the wrong type or out of range (the message names
            ``hardware.<key>``).
    """
    import dataclasses
    import tomllib

    from sts_jax.config.base import check_choices
    from sts_jax.config.errors import ConfigError

    try:
        table = tomllib.loads(Path(path).read_text(encoding="utf-8")).get("hardware", {})
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"{Path(path).name}: cannot read the [hardware] table ({e})") from None
    fields = {f.name: f for f in dataclasses.fields(Hardware)}
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            raise ConfigError(f"unknown key hardware.{key}; keys are {', '.join(fields)}")
        want = type(getattr(Hardware(), key))
        ok = isinstance(value, want) or (want is float and isinstance(value, int))
        if isinstance(value, bool) and want is not bool:
            ok = False
        if not ok:
            noun = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}[want]
            raise ConfigError(f"hardware.{key} must be {noun}, got {value!r}")
        values[key] = float(value) if want is float else value
    hw = Hardware(**values)
    check_choices("hardware", hw)
    hw.check()
    return hw
