"""Simulator speed: physics + control steps per second at 1, 100 and 1000 flights, and the wall time
of ``fdi-sitl generate --preset paper-sim`` with its logs written.

    .venv/bin/python benchmarks/bench_sitl.py [--flights 1,100,1000] [--seconds S] [--no-generate]
        [--no-experiment] [--out FILE.json]

A flight-step is one physics step (400 Hz) of one flight with its controllers, sensors, wind and
estimator and the realism effects (``sitl.effects``, on by default), as ``sitl.sim.Simulator.step``
runs it (no trace recording). ``realism_cost`` times the largest batch again without the effects,
in the same run, and paper-sim is timed with and without them. Batched numbers are for one
process; ``two_processes`` runs two processes side by side on this 2-core machine, each with the
largest batch (``two_processes_half_batch``: each with half of it). Rates per wall second and per
CPU second of the process are both given: on a shared machine the second is the one that says
what the code does.

Targets: at least 1,000,000 flight-steps/s batched; paper-sim in 30 s or less
(``paper-experiment``, 156 flights of 60 s, is timed too; it has no target). The
flight-step target is judged twice, and both verdicts are written: ``one_process`` (the best
single-process rate, per wall and per CPU second) and ``two_processes`` (both cores). The load
average is recorded: the machine is shared, so numbers taken under load are low.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "bench_sitl.json"
TARGET_FLIGHT_STEPS = 1_000_000
TARGET_PAPER_SIM_S = 30.0


def steps_per_second(
    flights: int, sim_seconds: float, seed0: int = 0, repeat: int = 3, realism: bool = True
) -> dict[str, float]:
    from sitl.effects import Effects
    from sitl.sim import Simulator
    from sitl.spec import FlightSpec

    effects = Effects() if realism else Effects.none()
    specs = [
        FlightSpec(duration_s=600.0, mission="paper", wind="light", seed=seed0 + i, effects=effects)
        for i in range(flights)
    ]
    sim = Simulator(specs)
    sim.step(int(3.0 * sim.physics_hz))  # airborne, caches warm
    n = max(int(sim_seconds * sim.physics_hz), 1)
    wall = cpu = float("inf")
    for _ in range(repeat):  # best of ``repeat``: the machine is shared
        t0, c0 = time.perf_counter(), time.process_time()
        sim.step(n)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return {
        "flights": flights,
        "realism": realism,
        "steps": n,
        "repeat": repeat,
        "wall_s": round(wall, 4),
        "cpu_s": round(cpu, 4),
        "steps_per_s": round(n / wall, 1),
        "flight_steps_per_s": round(flights * n / wall, 1),
        "flight_steps_per_cpu_s": round(flights * n / cpu, 1),
    }


def _worker(args: tuple[int, float, int]) -> dict[str, float]:
    return steps_per_second(*args)


def two_processes(flights: int, sim_seconds: float) -> dict[str, Any]:
    """Two processes of ``flights`` // 2 flights each, side by side."""
    half = flights // 2
    ctx = mp.get_context("fork")
    t0 = time.perf_counter()
    with ctx.Pool(2) as pool:
        parts = pool.map(_worker, [(half, sim_seconds, 0), (flights - half, sim_seconds, 10_000)])
    wall = time.perf_counter() - t0
    return {
        "flights": flights,
        "flight_steps_per_s": round(sum(p["flight_steps_per_s"] for p in parts), 1),
        "flight_steps_per_cpu_s_each": [p["flight_steps_per_cpu_s"] for p in parts],
        "parts": parts,
        "wall_s_incl_start": round(wall, 3),
    }


def run_preset(name: str, target_s: float | None, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """Wall time of ``fdi-sitl generate --preset NAME`` end to end, logs written."""
    exe = Path(sys.executable).with_name("fdi-sitl")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        proc = subprocess.run(
            [str(exe), "generate", "--preset", name, "--out", tmp, "--seed", "1", *extra],
            capture_output=True,
            text=True,
            timeout=1800,
        )
        wall = time.perf_counter() - t0
        logs = len(list(Path(tmp).glob("*.bin")))
        manifest = Path(tmp) / "manifest.json"
        sim_s = (
            sum(f["duration_s"] for f in json.loads(manifest.read_text())["flights"])
            if manifest.exists()
            else 0.0
        )
    out: dict[str, Any] = {
        "wall_s": round(wall, 2),
        "rc": proc.returncode,
        "logs": logs,
        "simulated_s": sim_s,
    }
    if target_s is not None:
        out["target_s"] = target_s
        out["meets_target"] = proc.returncode == 0 and wall <= target_s
    out["stderr_tail"] = proc.stderr[-400:] if proc.returncode else ""
    return out


def paper_sim() -> dict[str, Any]:
    return run_preset("paper-sim", TARGET_PAPER_SIM_S)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--flights", default="1,100,1000")
    p.add_argument("--seconds", type=float, default=2.0, help="simulated seconds timed per size")
    p.add_argument("--no-generate", action="store_true")
    p.add_argument(
        "--no-experiment", action="store_true", help="skip the paper-experiment preset (~1 min)"
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = p.parse_args(argv)
    sizes = [int(x) for x in a.flights.split(",")]
    result: dict[str, Any] = {
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "load_avg_start": os.getloadavg(),
        },
        "target_flight_steps_per_s": TARGET_FLIGHT_STEPS,
        "batched": [],
    }
    for f in sizes:
        secs = a.seconds if f > 1 else 2 * a.seconds
        r = steps_per_second(f, secs)
        result["batched"].append(r)
        print(
            f"{f:5d} flights: {r['steps_per_s']:9.0f} steps/s  {r['flight_steps_per_s']:11.0f} "
            f"flight-steps/s, {r['flight_steps_per_cpu_s']:11.0f} per CPU second"
        )
    big = max(sizes)
    bare = steps_per_second(big, a.seconds, realism=False)
    with_effects = next(r for r in result["batched"] if r["flights"] == big)
    result["realism_cost"] = {
        "flights": big,
        "flight_steps_per_s_with": with_effects["flight_steps_per_s"],
        "flight_steps_per_s_without": bare["flight_steps_per_s"],
        "flight_steps_per_cpu_s_with": with_effects["flight_steps_per_cpu_s"],
        "flight_steps_per_cpu_s_without": bare["flight_steps_per_cpu_s"],
        "cpu_time_ratio": round(
            bare["flight_steps_per_cpu_s"] / with_effects["flight_steps_per_cpu_s"], 3
        ),
    }
    print(f"realism effects cost: CPU time x{result['realism_cost']['cpu_time_ratio']}")
    # both cores, each process at the batch of the one-process figure; and the same flights
    # shared out (half the batch each: the fixed cost of a step weighs twice as much)
    result["two_processes"] = two_processes(2 * big, a.seconds)
    result["two_processes_half_batch"] = two_processes(big, a.seconds)
    best = max(
        [r["flight_steps_per_s"] for r in result["batched"]]
        + [result["two_processes"]["flight_steps_per_s"]]
    )
    result["best_flight_steps_per_s"] = best
    result["best_flight_steps_per_cpu_s"] = max(
        r["flight_steps_per_cpu_s"] for r in result["batched"]
    )
    one = max(result["batched"], key=lambda r: r["flight_steps_per_s"])
    result["one_process"] = {
        "flights": one["flights"],
        "flight_steps_per_s": one["flight_steps_per_s"],
        "flight_steps_per_cpu_s": one["flight_steps_per_cpu_s"],
        "meets_target": one["flight_steps_per_s"] >= TARGET_FLIGHT_STEPS,
        "meets_target_per_cpu_s": one["flight_steps_per_cpu_s"] >= TARGET_FLIGHT_STEPS,
    }
    result["two_processes"]["meets_target"] = (
        result["two_processes"]["flight_steps_per_s"] >= TARGET_FLIGHT_STEPS
    )
    result["meets_target"] = best >= TARGET_FLIGHT_STEPS  # with either: see the two verdicts
    for name in ("one_process", "two_processes"):
        r = result[name]
        verdict = "meets" if r["meets_target"] else "misses"
        print(
            f"{name}: {r['flight_steps_per_s']:.0f} flight-steps/s, {verdict} the target "
            f"of {TARGET_FLIGHT_STEPS}"
        )
    try:
        import sitl.generate  # noqa: F401

        has_generate = True
    except ImportError:
        has_generate = False
    if has_generate and not a.no_generate:
        result["paper_sim"] = paper_sim()
        print(f"paper-sim: {result['paper_sim']['wall_s']} s (rc {result['paper_sim']['rc']})")
        result["paper_sim_without_realism"] = run_preset(
            "paper-sim", None, ("--realism-off", "all")
        )
        print(
            f"paper-sim without the realism effects: {result['paper_sim_without_realism']['wall_s']} s"
        )
        if not a.no_experiment:  # no target: it must generate; its time is recorded
            result["paper_experiment"] = run_preset("paper-experiment", None)
            r = result["paper_experiment"]
            print(f"paper-experiment: {r['logs']} logs in {r['wall_s']} s (rc {r['rc']})")
    result["machine"]["load_avg_end"] = os.getloadavg()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
