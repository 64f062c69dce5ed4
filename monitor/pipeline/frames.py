"""ArduPilot motor layouts (numbering, spin direction, mixer factors) by FRAME_CLASS / FRAME_TYPE.

This module owns the table; ``sitl/`` reads it from here (``monitor`` never imports ``sitl``).
Source: ArduPilot ``libraries/AP_Motors/AP_MotorsMatrix.cpp`` as exported to Mission Planner's
``APMotorLayout.json``; see ``../shared/FRAMES.md``. Roll and pitch factors are normalised to
+-0.5 as the mixer uses them; yaw factor is -0.5 for CW and +0.5 for CCW rotation.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from monitor.errors import FrameError

CW = -1
CCW = 1

# MAV_TYPE values from the HEARTBEAT, used to guess the frame on a live link.
SERVO_FUNCTION_MOTOR1 = 33  # SERVOn_FUNCTION of motor 1; motor k is 32 + k
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_HEXAROTOR = 13
MAV_TYPE_OCTOROTOR = 14


@dataclass(frozen=True)
class Motor:
    number: int  # ArduPilot motor number, 1-based; SERVOn_FUNCTION = motor_function(number)
    test_order: int
    rotation: int  # CW (-1) or CCW (+1)
    roll: float
    pitch: float
    angle_deg: float | None = None  # arm angle clockwise from the nose, where the table gives it

    @property
    def yaw(self) -> float:
        return 0.5 * self.rotation


@dataclass(frozen=True)
class Frame:
    name: str  # e.g. "hexa-x"
    frame_class: int
    frame_type: int
    motors: tuple[Motor, ...]

    @property
    def rotor_count(self) -> int:
        return len(self.motors)


def _frame(name: str, cls: int, typ: int, rows: list[tuple[int, int, int, float, float]]) -> Frame:
    return Frame(name, cls, typ, tuple(Motor(*r) for r in rows))


def _by_angle(
    name: str,
    cls: int,
    typ: int,
    angles: tuple[float, ...],
    spins: tuple[int, ...],
    tests: tuple[int, ...],
) -> Frame:
    """A frame from ArduPilot's ``add_motor`` rows in motor order: each motor's arm angle (degrees
    clockwise from the nose), rotation and test order. Roll factor cos(a + 90), pitch factor
    cos(a), each axis normalised to a largest magnitude of 0.5 as ArduPilot's
    ``normalise_rpy_factors`` does."""
    roll = [math.cos(math.radians(a + 90.0)) for a in angles]
    pitch = [math.cos(math.radians(a)) for a in angles]
    r_max, p_max = max(map(abs, roll)), max(map(abs, pitch))
    rows = zip(angles, spins, tests, roll, pitch, strict=True)
    return Frame(
        name,
        cls,
        typ,
        tuple(
            Motor(
                k + 1, t, s, round(0.5 * r / r_max, 12) + 0.0, round(0.5 * q / p_max, 12) + 0.0, a
            )
            for k, (a, s, t, r, q) in enumerate(rows)
        ),
    )


FRAMES: dict[str, Frame] = {
    f.name: f
    for f in (
        _frame(
            "quad-x",
            1,
            1,
            [
                (1, 1, CCW, -0.5, 0.5),
                (2, 3, CCW, 0.5, -0.5),
                (3, 4, CW, 0.5, 0.5),
                (4, 2, CW, -0.5, -0.5),
            ],
        ),
        _frame(
            "quad-cw-x",
            1,
            14,
            [
                (1, 1, CCW, -0.5, 0.5),
                (2, 2, CW, -0.5, -0.5),
                (3, 3, CCW, 0.5, -0.5),
                (4, 4, CW, 0.5, 0.5),
            ],
        ),
        _frame(
            "hexa-plus",
            2,
            0,
            [
                (1, 1, CW, 0.0, 0.5),
                (2, 4, CCW, 0.0, -0.5),
                (3, 5, CW, 0.5, -0.25),
                (4, 2, CCW, -0.5, 0.25),
                (5, 6, CCW, 0.5, 0.25),
                (6, 3, CW, -0.5, -0.25),
            ],
        ),
        _frame(
            "hexa-x",
            2,
            1,
            [
                (1, 2, CW, -0.5, 0.0),
                (2, 5, CCW, 0.5, 0.0),
                (3, 6, CW, 0.25, 0.5),
                (4, 3, CCW, -0.25, -0.5),
                (5, 1, CCW, -0.25, 0.5),
                (6, 4, CW, 0.25, -0.5),
            ],
        ),
        _frame(
            "hexa-h",
            2,
            3,
            [
                (1, 2, CW, -0.5, 0.0),
                (2, 5, CCW, 0.5, 0.0),
                (3, 6, CW, 0.5, 0.5),
                (4, 3, CCW, -0.5, -0.5),
                (5, 1, CCW, -0.5, 0.5),
                (6, 4, CW, 0.5, -0.5),
            ],
        ),
        _frame(
            "hexa-dji-x",
            2,
            13,
            [
                (1, 1, CCW, -0.25, 0.5),
                (2, 6, CW, 0.25, 0.5),
                (3, 5, CCW, 0.5, 0.0),
                (4, 4, CW, 0.25, -0.5),
                (5, 3, CCW, -0.25, -0.5),
                (6, 2, CW, -0.5, 0.0),
            ],
        ),
        _frame(
            "hexa-cw-x",
            2,
            14,
            [
                (1, 1, CCW, -0.25, 0.5),
                (2, 2, CW, -0.5, 0.0),
                (3, 3, CCW, -0.25, -0.5),
                (4, 4, CW, 0.25, -0.5),
                (5, 5, CCW, 0.5, 0.0),
                (6, 6, CW, 0.25, 0.5),
            ],
        ),
        # octa (FRAME_CLASS 3) and octa-quad (4, coaxial pairs: top and bottom motor of an arm
        # share its position and spin apart): AP_MotorsMatrix::setup_octa_matrix and
        # setup_octaquad_matrix
        _by_angle(
            "octa-plus",
            3,
            0,
            angles=(0.0, 180.0, 45.0, 135.0, -45.0, -135.0, -90.0, 90.0),
            spins=(CW, CW, CCW, CCW, CCW, CCW, CW, CW),
            tests=(1, 5, 2, 4, 8, 6, 7, 3),
        ),
        _by_angle(
            "octa-x",
            3,
            1,
            angles=(22.5, -157.5, 67.5, 157.5, -22.5, -112.5, -67.5, 112.5),
            spins=(CW, CW, CCW, CCW, CCW, CCW, CW, CW),
            tests=(1, 5, 2, 4, 8, 6, 7, 3),
        ),
        _by_angle(
            "octa-cw-x",
            3,
            14,
            angles=(22.5, 67.5, 112.5, 157.5, -157.5, -112.5, -67.5, -22.5),
            spins=(CCW, CW, CCW, CW, CCW, CW, CCW, CW),
            tests=(1, 2, 3, 4, 5, 6, 7, 8),
        ),
        _by_angle(
            "octa-quad-plus",
            4,
            0,
            angles=(0.0, -90.0, 180.0, 90.0, -90.0, 0.0, 90.0, 180.0),
            spins=(CCW, CW, CCW, CW, CCW, CW, CCW, CW),
            tests=(1, 7, 5, 3, 8, 2, 4, 6),
        ),
        _by_angle(
            "octa-quad-x",
            4,
            1,
            angles=(45.0, -45.0, -135.0, 135.0, -45.0, 45.0, 135.0, -135.0),
            spins=(CCW, CW, CCW, CW, CCW, CW, CCW, CW),
            tests=(1, 7, 5, 3, 8, 2, 4, 6),
        ),
        _by_angle(
            "octa-quad-cw-x",
            4,
            14,
            angles=(45.0, 45.0, 135.0, 135.0, -135.0, -135.0, -45.0, -45.0),
            spins=(CCW, CW, CW, CCW, CCW, CW, CW, CCW),
            tests=(1, 2, 3, 4, 5, 6, 7, 8),
        ),
    )
}

_BY_CLASS_TYPE = {(f.frame_class, f.frame_type): f for f in FRAMES.values()}

# FRAME_CLASS values with their rotor count, for classes whose type we do not tabulate.
CLASS_ROTORS = {1: 4, 2: 6, 3: 8, 4: 8, 5: 6, 7: 3, 12: 12, 14: 10}


def motor_function(number: int) -> int:
    """The SERVOn_FUNCTION value that puts ArduPilot motor ``number`` (1-based) on an output."""
    return SERVO_FUNCTION_MOTOR1 - 1 + number


def frame_by_name(name: str) -> Frame:
    try:
        return FRAMES[name]
    except KeyError:
        raise FrameError(f"unknown frame {name!r}; known: {', '.join(sorted(FRAMES))}") from None


def frame_from_params(frame_class: int, frame_type: int) -> Frame:
    """The frame for ArduPilot's FRAME_CLASS / FRAME_TYPE parameters."""
    try:
        return _BY_CLASS_TYPE[(frame_class, frame_type)]
    except KeyError:
        raise FrameError(
            f"unsupported frame FRAME_CLASS={frame_class} FRAME_TYPE={frame_type}"
        ) from None


def frame_from_legacy(frame: int, rotor_count: int = 4) -> Frame:
    """Copter 3.4 and older: the ``FRAME`` parameter (0 plus, 1 X, ...) on a quad build."""
    if rotor_count == 4 and frame == 1:
        return FRAMES["quad-x"]
    if rotor_count == 6 and frame == 1:
        return FRAMES["hexa-x"]
    if rotor_count == 6 and frame == 0:
        return FRAMES["hexa-plus"]
    raise FrameError(f"unsupported legacy FRAME={frame} for {rotor_count} rotors")


def frame_from_heartbeat(mav_type: int) -> Frame:
    """Best guess from the HEARTBEAT type alone (X layout); a FRAME_TYPE parameter overrides it."""
    if mav_type == MAV_TYPE_HEXAROTOR:
        return FRAMES["hexa-x"]
    if mav_type == MAV_TYPE_QUADROTOR:
        return FRAMES["quad-x"]
    raise FrameError(f"unsupported MAV_TYPE {mav_type} (only quad and hexa rotors)")


def position_permutation(vehicle: Frame, model: Frame) -> tuple[int, ...] | None:
    """The explicit map from a model's motor numbering onto a vehicle's, by motor position.

    Entry k (0-based) is the vehicle motor number at the position (roll and pitch factors) and
    with the spin of model motor k + 1; ``None`` unless every motor has exactly one such twin (a
    different geometry or spin pattern). HEXA CW_X onto HEXA X gives (2, 5, 6, 3, 1, 4): the
    model's rotor 1 reads the vehicle's motor 2, and so on. Never by motor number alone.
    """
    if vehicle.rotor_count != model.rotor_count:
        return None
    out: list[int] = []
    for m in model.motors:
        twins = [
            v.number
            for v in vehicle.motors
            if v.rotation == m.rotation
            and abs(v.roll - m.roll) < 1e-6
            and abs(v.pitch - m.pitch) < 1e-6
        ]
        if len(twins) != 1:
            return None
        out.append(twins[0])
    return tuple(out) if len(set(out)) == len(out) else None


def same_geometry(vehicle: Frame) -> list[tuple[Frame, tuple[int, ...]]]:
    """Other tabulated frames with the vehicle's geometry and spins, each with the permutation
    (:func:`position_permutation`) that lets a model trained on it serve the vehicle."""
    found = []
    for other in FRAMES.values():
        if other.name == vehicle.name:
            continue
        perm = position_permutation(vehicle, other)
        if perm is not None:
            found.append((other, perm))
    return found


# --------------------------------------------------------------------------------------------
# The vehicle's frame, from its parameters, its "Frame:" message or its HEARTBEAT: the one place
# that detects it (batch timeline, log replay and the live daemon all call ``detect_frame``).

_FRAME_NAMES = {  # "Frame: HEXA/CW_X" as ArduCopter prints it -> FRAMES name
    "QUAD/X": "quad-x",
    "QUAD/CW_X": "quad-cw-x",
    "HEXA/PLUS": "hexa-plus",
    "HEXA/X": "hexa-x",
    "HEXA/H": "hexa-h",
    "HEXA/DJI_X": "hexa-dji-x",
    "HEXA/CW_X": "hexa-cw-x",
    "OCTA/PLUS": "octa-plus",
    "OCTA/X": "octa-x",
    "OCTA/CW_X": "octa-cw-x",
    "OCTAQUAD/PLUS": "octa-quad-plus",
    "OCTAQUAD/X": "octa-quad-x",
    "OCTAQUAD/CW_X": "octa-quad-cw-x",
}
_MSG_CLASS_ROTORS = {"QUAD": 4, "HEXA": 6, "OCTA": 8, "OCTAQUAD": 8, "Y6": 6, "TRI": 3}
_FRAME_MSG = re.compile(r"^Frame:\s*([A-Z0-9_]+)(?:/([A-Z0-9_]+))?")


def _frame_message(messages: Sequence[tuple[float, str]]) -> tuple[str, str] | None:
    for _, text in messages:
        m = _FRAME_MSG.match(text.strip())
        if m:
            return m.group(1), m.group(2) or ""
    return None


def frame_configured(params: Mapping[str, float], messages: Sequence[tuple[float, str]]) -> bool:
    """Whether the frame comes from the vehicle's configuration (parameters or "Frame:" message)
    rather than from the HEARTBEAT type alone."""
    return (
        any(k in params for k in ("FRAME_CLASS", "FRAME")) or _frame_message(messages) is not None
    )


def detect_frame(
    params: Mapping[str, float],
    messages: Sequence[tuple[float, str]] = (),
    mav_type: int | None = None,
) -> Frame:
    """The frame from FRAME_CLASS / FRAME_TYPE; old logs: FRAME and the "Frame:" message; a
    telemetry log or a live vehicle without parameters: the HEARTBEAT type (X layout assumed)."""
    if "FRAME_CLASS" in params:
        cls = _frame_param(params, "FRAME_CLASS", 0)
        typ = _frame_param(params, "FRAME_TYPE", 1)
        if cls == 0:
            raise FrameError("FRAME_CLASS=0 (undefined): the vehicle's frame is not configured")
        return frame_from_params(cls, typ)
    msg = _frame_message(messages)
    if "FRAME" in params:
        rotors = _MSG_CLASS_ROTORS.get(msg[0], 0) if msg else 4  # 3.4 builds: one per class
        if msg and not rotors:
            raise FrameError(f"unsupported legacy frame class {msg[0]!r}")
        return frame_from_legacy(_frame_param(params, "FRAME", 0), rotors)
    if msg and f"{msg[0]}/{msg[1]}" in _FRAME_NAMES:
        return FRAMES[_FRAME_NAMES[f"{msg[0]}/{msg[1]}"]]
    if mav_type is not None:
        return frame_from_heartbeat(mav_type)
    raise FrameError("no FRAME_CLASS / FRAME_TYPE (or FRAME) parameter and no 'Frame:' message")


def _frame_param(params: Mapping[str, float], name: str, default: int) -> int:
    """A frame parameter as an integer; ``FrameError`` for a value no autopilot writes."""
    value = float(params.get(name, default))
    if not math.isfinite(value) or not 0 <= value < 256:
        raise FrameError(f"{name} = {value!r}: not a frame parameter value (a corrupt log?)")
    return int(value)
