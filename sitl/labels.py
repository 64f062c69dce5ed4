"""The label file written next to each simulated log: ``<name>.json`` beside ``<name>.bin``.

Schema (version 1)::

    {
      "schema": 1,
      "log": "flight_00003.bin",             # the log it describes (optional)
      "frame": "hexa-x",                     # a monitor.pipeline.frames name
      "rotor_count": 6,                      # follows the frame
      "faults": [                            # empty for a healthy flight
        {"rotor": 3,                         # ArduPilot motor number, 1-based
         "kind": "tip_loss",                 # "tip_loss", "loe" (motor loss of effectiveness),
                                             # or a motor/ESC failure: "dead", "forced" (output
                                             # held at "pwm_us"), "stuck", "intermittent"
         "severity": 0.12,                   # tip_loss: fraction of blade span cut off (0..0.30)
                                             # loe: fraction of effectiveness lost (0..1)
                                             # a motor/ESC failure: 1
         "onset_s": 20.0}                    # log time: seconds from the log's first record
      ],
      "seed": 1234,                          # the flight's own seed
      "mission": "paper",                    # hover | paper | trajectory | random
      "wind": {"level": "calm", ...},        # level plus the physics' wind parameters
      "airframe": {"id": "ref", ...},        # airframe id and all its parameters
      "duration_s": 30.0                     # optional
    }

A fault entry may carry extra keys (``"blades"``: ``"one"`` or ``"all"`` cut blades; ``"pwm_us"``: a
forced output's value); unknown top-level keys are kept. A flight may carry faults on several rotors,
each with its own kind and onset.
``validate_label`` raises ``LabelError`` with a message naming the offending key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import FdiError, FrameError
from monitor.pipeline.frames import frame_by_name

SCHEMA_VERSION = 1
FAULT_KINDS = {  # kind -> largest severity (sitl.faults)
    "tip_loss": 0.30,
    "loe": 1.0,
    "dead": 1.0,
    "forced": 1.0,
    "stuck": 1.0,
    "intermittent": 1.0,
}
MOTOR_FAILURES = ("dead", "forced", "stuck", "intermittent")
MISSIONS = ("hover", "paper", "trajectory", "random")
WIND_LEVELS = ("calm", "light", "moderate", "strong")
REQUIRED = ("frame", "rotor_count", "faults", "seed", "mission", "wind", "airframe")


class LabelError(FdiError):
    """A label file or dictionary does not follow the schema."""


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise LabelError(f"label key {key!r}: expected a finite number, got {value!r}")
    return float(value)


def _fault(entry: Any, index: int, rotor_count: int) -> None:
    where = f"faults[{index}]"
    if not isinstance(entry, Mapping):
        raise LabelError(f"label key {where!r}: expected an object, got {entry!r}")
    for key in ("rotor", "kind", "severity", "onset_s"):
        if key not in entry:
            raise LabelError(f"label key {where}.{key!r} is missing")
    rotor = entry["rotor"]
    if isinstance(rotor, bool) or not isinstance(rotor, int) or not 1 <= rotor <= rotor_count:
        raise LabelError(
            f"label key {where}.'rotor': expected a motor number 1..{rotor_count}, got {rotor!r}"
        )
    kind = entry["kind"]
    if kind not in FAULT_KINDS:
        raise LabelError(
            f"label key {where}.'kind': expected one of {sorted(FAULT_KINDS)}, got {kind!r}"
        )
    severity = _number(entry["severity"], f"{where}.severity")
    if not 0.0 <= severity <= FAULT_KINDS[kind]:
        raise LabelError(
            f"label key {where}.'severity': {severity} outside 0..{FAULT_KINDS[kind]} for {kind}"
        )
    if _number(entry["onset_s"], f"{where}.onset_s") < 0.0:
        raise LabelError(f"label key {where}.'onset_s': negative onset {entry['onset_s']}")


def validate_label(label: Any) -> dict[str, Any]:
    """Check a label against the schema; return it (as a dict) or raise ``LabelError``."""
    if not isinstance(label, Mapping):
        raise LabelError(f"label: expected a JSON object, got {type(label).__name__}")
    for key in REQUIRED:
        if key not in label:
            raise LabelError(f"label key {key!r} is missing")
    try:
        frame = frame_by_name(label["frame"]) if isinstance(label["frame"], str) else None
    except FrameError as exc:
        raise LabelError(f"label key 'frame': {exc}") from None
    if frame is None:
        raise LabelError(f"label key 'frame': expected a frame name, got {label['frame']!r}")
    if label["rotor_count"] != frame.rotor_count or isinstance(label["rotor_count"], bool):
        raise LabelError(
            f"label key 'rotor_count': {label['rotor_count']!r} does not match frame "
            f"{frame.name} ({frame.rotor_count} rotors)"
        )
    faults = label["faults"]
    if not isinstance(faults, list):
        raise LabelError(f"label key 'faults': expected a list, got {faults!r}")
    seen: set[tuple[int, str]] = set()
    for i, entry in enumerate(faults):
        _fault(entry, i, frame.rotor_count)
        pair = (entry["rotor"], entry["kind"])
        if pair in seen:
            raise LabelError(f"label key 'faults[{i}]': rotor {pair[0]} has two {pair[1]} faults")
        seen.add(pair)
    seed = label["seed"]
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise LabelError(f"label key 'seed': expected a non-negative integer, got {seed!r}")
    if label["mission"] not in MISSIONS:
        raise LabelError(
            f"label key 'mission': expected one of {MISSIONS}, got {label['mission']!r}"
        )
    wind = label["wind"]
    level = wind.get("level") if isinstance(wind, Mapping) else wind
    if level not in WIND_LEVELS:
        raise LabelError(f"label key 'wind': expected a level in {WIND_LEVELS}, got {wind!r}")
    airframe = label["airframe"]
    if not isinstance(airframe, Mapping) or "id" not in airframe:
        raise LabelError(f"label key 'airframe': expected an object with an 'id', got {airframe!r}")
    if "duration_s" in label and _number(label["duration_s"], "duration_s") <= 0.0:
        raise LabelError(f"label key 'duration_s': expected > 0, got {label['duration_s']!r}")
    return dict(label)


def make_label(
    *,
    frame: str,
    faults: Sequence[Mapping[str, Any]],
    seed: int,
    mission: str,
    wind: Mapping[str, Any] | str,
    airframe: Mapping[str, Any],
    duration_s: float | None = None,
    log: str | None = None,
) -> dict[str, Any]:
    """Build and validate a label; zero-severity faults are dropped (a healthy rotor)."""
    label: dict[str, Any] = {"schema": SCHEMA_VERSION}
    if log is not None:
        label["log"] = log
    label.update(
        frame=frame,
        rotor_count=frame_by_name(frame).rotor_count,
        faults=[_clean_fault(f) for f in faults if float(f["severity"]) > 0.0],
        seed=int(seed),
        mission=mission,
        wind={"level": wind} if isinstance(wind, str) else _plain(dict(wind)),
        airframe=_plain(dict(airframe)),
    )
    if duration_s is not None:
        label["duration_s"] = float(duration_s)
    return validate_label(label)


def _clean_fault(fault: Mapping[str, Any]) -> dict[str, Any]:
    out = _plain(dict(fault))
    out["rotor"] = int(out["rotor"])
    out["severity"] = round(float(out["severity"]), 6)
    out["onset_s"] = round(float(out["onset_s"]), 6)
    return out  # type: ignore[no-any-return]


def _plain(value: Any) -> Any:
    """Numpy scalars and arrays into JSON-ready Python values, recursively."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def label_path(log_path: str | Path) -> Path:
    """``flight.bin`` -> ``flight.json``."""
    return Path(log_path).with_suffix(".json")


def write_label(path: str | Path, label: Mapping[str, Any]) -> Path:
    out = Path(path)
    text = json.dumps(validate_label(_plain(dict(label))), indent=1, sort_keys=True)
    out.write_text(text + "\n")
    return out


def read_label(path: str | Path) -> dict[str, Any]:
    """Read and validate a label file; a bad file raises ``LabelError`` naming it."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LabelError(f"{p}: cannot read label: {exc}") from None
    try:
        return validate_label(data)
    except LabelError as exc:
        raise LabelError(f"{p}: {exc}") from None


def severity_at(
    label: Mapping[str, Any], t_s: npt.ArrayLike, kind: str = "tip_loss"
) -> npt.NDArray[np.float64]:
    """Per-rotor severity of ``kind`` in effect at each time: (n,) times -> (n, rotor_count)."""
    t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
    out = np.zeros((t.shape[0], int(label["rotor_count"])))
    for fault in label["faults"]:
        if fault["kind"] == kind:
            active = t >= float(fault["onset_s"])
            out[active, int(fault["rotor"]) - 1] = float(fault["severity"])
    return out


def failed_at(label: Mapping[str, Any], t_s: float) -> dict[int, str]:
    """Motor -> kind of each motor/ESC failure in effect at ``t_s`` (label time)."""
    return {
        int(f["rotor"]): str(f["kind"])
        for f in label["faults"]
        if f["kind"] in MOTOR_FAILURES and float(f["onset_s"]) <= t_s
    }
