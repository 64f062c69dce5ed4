"""What an ArduCopter log declares: message layouts, logged parameters, the boot frame message.

``sitl.dflog`` writes its records with these. ``LAYOUTS``: name -> ``Layout`` (type id, format
characters, columns, FMTU unit and multiplier strings); layouts, type ids and FMTU strings are
those of an ArduCopter 4.7 log (ATT as float degrees, XKF1/XKF4 with the core ``C``, ESC with
``Instance``, BAT with ``Res``/``RemPct``/``H``/``SH``, NVF as in ``GCS_MAVLink/LogStructure.h``).
``PARAM_DEFAULTS`` and ``log_params``: the parameters a log's PARM records carry (ArduCopter
defaults; frame, servo functions and the trace's own values win). ``frame_message``: the
``Frame: HEXA/X`` line ArduCopter prints at boot.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from monitor.pipeline.frames import SERVO_FUNCTION_MOTOR1, Frame

RCOU_CHANNELS = 14


@dataclass(frozen=True)
class Layout:
    type_id: int
    name: str
    fmt: str
    columns: str
    units: str
    mults: str


# ArduCopter 4.7 layouts (type ids as in a 4.7 log; NVF's id is free in that log).
LAYOUTS: dict[str, Layout] = {
    lay.name: lay
    for lay in (
        Layout(32, "PARM", "QNff", "TimeUS,Name,Value,Default", "s---", "F---"),
        Layout(59, "MSG", "QZ", "TimeUS,Message", "s-", "F-"),
        Layout(120, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn", "s---", "F---"),
        Layout(181, "EV", "QB", "TimeUS,Id", "s-", "F-"),
        Layout(186, "ARM", "QBIBB", "TimeUS,ArmState,ArmChecks,Forced,Method", "s----", "F----"),
        Layout(
            72,
            "ATT",
            "QffffffB",
            "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF",
            "sddddhh-",
            "F000000-",
        ),
        Layout(
            75,
            "RATE",
            "Qfffffffffffff",
            "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut,AOutSlew",
            "skk-kk-kk-oo--",
            "F?????????BB--",
        ),
        Layout(
            44,
            "XKF1",
            "QBccCfffffffccce",
            "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH",
            "s#ddhnnnnmmmkkkm",
            "F-BBB0000000BBBB",
        ),
        Layout(
            47,
            "XKF4",
            "QBcccccfffHBIHb",
            "TimeUS,C,SV,SP,SH,SM,SVT,errRP,OFN,OFE,FS,TS,SS,GPS,PI",
            "s#------mm-----",
            "F-------??-----",
        ),
        Layout(
            86,
            "ESC",
            "QBffffcfcf",
            "TimeUS,Instance,RPM,RawRPM,Volt,Curr,Temp,CTot,MotTemp,Err",
            "s#qqvAOaO%",
            "F-00--BCB-",
        ),
        Layout(
            62,
            "RCOU",
            "Q" + "H" * RCOU_CHANNELS,
            "TimeUS," + ",".join(f"C{i}" for i in range(1, RCOU_CHANNELS + 1)),
            "s" + "Y" * RCOU_CHANNELS,
            "F" + "-" * RCOU_CHANNELS,
        ),
        Layout(
            88,
            "BAT",
            "QBfffffcfBBB",
            "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct,H,SH",
            "s#vvAaXOw%-%",
            "F-000C0?0000",
        ),
        Layout(
            163,
            "IMU",
            "QBffffffIIfBBHH",
            "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
            "s#EEEooo--O--zz",
            "F-000000-----00",
        ),
        Layout(166, "VIBE", "QBfffI", "TimeUS,IMU,VibeX,VibeY,VibeZ,Clip", "s#ooo-", "F-000-"),
        Layout(209, "NVF", "QNf", "TimeUS,Name,Value", "s#-", "F--"),
    )
}

# ArduCopter defaults for the parameters we log (name -> default), values come from the trace.
PARAM_DEFAULTS: dict[str, float] = {
    "FRAME_CLASS": 0.0,
    "FRAME_TYPE": 1.0,
    "LOG_BITMASK": 180222.0,
    "LOG_DISARMED": 0.0,
    "MOT_PWM_TYPE": 0.0,
    "MOT_PWM_MIN": 1000.0,
    "MOT_PWM_MAX": 2000.0,
    "MOT_SPIN_ARM": 0.10,
    "MOT_SPIN_MIN": 0.15,
    "MOT_SPIN_MAX": 0.95,
    "MOT_THST_EXPO": 0.65,
    "MOT_THST_HOVER": 0.35,
    "MOT_HOVER_LEARN": 2.0,
    "MOT_YAW_HEADROOM": 200.0,
    "MOT_BAT_VOLT_MAX": 0.0,
    "MOT_BAT_VOLT_MIN": 0.0,
    "MOT_BAT_CURR_MAX": 0.0,
    "MOT_SPOOL_TIME": 0.5,
    "MOT_BAT_IDX": 0.0,
    "BATT_MONITOR": 4.0,
    "BATT_CAPACITY": 3300.0,
    "INS_GYRO_FILTER": 20.0,
    "SERVO_BLH_AUTO": 0.0,
    "EK3_ENABLE": 1.0,
    "AHRS_EKF_TYPE": 3.0,
}
FRAME_NAMES = {1: "QUAD", 2: "HEXA"}


def frame_message(frame: Frame) -> str:
    """``Frame: HEXA/X`` as ArduCopter prints it at boot."""
    cls = FRAME_NAMES.get(frame.frame_class, f"CLASS{frame.frame_class}")
    kind = frame.name.split("-", 1)[1].upper().replace("-", "_")
    return f"Frame: {cls}/{kind}"


PARAM_TABLE = Path(__file__).with_name("ardupilot_params.tsv")


@cache
def all_param_defaults() -> dict[str, float]:
    """The parameters of an ArduCopter 4.x log with their firmware defaults
    (``ardupilot_params.tsv``, written by ``scripts/ardupilot_params.py``), ours on top."""
    out: dict[str, float] = {}
    for line in PARAM_TABLE.read_text().splitlines():
        if line and not line.startswith("#"):
            name, value = line.split("\t")
            out[name] = float(value)
    out.update(PARAM_DEFAULTS)
    return out


def log_params(
    frame: Frame, params: Mapping[str, float] | None = None, full_set: bool = False
) -> dict[str, float]:
    """Frame, servo functions and motor parameters for the PARM records (trace values win);
    ``full_set``: every parameter a 4.x vehicle logs, at its default unless set."""
    base = all_param_defaults() if full_set else PARAM_DEFAULTS
    out = {k: v for k, v in base.items() if k not in ("FRAME_CLASS", "FRAME_TYPE")}
    out["FRAME_CLASS"], out["FRAME_TYPE"] = float(frame.frame_class), float(frame.frame_type)
    for ch in range(1, 17):
        fn = SERVO_FUNCTION_MOTOR1 - 1 + ch if ch <= frame.rotor_count else 0
        out[f"SERVO{ch}_FUNCTION"] = float(fn)
    out.update({k: float(v) for k, v in (params or {}).items()})
    return dict(sorted(out.items()))
