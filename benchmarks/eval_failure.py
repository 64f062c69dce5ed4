"""Motor-failure detector (``monitor.model.failure``) on simulated flights: detection delay, the
motor named, the kind, and false alarms per hour of healthy flight. An evaluation, not a speed
benchmark (``make bench`` runs ``bench_*.py`` only).

    .venv/bin/python benchmarks/eval_failure.py DIR [DIR ...] [--no-rpm] [--out FILE.json]
    .venv/bin/python benchmarks/eval_failure.py --generate WORK [--hours H] [--frames LIST]
        [--realism-off LIST] [--double-dead | --stuck] [--out FILE.json]

Each DIR holds ``fdi-sitl generate`` logs with their label files. Every log is read as the monitor
reads it (``iter_log_samples``, the logged 10 Hz RCOU, ESC and RATE), through the detector.
``--no-rpm`` drops the ESC telemetry, so the outputs-only rules decide. ``--generate WORK`` first
writes the data sets the figures in ``docs/multi-fault.md`` come from: healthy flights of every
mission in light and strong wind (``--hours`` per frame, default 1), and flights with one dead motor
and with a motor fault of each kind, on quad-X and hexa-X (``--frames``; about 2 minutes per
frame and hour to generate, 2 more to score). ``--realism-off`` is passed to the simulator;
``--double-dead`` writes only flights with two dead motors instead (16 per frame, moderate wind,
onsets 1-3 s apart), ``--stuck`` the held-out stuck sets (quad-X and hexa-X: 24 stuck motors
per frame in moderate wind and the healthy hours, each with seeds of its own, ``STUCK_SEEDS``),
and ``--intermittent`` the held-out intermittent sets (quad-X, hexa-X, octa-X and octa-quad-X:
24 intermittent motors per frame in moderate wind and 24 dead ones in strong wind,
``INTERMITTENT_SEEDS``).

A healthy flight's failure is a false alarm. A fault flight counts as detected when the first
failure named is on a failed rotor after its onset; the delay is from the onset to that sample.
A flight with two or more failed motors also records how long the vehicle flew after the last
of them (``last_loss_to_ground_s``: to the first estimated height below ``GROUND_M``; None
where it flew to the end of the log), the time a detector has to name that motor.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "eval_failure.json"
MOTOR_KINDS = ("dead", "forced", "stuck", "intermittent")
GROUND_M = 0.3  # estimated height above the take-off point at which the vehicle is down


def run_log(path: Path, rpm: bool = True) -> tuple[dict[str, Any], list[Any], float, float | None]:
    """(label, failures in order, flown seconds, seconds from the last failed motor's onset to
    the ground: ``last_loss_to_ground_s``, None with fewer than two or no ground contact) of one
    simulated log."""
    from monitor.logs.readers import iter_log_samples, load_log
    from monitor.model.failure import FailureDetector
    from monitor.pipeline.frames import frame_by_name

    label = json.loads(path.with_suffix(".json").read_text())
    data = load_log(path)
    det = FailureDetector(frame_by_name(label["frame"]), params=data.params)
    found = []
    t_end = 0.0
    for s in iter_log_samples(path):
        t_end = max(t_end, s.t_s)
        if not rpm and s.stream.startswith("esc"):
            continue
        found += det.push(s)
    onsets = [f["onset_s"] for f in label["faults"] if f["kind"] in MOTOR_KINDS]
    to_ground = None
    ekf = data.streams.get("ekf")
    if len(onsets) >= 2 and ekf is not None:
        down = np.flatnonzero((ekf.t_s > max(onsets)) & (-ekf.values["pd"] < GROUND_M))
        if down.size:
            to_ground = round(float(ekf.t_s[down[0]]) - max(onsets), 3)
    return label, found, t_end, to_ground


def judge(label: dict[str, Any], found: list[Any]) -> dict[str, Any]:
    failures = [f for f in label["faults"] if f["kind"] in MOTOR_KINDS]
    onsets = {f["rotor"]: f["onset_s"] for f in failures}
    first = next((f for f in found), None)
    row: dict[str, Any] = {
        "faults": [(f["rotor"], f["kind"], f["onset_s"]) for f in label["faults"]],
        "named": [(f.motor, f.kind, f.t_s, f.rule) for f in found],
    }
    if not label["faults"]:
        row["false_alarm"] = bool(found)
        return row
    if not failures:  # partial loss of effectiveness or blade damage: not a failure
        row["named_failed"] = bool(found)
        return row
    if first is None or first.motor not in onsets or first.t_s < onsets[first.motor] - 0.05:
        row["detected"] = False
        row["wrong_motor"] = first is not None
        return row
    row["detected"] = True
    row["delay_s"] = round(first.t_s - onsets[first.motor], 3)
    truth = {f["rotor"]: f["kind"] for f in failures}
    row["kind_ok"] = first.kind == truth[first.motor]
    last = {f.motor: f.kind for f in found}
    row["final_kind_ok"] = last[first.motor] == truth[first.motor]
    row["all_named"] = set(truth) <= {f.motor for f in found}
    row["healthy_named"] = bool({f.motor for f in found} - set(truth))
    return row


def evaluate(dirs: list[Path], rpm: bool) -> dict[str, Any]:
    rows = []
    healthy_s = 0.0
    for d in dirs:
        for p in sorted(d.glob("flight_*.bin")):
            label, found, t_end, to_ground = run_log(p, rpm)
            row = judge(label, found)
            if sum(f["kind"] in MOTOR_KINDS for f in label["faults"]) >= 2:
                row["last_loss_to_ground_s"] = to_ground
            row.update(
                log=str(p.relative_to(d.parent)),
                frame=label["frame"],
                mission=label["mission"],
                wind=label["wind"]["level"],
            )
            if "false_alarm" in row:
                healthy_s += t_end
            rows.append(row)
    return {"rpm": rpm, "summary": summarise(rows, healthy_s), "flights": rows}


def summarise(rows: list[dict[str, Any]], healthy_s: float) -> dict[str, Any]:
    out: dict[str, Any] = {}
    healthy = [r for r in rows if "false_alarm" in r]
    out["healthy_hours"] = round(healthy_s / 3600, 3)
    out["false_alarm_flights"] = sum(r["false_alarm"] for r in healthy)
    out["false_alarms_per_hour"] = (
        round(out["false_alarm_flights"] / (healthy_s / 3600), 3) if healthy_s else None
    )
    several = [r for r in rows if "last_loss_to_ground_s" in r]
    if several:
        down = np.array(
            [r["last_loss_to_ground_s"] for r in several if r["last_loss_to_ground_s"] is not None]
        )
        out["last_loss_to_ground_s"] = {
            "flights": len(several),
            "still_flying_at_the_end": len(several) - int(down.size),
            **(
                {
                    q: round(float(np.quantile(down, v)), 3)
                    for q, v in (("min", 0), ("p50", 0.5), ("p90", 0.9), ("max", 1.0))
                }
                if down.size
                else {}
            ),
        }
    partial = [r for r in rows if "named_failed" in r]
    out["partial_loss_flights"] = len(partial)
    out["partial_loss_named_failed"] = sum(r["named_failed"] for r in partial)
    for kind in (*MOTOR_KINDS, "all"):
        sel = [r for r in rows if "detected" in r and (kind == "all" or r["faults"][0][1] == kind)]
        if not sel:
            continue
        delays = np.array([r["delay_s"] for r in sel if r["detected"]])
        out[kind] = {
            "flights": len(sel),
            "detected": int(sum(r["detected"] for r in sel)),
            "wrong_motor_first": int(sum(r.get("wrong_motor", False) for r in sel)),
            "kind_ok": int(sum(r.get("kind_ok", False) for r in sel)),
            "final_kind_ok": int(sum(r.get("final_kind_ok", False) for r in sel)),
            "within_0_5_s": int(np.sum(delays <= 0.5)),
            "every_failed_motor_named": int(sum(r.get("all_named", False) for r in sel)),
            "a_healthy_motor_named": int(sum(r.get("healthy_named", False) for r in sel)),
            "delay_s": None
            if delays.size == 0
            else {
                q: round(float(np.quantile(delays, v)), 3)
                for q, v in (("min", 0), ("p50", 0.5), ("p90", 0.9), ("max", 1.0))
            },
        }
    return out


# the held-out stuck sets' seeds per frame: stuck flights, healthy in strong and in light wind
STUCK_SEEDS = {"quad-x": (41, 142, 141), "hexa-x": (43, 144, 143)}
# the held-out intermittent sets' seeds per frame: intermittent motors, dead motors
INTERMITTENT_SEEDS = {
    "quad-x": (45, 47),
    "hexa-x": (46, 48),
    "octa-x": (245, 246),
    "octa-quad-x": (247, 248),
}


def _sets(frame: str, n_healthy: int, which: str = "") -> list[tuple[str, list[str]]]:
    """The data sets of one frame (module doc): folder name and ``fdi-sitl generate`` arguments;
    ``which`` "double-dead", "stuck" or "intermittent" for those sets instead of the default
    ones."""
    one = "--flights 24 --duration 40 --faults single --onset random"

    def healthy(seeds: tuple[int, int]) -> list[tuple[str, list[str]]]:
        return [
            (
                f"healthy_{frame}_{wind}",
                f"--flights {n_healthy} --duration 60 --faults none --wind {wind} --seed {seed}".split(),
            )
            for wind, seed in zip(("strong", "light"), seeds, strict=True)
        ]

    if which == "double-dead":
        two = (
            "--flights 16 --duration 40 --faults double --kind dead --onset random --wind moderate"
        )
        return [(f"double_dead_{frame}", f"{two} --seed 23".split())]
    if which == "stuck":
        if frame not in STUCK_SEEDS:
            raise SystemExit(f"--stuck: held-out stuck sets for {', '.join(STUCK_SEEDS)} only")
        stuck, strong, light = STUCK_SEEDS[frame]
        return [
            *healthy((strong, light)),
            (f"stuck_{frame}", f"{one} --kind stuck --wind moderate --seed {stuck}".split()),
        ]
    if which == "intermittent":
        if frame not in INTERMITTENT_SEEDS:
            raise SystemExit(
                f"--intermittent: held-out sets for {', '.join(INTERMITTENT_SEEDS)} only"
            )
        inter, dead = INTERMITTENT_SEEDS[frame]
        return [
            (
                f"intermittent_{frame}",
                f"{one} --kind intermittent --wind moderate --seed {inter}".split(),
            ),
            (f"dead_{frame}", f"{one} --kind dead --wind strong --seed {dead}".split()),
        ]
    return [
        *healthy((11, 12)),
        (f"dead_{frame}", f"{one} --kind dead --wind strong --seed 21".split()),
        (f"motor_{frame}", f"{one} --kind motor --wind moderate --seed 22".split()),
    ]


def generate(
    work: Path,
    hours: float,
    frames: tuple[str, ...] = ("hexa-x", "quad-x"),
    realism_off: str = "",
    which: str = "",
) -> list[Path]:
    gen = [sys.executable, "-m", "sitl", "generate", "--no-progress", "--jobs", "2"]
    if realism_off:
        gen += ["--realism-off", realism_off]
    n_healthy = max(1, int(round(hours * 60 / 2)))  # 60 s flights, half per wind level
    sets = [
        (name, args, frame) for frame in frames for name, args in _sets(frame, n_healthy, which)
    ]
    out = []
    for name, args, frame in sets:
        d = work / name
        if not (d / "manifest.json").exists():
            cmd = [*gen, "--out", str(d), "--frame", frame, "--mission", "mix", *args]
            subprocess.run(cmd, check=True, cwd=ROOT)
        out.append(d)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="*", type=Path)
    ap.add_argument("--generate", type=Path, default=None, metavar="WORK")
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument(
        "--frames", default="hexa-x,quad-x", help="frames to generate (comma-separated)"
    )
    ap.add_argument("--realism-off", default="", metavar="LIST", help="passed to fdi-sitl generate")
    sets = ap.add_mutually_exclusive_group()
    sets.add_argument(
        "--double-dead",
        action="store_const",
        const="double-dead",
        dest="which",
        help="generate only flights with two dead motors (16 per frame, onsets 1-3 s apart)",
    )
    sets.add_argument(
        "--stuck",
        action="store_const",
        const="stuck",
        dest="which",
        help="generate the held-out stuck sets instead (24 stuck motors per frame, healthy hours)",
    )
    sets.add_argument(
        "--intermittent",
        action="store_const",
        const="intermittent",
        dest="which",
        help="generate the held-out intermittent sets instead (24 intermittent and 24 dead motors "
        "per frame)",
    )
    ap.add_argument("--no-rpm", dest="rpm", action="store_false")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args()
    dirs = list(args.dirs)
    if args.generate is not None:
        frames = tuple(args.frames.split(","))
        dirs += generate(args.generate, args.hours, frames, args.realism_off, args.which or "")
    if not dirs:
        ap.error("give data folders or --generate WORK")
    t0 = time.monotonic()
    res: dict[str, Any] = {"with_rpm": evaluate(dirs, True), "outputs_only": evaluate(dirs, False)}
    if not args.rpm:
        res.pop("with_rpm")
    res["wall_s"] = round(time.monotonic() - t0, 1)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps({k: v["summary"] for k, v in res.items() if isinstance(v, dict)}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
