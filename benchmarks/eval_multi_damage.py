"""Several damaged rotors at once: what a shipped damage model publishes, flight by flight, as the
daemon replays each log (``fdi-monitor --connect LOG --output JSONL``).

    .venv/bin/python benchmarks/eval_multi_damage.py DIR [--model models/hexa-x-rpm.onnx]
        [--several models/hexa-x-rpm-several.onnx] [--calibration FILE] [--jobs 2] [--out FILE.json]

``--several FILE``: the daemon runs FILE beside the model, for several damaged rotors
(``model.several_path``, ``monitor.model.several``); without it the model judges alone.
``--in-flight FILE``: a motor-output model's model for after the in-flight baseline
(``model.in_flight_path``: the daemon's motor-output pair, ``models/hexa-x-pwm-inflight.onnx``
beside ``models/hexa-x-pwm.onnx``); a log with ESC rpm is then read from its motor outputs.

For every flight of DIR (``fdi-sitl generate`` logs and labels, tip loss from the start): the
published estimates (1 s average) of every valid state after the window has filled, against the
label. Figures: per rotor, the share of states within 1 point of the true severity; all rotors
within 1 point at once; every rotor damaged by 5 % or more named (SUSPECT or FAULT) in the flight's
last state and at any time; a rotor below 2 % named (a false naming), and how often a rotor
below 2 % becomes named per hour of log (``false_namings_per_hour``); the states judged, and
those out of the model's noise domain (``monitor.model.noise``). ``--noise-margin 0`` turns that
check off (``plausibility.noise_margin``). ``--noisy-models DIR`` (``model.noisy_models_dir``):
a flight out of that domain is judged by the models of DIR (``models/realistic``: the daemon's
default for the shipped models); without it such a flight reads UNKNOWN.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from monitor.daemon.replay import EXIT_NOTHING_JUDGED
from monitor.model.noise import RATE_NOISE_REASON, ROTOR_NOISE_REASON

ROOT = Path(__file__).resolve().parents[1]
BIN = ROOT / ".venv" / "bin"
NAMED = ("SUSPECT", "FAULT")


def replay(
    log: Path,
    model: Path,
    calibration: Path | None,
    work: Path,
    several: Path | None = None,
    in_flight: Path | None = None,
    noise_margin: float | None = None,
    noisy_models: Path | None = None,
) -> list[dict[str, Any]]:
    out = work / f"{log.parent.name}-{log.stem}.jsonl"
    cmd = [
        str(BIN / "fdi-monitor"),
        "--connect",
        str(log),
        "--model",
        str(model),
        "--output",
        str(out),
    ]
    if calibration is not None:
        cmd += ["--calibration", str(calibration)]
    env = os.environ | {"FDI_MODEL_SEVERAL_PATH": str(several) if several else "off"}
    if in_flight is not None:
        env["FDI_MODEL_IN_FLIGHT_PATH"] = str(in_flight)
    if noise_margin is not None:
        env["FDI_PLAUSIBILITY_NOISE_MARGIN"] = str(noise_margin)
    env["FDI_MODEL_NOISY_MODELS_DIR"] = str(noisy_models) if noisy_models else "off"
    proc = subprocess.run(cmd, capture_output=True, timeout=600, cwd=ROOT, env=env)
    if proc.returncode not in (0, EXIT_NOTHING_JUDGED):  # 3: every state UNKNOWN, still written
        raise subprocess.CalledProcessError(proc.returncode, cmd, proc.stdout, proc.stderr)
    return [json.loads(line) for line in out.read_text().splitlines()]


def judge(log: Path, states: list[dict[str, Any]]) -> dict[str, Any]:
    label = json.loads(log.with_suffix(".json").read_text())
    true = np.zeros(label["rotor_count"])
    for f in label["faults"]:
        if f["kind"] == "tip_loss":
            true[f["rotor"] - 1] = f["severity"]
    valid = [s for s in states if s["severity"] is not None]
    span_s = states[-1]["t_s"] - states[0]["t_s"] if states else 0.0
    noisy = sum(
        s["severity"] is None
        and (s["reason"] or "").startswith((ROTOR_NOISE_REASON, RATE_NOISE_REASON))
        for s in states
    )
    if not valid:
        return {
            "log": log.name,
            "states": len(states),
            "valid": 0,
            "noisy": noisy,
            "span_s": span_s,
            "false_namings": 0,  # no state judged: no rotor ever named
        }
    est = np.array([s["severity"] for s in valid])
    # every state's named rotors (an UNKNOWN state keeps them as they were), and the valid ones
    seq = np.array([[r in NAMED for r in s["rotor_states"]] for s in states])
    named = seq[[s["severity"] is not None for s in states]]
    within = np.abs(est - true) <= 0.01
    big, small = true >= 0.05, true < 0.02
    # a rotor below 2 % becoming named, state by state through every state
    rises = int((seq[1:, small] & ~seq[:-1, small]).sum()) if len(seq) > 1 else 0
    return {
        "log": log.name,
        "states": len(states),
        "valid": len(valid),
        "noisy": noisy,
        "span_s": span_s,
        "false_namings": rises,
        "true_pct": [round(100 * x, 2) for x in true],
        "final_pct": [round(100 * x, 2) for x in est[-1]],
        "per_rotor_within_1pt": within.mean(axis=0).tolist(),
        "all_within_1pt": float(within.all(axis=1).mean()),
        "damaged_5pct": int(big.sum()),
        "all_damaged_named_final": bool(named[-1][big].all()) if big.any() else None,
        "all_damaged_named_ever": bool(named[:, big].any(axis=0).all()) if big.any() else None,
        "damaged_named_final": int(named[-1][big].sum()),
        "healthy_named_ever": int(named[:, small].any(axis=0).sum()),
    }


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if r["valid"]]
    per_rotor = np.array([r["per_rotor_within_1pt"] for r in ok])
    w = np.array([r["valid"] for r in ok], float)
    with_big = [r for r in ok if r["damaged_5pct"]]
    states = sum(r["states"] for r in rows)
    hours = sum(r["span_s"] for r in rows) / 3600.0
    return {
        "flights": len(ok),
        "flights_with_no_state_judged": len(rows) - len(ok),
        "states_judged_pct": round(100 * sum(r["valid"] for r in rows) / max(states, 1), 1),
        "states_out_of_the_noise_domain_pct": round(
            100 * sum(r["noisy"] for r in rows) / max(states, 1), 1
        ),
        "hours": round(hours, 3),
        "false_namings_per_hour": round(sum(r["false_namings"] for r in rows) / hours, 1)
        if hours > 0
        else None,
        "per_rotor_within_1pt_pct": [round(100 * x, 1) for x in (per_rotor.T @ w) / w.sum()],
        "all_rotors_within_1pt_pct": round(
            100 * float(np.dot([r["all_within_1pt"] for r in ok], w) / w.sum()), 1
        ),
        "flights_with_a_rotor_at_5pct": len(with_big),
        "every_damaged_rotor_named_final_pct": round(
            100 * np.mean([r["all_damaged_named_final"] for r in with_big]), 1
        )
        if with_big
        else None,
        "every_damaged_rotor_named_ever_pct": round(
            100 * np.mean([r["all_damaged_named_ever"] for r in with_big]), 1
        )
        if with_big
        else None,
        "damaged_rotors_named_final": f"{sum(r['damaged_named_final'] for r in with_big)} / {sum(r['damaged_5pct'] for r in with_big)}",
        "flights_naming_a_rotor_below_2pct": sum(r["healthy_named_ever"] > 0 for r in ok),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--model", type=Path, default=ROOT / "models" / "hexa-x-rpm.onnx")
    ap.add_argument("--several", type=Path, default=None, help="a model for several rotors")
    ap.add_argument("--in-flight", type=Path, default=None, help="the model for after the baseline")
    ap.add_argument("--calibration", type=Path, default=None)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--noise-margin", type=float, default=None, help="plausibility.noise_margin (0: off)"
    )
    ap.add_argument(
        "--noisy-models", type=Path, default=None, help="model.noisy_models_dir (default: off)"
    )
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    logs = sorted(args.data.glob("flight_*.bin"))
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.jobs) as pool:
        states = list(
            pool.map(
                lambda p: replay(
                    p,
                    args.model,
                    args.calibration,
                    Path(tmp),
                    args.several,
                    args.in_flight,
                    args.noise_margin,
                    args.noisy_models,
                ),
                logs,
            )
        )
    rows = [judge(p, s) for p, s in zip(logs, states, strict=True)]
    res = {
        "data": str(args.data),
        "model": str(args.model),
        "several": None if args.several is None else str(args.several),
        "in_flight": None if args.in_flight is None else str(args.in_flight),
        "calibration": None if args.calibration is None else str(args.calibration),
        "noise_margin": args.noise_margin,
        "noisy_models": None if args.noisy_models is None else str(args.noisy_models),
        "summary": summarise(rows),
        "flights": rows,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res["summary"], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
