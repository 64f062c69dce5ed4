"""Real-flight validation: every real vehicle's log in ``../shared/data/real_logs`` through the
daemon's replay engine, with a calibration from the same vehicle's other healthy flights only.

    python -m training.realflights [--logs DIR] [--models DIR] [--out docs/real-flights.md]

The truth of each log is that of ``SOURCES.md`` beside the logs (``VEHICLES``). A flight is judged
with the calibration fitted (``monitor.model.calibrate.calibrate_logs``) on the vehicle's healthy
flights other than itself; a vehicle with no other healthy flight is judged uncalibrated (the
in-flight baseline only). Nothing here is tuned: the models, thresholds and baseline rule are the
daemon's defaults, so the table says what a user replaying these logs would see.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from monitor.daemon.engine import Engine, Evaluation
from monitor.daemon.replay import REPLAY_BATCH, Summary, run_replay
from monitor.decision import DecisionConfig
from monitor.errors import FdiError
from monitor.model.baseline import BaselineConfig
from monitor.model.calibrate import Calibration, calibrate_logs
from monitor.model.infer import PROJECT_MODELS, model_picker, noisy_models

log = logging.getLogger(__name__)

CAL_ONLY = ":calibration-only"  # outcomes with the in-flight baseline off

DEFAULT_LOGS = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real_logs"


@dataclass(frozen=True)
class RealLog:
    name: str
    truth: str  # from SOURCES.md
    healthy: bool  # usable as a calibration flight of its vehicle
    faulty_motor: int = 0  # the motor the truth names (0: none)


@dataclass(frozen=True)
class Vehicle:
    key: str
    title: str
    logs: tuple[RealLog, ...]


VEHICLES = (
    Vehicle(
        "rrc",
        "rrc quad (real QUAD/X, CUAVv5Nano, ArduCopter 4.1.3)",
        (
            RealLog("quad_rrc_real_goodprop_hover_1.bin", "healthy, hover", True),
            RealLog("quad_rrc_real_goodprop_straight_1.bin", "healthy, straight line", True),
            RealLog(
                "quad_rrc_real_propcut05mm_hover_1.bin",
                "5 mm cut on one propeller (which one: no clear offset), hover",
                False,
            ),
            RealLog(
                "quad_rrc_real_propcut10mm_hover_1.bin",
                "10 mm cut, hover (perhaps M4: +23 to +54 us)",
                False,
            ),
            RealLog(
                "quad_rrc_real_propcut20mm_straight_1.bin",
                "20 mm cut on M1, straight line",
                False,
                1,
            ),
            RealLog("quad_rrc_real_propcut25mm_hover_1.bin", "25 mm cut on M1, hover", False, 1),
        ),
    ),
    Vehicle(
        "andy",
        "andy8901 quad (real QUAD/X, H7 board, ArduCopter 4.7.0-dev)",
        (
            RealLog(
                "quad_andy8901_real_crash_m1_thrustloss.bin",
                "healthy Loiter hover, then loss of thrust on M1 at 29.7 s (C1 to 1950 us) "
                "and a flip",
                False,
                1,
            ),
        ),
    ),
    Vehicle(
        "discuss-0036",
        "discuss.ardupilot.org log 0036 (real QUAD/X, Pixhawk1, ArduCopter 3.4.4-rc1, EKF2)",
        (RealLog("quad_discuss_real_ac344_nkf1_0036.bin", "normal-looking flight", False),),
    ),
    Vehicle(
        "discuss-0039",
        "discuss.ardupilot.org log 0039 (real QUAD/X, Pixhawk1, ArduCopter 3.4.6, EKF2)",
        (RealLog("quad_discuss_real_ac346_nkf1_0039.bin", "normal-looking flight", False),),
    ),
)


@dataclass
class Outcome:
    """What the monitor said on one log."""

    log: RealLog
    calibration: str
    model: str = ""
    duration_s: float = 0.0
    valid: int = 0
    evaluations: int = 0
    unknown_why: str = ""
    alerts: list[tuple[float, int, str, float]] = field(
        default_factory=list
    )  # t, rotor, level, sev
    peak: list[tuple[float, float]] = field(default_factory=list)  # per rotor (severity, t)
    median: list[float] = field(default_factory=list)  # per rotor, over the valid states
    baseline: str = ""
    error: str = ""

    @property
    def first_alert(self) -> tuple[float, int, str, float] | None:
        return self.alerts[0] if self.alerts else None


def vehicle_calibration(
    logs_dir: Path, vehicle: Vehicle, judged: RealLog
) -> tuple[Calibration | None, str]:
    """The calibration from the vehicle's healthy flights other than ``judged``; its description."""
    others = [lg for lg in vehicle.logs if lg.healthy and lg.name != judged.name]
    if not others:
        return None, "none (no other healthy flight of this vehicle)"
    try:
        cal = calibrate_logs([logs_dir / lg.name for lg in others], rotor_channel="pwm")
    except FdiError as exc:
        return None, f"none ({exc})"
    shares = " ".join(f"{s:.3f}" for s in cal.share)
    names = ", ".join(lg.name.removeprefix("quad_").removesuffix(".bin") for lg in others)
    return cal, f"{names} ({cal.n_states} steady states; shares {shares})"


def judge(
    path: Path,
    calibration: Calibration | None,
    models_dir: Path,
    decision: DecisionConfig,
    baseline: BaselineConfig,
) -> tuple[Summary, list[Evaluation], Engine, list[float]]:
    """One replay at full speed, as ``fdi-monitor --connect LOG`` runs it; and the times the
    in-flight baseline was learnt."""
    evals: list[Evaluation] = []
    summary = Summary(str(path.name), 4)
    models = model_picker("", str(models_dir))

    learnt: list[float] = []

    def on_eval(ev: Evaluation) -> None:
        summary.add(ev)
        evals.append(ev)
        b = engine.baseline
        if b is not None and b.ready_t_s is not None and (not learnt or learnt[-1] != b.ready_t_s):
            learnt.append(b.ready_t_s)

    engine = Engine(
        decision,
        models,
        on_eval,
        batch=REPLAY_BATCH,
        live_detect=False,
        calibration=calibration,
        in_flight_baseline=baseline,
        in_flight_picker=models.in_flight,
        noisy_models=noisy_models(""),
    )
    asyncio.run(run_replay(path, engine, summary, None, asyncio.Event()))
    return summary, evals, engine, learnt


def _baseline_text(engine: Engine, learnt: list[float]) -> str:
    """Where each flight of the log learnt its baseline (a log may hold several flights)."""
    b = engine.baseline
    if b is None:
        return "off"
    parts = [f"learnt at {t:.1f} s" for t in learnt]
    if b.abandoned_flights:
        parts.append(f"abandoned on {b.abandoned_flights} flight(s)")
    ref = "against the calibration" if b.referenced else "no reference"
    return (", ".join(parts) or "never learnt") + f" ({ref})"


def outcome(
    logs_dir: Path,
    vehicle: Vehicle,
    rl: RealLog,
    models_dir: Path,
    decision: DecisionConfig,
    baseline: BaselineConfig | None = None,
) -> Outcome:
    cal, cal_text = vehicle_calibration(logs_dir, vehicle, rl)
    out = Outcome(rl, cal_text)
    try:
        summary, evals, engine, learnt = judge(
            logs_dir / rl.name, cal, models_dir, decision, baseline or BaselineConfig()
        )
    except FdiError as exc:
        out.error = str(exc)
        return out
    out.model, out.duration_s = summary.model, summary.duration_s
    out.valid, out.evaluations = summary.valid, summary.evaluations
    if summary.domain_error:
        out.unknown_why = summary.domain_error
    elif summary.reasons:
        out.unknown_why = ", ".join(f"{w} ({n})" for w, n in summary.reasons.most_common(2))
    out.alerts = [(a.t_s, a.rotor, a.new.level, a.severity) for a in summary.alerts]
    out.peak = list(summary.peak)
    sev = np.array([ev.severity for ev in evals if ev.severity is not None], dtype=np.float64)
    out.median = [float(v) for v in np.median(sev, axis=0)] if sev.size else []
    out.baseline = _baseline_text(engine, learnt)
    return out


def _pct(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:.1f}"


def _said(o: Outcome) -> str:
    if o.error:
        return f"error: {o.error}"
    if o.valid == 0:
        return f"UNKNOWN for the whole flight: {o.unknown_why}"
    first = o.first_alert
    if first is None:
        head = "no alert"
    else:
        t, rotor, level, sev = first
        head = f"**M{rotor} {level}** at {t:.1f} s ({_pct(sev)} %)"
        later = sorted({f"M{r}" for _, r, lv, _ in o.alerts if lv != "healthy"} - {f"M{rotor}"})
        if later:
            head += f"; also {', '.join(later)}"
    return head


def _row(o: Outcome) -> str:
    name = o.log.name.removesuffix(".bin")
    if o.valid == 0:
        return f"| {name} | {o.log.truth} | {o.calibration} | - | {_said(o)} | - | - |"
    peaks = " / ".join(f"{_pct(s)}" for s, _ in o.peak)
    med = " / ".join(_pct(v) for v in o.median)
    share = f"{100 * o.valid / max(o.evaluations, 1):.0f} %"
    return (
        f"| {name} | {o.log.truth} | {o.calibration} | {o.baseline}; {share} of states valid | "
        f"{_said(o)} | {med} | {peaks} |"
    )


def verdict(o: Outcome) -> str:
    """Whether the target for this log is met: healthy flights no alert; a named motor named."""
    alerted = {r for _, r, lv, _ in o.alerts if lv != "healthy"}
    if o.error or o.valid == 0:
        return "UNKNOWN"
    if o.log.healthy or o.log.faulty_motor == 0:
        return "no alert" if not alerted else f"alert on {sorted(alerted)}"
    if o.log.faulty_motor in alerted:
        return f"M{o.log.faulty_motor} named"
    return f"M{o.log.faulty_motor} not named"


HEADER = (
    "| log | truth (SOURCES.md) | calibration (same vehicle, other healthy flights) | "
    "in-flight baseline | monitor said (first alert) | median severity M1/M2/M3/M4 % | "
    "peak severity M1/M2/M3/M4 % |\n|---|---|---|---|---|---|---|"
)


def render(outcomes: dict[str, list[Outcome]], models_dir: Path) -> str:
    lines = [
        "## Real vehicles",
        "",
        "Regenerate: `python -m training.realflights` (or `bash training/protocols.sh "
        "realflights`). Every real vehicle's log in `../shared/data/real_logs` replayed by the "
        f"daemon's engine with the models of `{models_dir.name}/` and the daemon's default "
        "decision rule (with the alert levels of the model's card) and in-flight baseline. A flight is calibrated from its vehicle's "
        "healthy flights other than itself (never from the flight judged); a vehicle with no "
        "other healthy flight is judged without a calibration. Severities are percent of "
        "blade span; times are seconds of log time.",
        "",
    ]
    for v in VEHICLES:
        lines += [f"### {v.title}", "", HEADER]
        lines += [_row(o) for o in outcomes[v.key]]
        met = [f"{o.log.name.removesuffix('.bin')}: {verdict(o)}" for o in outcomes[v.key]]
        lines += ["", "Against the targets: " + "; ".join(met) + ".", ""]
        plain = outcomes.get(f"{v.key}{CAL_ONLY}")
        if plain:
            lines += [
                "The same flights with the in-flight baseline off (`--no-in-flight-baseline`: "
                "the calibration alone, the model before the baseline throughout):",
                "",
                HEADER,
                *[_row(o) for o in plain],
                "",
                "Against the targets: "
                + "; ".join(f"{o.log.name.removesuffix('.bin')}: {verdict(o)}" for o in plain)
                + ".",
                "",
            ]
    return "\n".join(lines) + "\n"


def run(logs_dir: Path, models_dir: Path) -> dict[str, list[Outcome]]:
    decision = DecisionConfig()
    out: dict[str, list[Outcome]] = {}
    off = BaselineConfig(motor_outputs=False)
    for v in VEHICLES:
        out[v.key] = [outcome(logs_dir, v, rl, models_dir, decision) for rl in v.logs]
        if any(lg.healthy for lg in v.logs):  # a vehicle with a calibration: it alone too
            out[v.key + CAL_ONLY] = [
                outcome(logs_dir, v, rl, models_dir, decision, off) for rl in v.logs
            ]
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.realflights", description=__doc__)
    p.add_argument("--logs", type=Path, default=DEFAULT_LOGS)
    p.add_argument("--models", type=Path, default=PROJECT_MODELS)
    p.add_argument("--out", type=Path, default=Path("docs/real-flights.md"))
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if not args.logs.is_dir():
        print(f"no real logs at {args.logs}", file=sys.stderr)
        return 2
    text = render(run(args.logs.resolve(), args.models), args.models)
    text = text.replace(str(args.models.resolve()), args.models.name)  # no machine's paths
    write_section(args.out, text)
    print(text)
    return 0


BEGIN, END = "<!-- real-vehicles: begin -->", "<!-- real-vehicles: end -->"


def write_section(path: Path, text: str) -> None:
    """Write ``text`` between the real-vehicle markers of ``path``, keeping the rest of the file
    (the SITL logs' sections); a file without them gets them at its end."""
    section = f"{BEGIN}\n{text}{END}\n"
    old = path.read_text() if path.is_file() else ""
    if BEGIN in old and END in old:
        head, rest = old.split(BEGIN, 1)
        new = head + section + rest.split(END, 1)[1].lstrip("\n")
    else:
        new = (old.rstrip("\n") + "\n\n" if old else "") + section
    path.write_text(new)


if __name__ == "__main__":
    raise SystemExit(main())
