"""``fdi-sitl fly``: one simulated vehicle, live over MAVLink 2, as ArduCopter presents itself.

    fdi-sitl fly --connect udpout:127.0.0.1:14550 [--fault 3:0.12@20] [--fault 4:dead@25]
                 [--speed X] [--duration SEC]
                 [--log out.bin] [--frame hexa-x] [--mission hover] [--wind calm] [--seed S]
                 [--realism-off LIST]

The realism effects of ``sitl.effects`` are on (``--realism-off`` names those to leave out, or
``all``); the log it writes has the layout of ``sitl.dflog`` without the log-format effect.

The stepping simulator (``sitl.sim.Simulator``, one flight) runs at ``--speed`` times real time;
every message carries vehicle time (``time_boot_ms``/``time_usec`` since the simulated boot, the
clock of the log's TimeUS: the flight starts ``sitl.dflog.START_US`` after boot), so a monitor
that follows message time sees an ordinary vehicle at any speed. This module is the simulator
adapter (``SimSource``), the pacing loop and the CLI; the MAVLink side is ``sitl.vehicle``.

Sent by default (ArduCopter's stream groups, rates in vehicle time): HEARTBEAT 1 Hz
(MAV_TYPE_HEXAROTOR or QUADROTOR, MAV_AUTOPILOT_ARDUPILOTMEGA, ``MAV_MODE_FLAG_SAFETY_ARMED`` in
``base_mode`` while armed), SYS_STATUS 1 Hz, and at 10 Hz ATTITUDE, LOCAL_POSITION_NED,
GLOBAL_POSITION_INT, ESC_TELEMETRY_1_TO_4 (and 5_TO_8 for a hexacopter), SERVO_OUTPUT_RAW.
ATTITUDE_QUATERNION is available on request. ``SET_MESSAGE_INTERVAL`` (COMMAND_LONG 511;
interval -1 stops, 0 restores the default), ``GET_MESSAGE_INTERVAL`` (510), ``REQUEST_MESSAGE``
(512) and ``REQUEST_DATA_STREAM`` (ArduPilot's groups: POSITION, EXTRA1, EXTRA3, RC_CHANNELS,
EXTENDED_STATUS, ALL) are honoured. PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET serve
FRAME_CLASS, FRAME_TYPE, SERVOn_FUNCTION, MOT_*, SYSID_THISMAV and the fault parameters.

``--fault`` (repeatable, one rotor each; ``sitl.faults`` describes the kinds):

* ``ROTOR:SEVERITY[@ONSET_S]``: blade tip loss of that span fraction (``4:0.15@20``);
* ``ROTOR:KIND[@ONSET_S]`` with KIND ``dead``, ``stuck`` or ``intermittent`` (``3:dead@20``);
* ``ROTOR:forced[=PWM_US][@ONSET_S]``: the output held at PWM_US, default 1000 (``3:forced=1500@17``);
* ``ROTOR:loe=FRACTION[@ONSET_S]``: partial loss of effectiveness (``2:loe=0.3@10``);
* ``ROTOR:tip=FRACTION[@ONSET_S]``: blade tip loss, as the first form.

Fault injection at run time (both forms are logged as a MSG and recorded in the label file):

* ``PARAM_SET SIM_FDI_ROTOR <motor 1..N>``, optionally ``SIM_FDI_KIND`` (0 tip loss, 1 loss of
  effectiveness) and ``SIM_FDI_BLADES`` (0 all, 1 one blade), then ``PARAM_SET SIM_FDI_SEV
  <severity>``: setting the severity applies the fault at the current vehicle time.
* ``COMMAND_LONG MAV_CMD_USER_1`` (31010): param1 motor, param2 severity, param3 kind (0/1),
  param4 blades (0 all, 1 one); answered with COMMAND_ACK (ACCEPTED, or DENIED when refused).

A rotor takes one fault of each kind per flight (the simulator would compound a second one);
a refused PARAM_SET is answered with the parameter's unchanged value.

Like ArduPilot, what a companion sends is written to the vehicle's ``--log``: STATUSTEXT as a MSG
record ``SRC=<sysid>/<compid>:<text>`` and NAMED_VALUE_FLOAT as an NVF record. The log is closed
properly at ``--duration``, on SIGINT and on SIGTERM, and ``<log>.json`` (the label file) records
the faults with their onsets in log time.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from monitor.errors import ConfigError, LinkError
from sitl.dflog import LogWriter
from sitl.generate import SIM_FRAMES
from sitl.labels import label_path, make_label, write_label
from sitl.trace import FlightTrace
from sitl.vehicle import (  # noqa: F401  (re-exported: the API before the split)
    STREAMS,
    TICK_S,
    Fault,
    Vehicle,
    VehicleSource,
)

log = logging.getLogger(__name__)


# -- the simulator behind the vehicle ------------------------------------------------------------
class SimSource:
    """``sitl.sim.Simulator`` for one flight, as a ``VehicleSource``: trace rows as chunks."""

    def __init__(
        self,
        frame: str,
        mission: str,
        wind: str,
        seed: int,
        duration_s: float,
        faults: Sequence[Fault],
        realism_off: str = "",
    ) -> None:
        from sitl.effects import Effects
        from sitl.faults import FaultSpec
        from sitl.sim import Simulator
        from sitl.spec import FlightSpec

        self.frame = frame
        specs = tuple(
            FaultSpec(
                rotor=f.rotor,
                kind=f.kind,
                severity=f.severity,
                onset_s=f.onset_s,
                blades=f.blades,
                pwm_us=f.pwm_us,
            )
            for f in faults
        )
        self.spec = FlightSpec(
            frame=frame,
            mission=mission,
            duration_s=duration_s,
            wind=wind,
            seed=seed,
            faults=specs,
            effects=Effects.without(realism_off),
        )
        self.sim = Simulator([self.spec])
        self.rate_hz = float(self.sim.trace_hz)
        self._per_row = self.sim.physics_hz // self.sim.trace_hz
        self.params = self.sim.params(0)
        self._faultspec = FaultSpec
        self._started = False

    def _row(self) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in self.sim.snapshot().items()}  # flight 0

    def advance(self, samples: int) -> FlightTrace:
        rows, times = [], []
        if not self._started:  # the state at t = 0 is the trace's first row
            self._started = True
            rows.append(self._row())
            times.append(self.sim.t_s)
            samples -= 1
        for _ in range(samples):
            self.sim.step(self._per_row)
            rows.append(self._row())
            times.append(self.sim.t_s)
        cols: dict[str, Any] = {k: np.stack([r[k] for r in rows]) for k in rows[0]}
        for k in [k for k in cols if k.startswith("ekf_")]:
            cols[k] = np.moveaxis(cols[k], 0, 1)  # (n, cores, 3) -> (cores, n, 3)
        cols["armed"] = cols["armed"].astype(bool)
        return FlightTrace(
            frame=self.frame,
            rate_hz=self.rate_hz,
            t_s=np.round(np.asarray(times), 9),
            events=list(self.sim.events[0]),
            modes=sorted(self.sim.modes[0]),
            params=self.params,
            label={},
            **cols,
        )

    def inject(self, rotor: int, kind: str, severity: float, blades: str) -> None:
        fault = self._faultspec(
            rotor=rotor, kind=kind, severity=severity, onset_s=0.0, blades=blades
        )
        self.sim.set_fault(0, fault)

    def label_base(self) -> dict[str, Any]:
        lab = self.sim.label(0)
        return {k: lab[k] for k in ("seed", "mission", "wind", "airframe")}


# -- the loop ----------------------------------------------------------------------------------
@dataclass
class FlyStats:
    vehicle_s: float = 0.0
    wall_s: float = 0.0
    max_lag_s: float = 0.0
    step_s_max: float = 0.0  # longest wall time of one loop iteration (physics + MAVLink)
    step_s_mean: float = 0.0


def run(
    vehicle: Vehicle, speed: float, duration_s: float | None, stop: Callable[[], bool]
) -> FlyStats:
    """Advance the simulation in ticks, paced at ``speed`` x real time, until done or stopped."""
    src = vehicle.src
    samples = max(1, int(round(TICK_S * src.rate_hz)))
    stats = FlyStats()
    t_wall0 = time.monotonic()
    t_vehicle = 0.0
    steps: list[float] = []
    while not stop() and (duration_s is None or t_vehicle < duration_s - 1e-9):
        t0 = time.monotonic()
        chunk = src.advance(samples)
        vehicle.step(chunk)
        vehicle.poll()
        t_vehicle = float(chunk.t_s[-1]) + 1.0 / src.rate_hz
        steps.append(time.monotonic() - t0)
        due = t_wall0 + t_vehicle / speed
        lag = time.monotonic() - due
        stats.max_lag_s = max(stats.max_lag_s, lag)
        if lag < 0:
            time.sleep(-lag)
    stats.vehicle_s = t_vehicle
    stats.wall_s = time.monotonic() - t_wall0
    if steps:
        stats.step_s_max, stats.step_s_mean = max(steps), float(np.mean(steps))
    return stats


FAULT_SYNTAX = "ROTOR:SEVERITY|dead|stuck|intermittent|forced[=PWM_US]|loe=F|tip=F[@ONSET_S]"


def _parse_fault(text: str) -> Fault:
    """``--fault`` (module docstring): ``3:0.12@20``, ``3:dead@20``, ``3:forced=1500@17``..."""
    try:
        head, _, at = text.partition("@")
        rotor_s, what = head.split(":")
        rotor, onset = int(rotor_s), float(at) if at else 0.0
        kind, _, value = what.partition("=")
        if kind in ("dead", "stuck", "intermittent") and not value:
            return Fault(rotor, kind, 1.0, onset)
        if kind == "forced":
            return Fault(rotor, kind, 1.0, onset, pwm_us=float(value) if value else 1000.0)
        if kind in ("loe", "tip") and value:
            return Fault(rotor, "loe" if kind == "loe" else "tip_loss", float(value), onset)
        return Fault(rotor, "tip_loss", float(what), onset)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {FAULT_SYNTAX}, got {text!r}") from None


def _fault_label(f: Fault) -> dict[str, Any]:
    out: dict[str, Any] = {
        "rotor": f.rotor,
        "kind": f.kind,
        "severity": f.severity,
        "onset_s": f.onset_s,
    }
    if f.kind == "forced":
        out["pwm_us"] = f.pwm_us
    elif f.kind in ("tip_loss", "loe"):
        out["blades"] = f.blades
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fdi-sitl fly", description=__doc__.split("\n\n")[0])
    p.add_argument("--connect", default="udpout:127.0.0.1:14550", help="pymavlink connection")
    p.add_argument(
        "--fault",
        type=_parse_fault,
        action="append",
        default=[],
        metavar=FAULT_SYNTAX,
        help="a rotor's fault from ONSET_S (repeatable)",
    )
    p.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    p.add_argument(
        "--duration", type=float, default=None, help="vehicle seconds (default: until stopped)"
    )
    p.add_argument("--log", type=Path, default=None, help="DataFlash log of the flight")
    p.add_argument("--frame", default="hexa-x", choices=SIM_FRAMES)
    p.add_argument("--mission", default="hover", choices=("hover", "paper", "trajectory", "random"))
    p.add_argument("--wind", default="calm", choices=("calm", "light", "moderate", "strong"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sysid", type=int, default=1)
    p.add_argument(
        "--realism-off",
        dest="realism_off",
        default="",
        help="realism effects to switch off (sitl.effects names, or all; default: all on)",
    )
    p.add_argument(
        "--no-esc",
        dest="esc_telemetry",
        action="store_false",
        help="no ESC telemetry (a vehicle without it: the monitor reads its motor outputs)",
    )
    return p


def main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    if not args.speed > 0:
        raise ConfigError(f"speed: must be > 0, got {args.speed}")
    os.environ["MAVLINK20"] = "1"  # ESC_TELEMETRY needs MAVLink 2; chosen here, before the import
    from pymavlink import mavutil

    mavutil.set_dialect("ardupilotmega")
    # the simulation runs long enough for --duration; without one, an hour, then it stops
    sim_s = args.duration if args.duration is not None else 3600.0
    source = SimSource(
        args.frame, args.mission, args.wind, args.seed, sim_s + 1.0, args.fault, args.realism_off
    )
    try:
        conn = mavutil.mavlink_connection(
            args.connect, source_system=args.sysid, source_component=1, autoreconnect=True
        )
    except (OSError, ValueError) as exc:
        raise LinkError(f"connect {args.connect}: {exc}") from exc
    writer = LogWriter(args.log, args.frame, source.params) if args.log else None
    vehicle = Vehicle(conn, source, writer, sysid=args.sysid, esc_telemetry=args.esc_telemetry)
    vehicle.faults = list(args.fault)
    stopping: list[int] = []

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stopping.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        stats = run(vehicle, args.speed, sim_s, lambda: bool(stopping))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if writer is not None:
            vehicle.flush_log()
            writer.close()
            _write_label(args, vehicle, source)
        conn.close()
    log.info(
        "flew %.1f s of vehicle time in %.1f s (x%.1f); step mean %.2f ms, max %.2f ms; "
        "max lag %.1f ms",
        stats.vehicle_s,
        stats.wall_s,
        stats.vehicle_s / max(stats.wall_s, 1e-9),
        stats.step_s_mean * 1e3,
        stats.step_s_max * 1e3,
        stats.max_lag_s * 1e3,
    )
    return 0


def _write_label(args: argparse.Namespace, vehicle: Vehicle, source: SimSource) -> None:
    """The label file beside the log: the faults that took effect before the end."""
    faults = [_fault_label(f) for f in vehicle.faults if f.onset_s <= vehicle.t_s]
    write_label(
        label_path(args.log),
        make_label(
            frame=args.frame,
            faults=faults,
            duration_s=vehicle.t_s + 1.0 / source.rate_hz,
            log=args.log.name,
            **source.label_base(),
        ),
    )
