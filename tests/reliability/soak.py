"""Soak: many simulated flight-hours replayed through one engine, and the live daemon on an
accelerated vehicle: memory (RSS) growth, latency drift and counters.

``replay_soak(hours)``: the committed fault fixture (40 s) replayed again and again through one
``Daemon`` engine, in both paths (the batch path of ``--speed max`` and the streaming path), RSS
sampled after each pass. ``live_soak(vehicle_s, speed)``: ``fdi-monitor`` against a
``FakeVehicle`` at ``speed`` x real time, NAMED_VALUE_FLOAT latency (vehicle send -> receive,
wall clock), the monitor's CPU time per vehicle second and its RSS over the run. Drift is judged
in CPU time: wall time and latency also count the time a loaded machine gives to others. ``python tests/reliability/soak.py --hours 24
--live-s 3600`` is the long form (docs/reliability.md); tests/reliability/test_soak.py the short.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import io
import json
import logging
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
for p in (ROOT, ROOT / "tests" / "monitor"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from prometheus_client import CollectorRegistry  # noqa: E402

from monitor.daemon.config import cli_overrides, load_config  # noqa: E402
from monitor.daemon.engine import Engine  # noqa: E402
from monitor.daemon.live import Daemon  # noqa: E402
from monitor.daemon.replay import REPLAY_BATCH, Summary, emitter, open_replay, run_replay  # noqa: E402
from monitor.daemon.sdnotify import Notifier  # noqa: E402
from monitor.logs.logdata import Sample  # noqa: E402

FAULT_LOG = ROOT / "tests" / "fixtures" / "daemon" / "hover_r4_tip15_at15s.bin"
LOG_S = 40.0


def rss_mb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def cpu_s(pid: int | str = "self") -> float:
    """The process's user + system CPU seconds (all its threads): a cost that, unlike wall
    time, a loaded machine does not inflate, so drift is measured in it."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def replay_soak(hours: float, models_dir: Path, speed: str = "max") -> dict[str, object]:
    """``hours`` of flights replayed by one process. ``--speed max`` (batch): the fixture
    replayed again and again, a fresh engine each time with the models opened once, as a
    fleet's logs would be. Streaming:
    one engine fed the fixture's samples again and again with time going on (each flight 2 s
    after the last), a single stream of ``hours``: the live daemon's code path and state."""
    passes = max(1, round(hours * 3600 / LOG_S))
    rss: list[float] = []
    walls: list[float] = []
    cpus: list[float] = []
    evals = valid = alerts = 0
    logging.disable(logging.WARNING)
    try:
        d = _daemon(models_dir, speed)
        summary = Summary(str(FAULT_LOG), 6)
        samples = None
        for k in range(passes):
            t0, c0 = time.perf_counter(), time.process_time()
            if speed == "max":  # a fresh engine, the models opened once (as a fleet worker)
                summary = Summary(str(FAULT_LOG), 6)
                d.engine = Engine(
                    d.cfg.decision,
                    d.models,
                    emitter(summary, None),
                    batch=REPLAY_BATCH,
                    stale_s=d.cfg.link.stale_s,
                    live_detect=False,
                    plausibility=d.cfg.plausibility,
                )
                asyncio.run(run_replay(FAULT_LOG, d.engine, summary, None, asyncio.Event()))
                evals, valid = evals + summary.evaluations, valid + summary.valid
                alerts += len(summary.alerts)
            else:
                if samples is None:
                    d.engine.on_eval = emitter(summary, None)
                    samples = list(open_replay(FAULT_LOG, d.engine))
                shift = k * (LOG_S + 2.0)
                for smp in samples:
                    d.engine.push(Sample(smp.stream, smp.t_s + shift, smp.values))
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            if k % max(1, passes // 50) == 0 or k == passes - 1:
                gc.collect()
                rss.append(rss_mb())
        if speed != "max":
            d.engine.flush()
            evals, valid, alerts = summary.evaluations, summary.valid, len(summary.alerts)
    finally:
        logging.disable(logging.NOTSET)
    warm = rss[min(len(rss) - 1, max(1, len(rss) // 10))]
    q = max(1, len(walls) // 4)
    return {
        "path": "batch" if speed == "max" else "streaming",
        "log_hours": round(passes * LOG_S / 3600, 2),
        "passes": passes,
        "rss_start_mb": round(rss[0], 1),
        "rss_warm_mb": round(warm, 1),
        "rss_end_mb": round(rss[-1], 1),
        "rss_growth_after_warmup_mb": round(rss[-1] - warm, 2),
        "pass_s_first_quarter": round(statistics.median(walls[:q]), 4),
        "pass_s_last_quarter": round(statistics.median(walls[-q:]), 4),
        "pass_cpu_s_first_quarter": round(statistics.median(cpus[:q]), 4),
        "pass_cpu_s_last_quarter": round(statistics.median(cpus[-q:]), 4),
        "evaluations": evals,
        "valid": valid,
        "alerts": alerts,
        "engine_evaluations": d.engine.stats.evaluations,
        "engine_valid": d.engine.stats.valid,
        "engine_unknown": d.engine.stats.unknown,
    }


def _daemon(models_dir: Path, speed: str) -> Daemon:
    pairs = {"link.url": str(FAULT_LOG), "model.models_dir": str(models_dir), "replay.speed": speed}
    cfg = load_config(None, environ={}, cli=cli_overrides(pairs))
    return Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=io.StringIO())


def live_soak(vehicle_s: float, speed: float, model: Path) -> dict[str, object]:
    from daemon_helpers import FakeVehicle, free_udp_port, start_monitor, stop_process, wait_ready

    port = free_udp_port()
    p = start_monitor(["--connect", f"udpin:127.0.0.1:{port}", "--model", str(model)])
    wait_ready(p)
    v = FakeVehicle(
        port, speed=speed, duration_s=vehicle_s, fault_rotor=2, fault_onset_s=vehicle_s / 2
    ).start()
    rss: list[tuple[float, float]] = []
    cpu: list[tuple[float, float]] = []  # (vehicle s, monitor CPU s)
    t0 = time.perf_counter()
    while not v.done:
        rss.append((v.t_s, rss_mb(p.pid)))
        cpu.append((v.t_s, cpu_s(p.pid)))
        v.join(max(0.5, vehicle_s / speed / 40))
    rc, out, err, _ = stop_process(p)
    v.stop()
    wall = time.perf_counter() - t0
    lat = [
        (now - v.send_times[ms]) * 1000
        for now, ms, name in v.got.named_rx
        if name == "FDI_MAX" and ms in v.send_times
    ]
    q = max(1, len(lat) // 4)
    warm = [r for t, r in rss if t >= vehicle_s * 0.1] or [rss[-1][1]]
    return {
        "vehicle_s": vehicle_s,
        "speed": speed,
        "wall_s": round(wall, 1),
        "rc": rc,
        "rss_warm_mb": round(warm[0], 1),
        "rss_end_mb": round(rss[-1][1], 1),
        "rss_growth_after_warmup_mb": round(rss[-1][1] - warm[0], 2),
        "latency_ms_first_quarter": round(statistics.median(lat[:q]), 2) if lat else None,
        "latency_ms_last_quarter": round(statistics.median(lat[-q:]), 2) if lat else None,
        "cpu_ms_per_vehicle_s_first_quarter": _cpu_rate(cpu, 0.0, vehicle_s / 4),
        "cpu_ms_per_vehicle_s_last_quarter": _cpu_rate(cpu, vehicle_s * 3 / 4, vehicle_s),
        "named_values": len(v.got.named),
        "alert_texts": sum("FDI: rotor" in t[2] for t in v.got.texts),
        "messages_sent_by_vehicle": v.sent,
        "summary_tail": out.strip().splitlines()[-6:],
    }


def _cpu_rate(cpu: list[tuple[float, float]], t0: float, t1: float) -> float | None:
    """The monitor's CPU milliseconds per vehicle second between the samples nearest ``t0`` and
    ``t1`` (None where they coincide)."""
    a = min(cpu, key=lambda c: abs(c[0] - t0))
    b = min(cpu, key=lambda c: abs(c[0] - t1))
    return round((b[1] - a[1]) * 1000 / (b[0] - a[0]), 2) if b[0] > a[0] else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=24.0, help="flight-hours replayed per path")
    ap.add_argument("--live-s", type=float, default=3600.0, help="vehicle seconds flown live")
    ap.add_argument("--speed", type=float, default=20.0, help="live: times real time")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "soak.json")
    ap.add_argument("--parts", nargs="+", default=["live", "replay_batch", "replay_streaming"])
    args = ap.parse_args(argv)
    from training.fixtures import make_test_model

    tmp = Path("/tmp") / f"fdi-soak-{int(time.time())}"
    tmp.mkdir(parents=True, exist_ok=True)
    make_test_model(tmp / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    results: dict[str, object] = {}
    runs = {
        "live": lambda: live_soak(args.live_s, args.speed, tmp / "hexa-x-rpm.onnx"),
        "replay_batch": lambda: replay_soak(args.hours, tmp, "max"),
        "replay_streaming": lambda: replay_soak(args.hours, tmp, "100000"),
    }
    if args.out.exists() and args.parts != list(runs):  # keep the parts not run this time
        results.update(json.loads(args.out.read_text()))
    for name in args.parts:  # written after each part: a long run may be cut short
        run = runs[name]
        results[name] = run()
        args.out.write_text(json.dumps(results, indent=2) + "\n")
        print(json.dumps({name: results[name]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
