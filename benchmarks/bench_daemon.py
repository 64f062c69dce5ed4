"""The daemon's cost and speed, in one run (JSON).

1. Live: ``fdi-monitor`` (a subprocess) monitors a 10 Hz hexacopter stream over UDP on 127.0.0.1
   (``tests/monitor/daemon_helpers.FakeVehicle`` at real time) for ``--live-s`` seconds. CPU share
   of one core (utime + stime from /proc over the steady part, after the window has filled), RSS
   (VmRSS at the end, VmHWM peak). NAMED_VALUE_FLOAT is asked at 10 Hz here so that every state
   causes one: the latency is from the vehicle sending the message that completes a state to the
   vehicle receiving the NAMED_VALUE_FLOAT that state causes (p50, p99), both ends on one clock.
2. Replay: a 30-minute simulated flight (``fdi-sitl generate``, cached under bench_results/), replayed
   with ``--speed max``; speed in multiples of real time (log duration / wall time of the replay,
   model load and log reading included).

Model: the shipped ``models/hexa-x-rpm.onnx`` when present, else the tiny test model (said in the
JSON; ``--model`` for another one, e.g. a baseline to compare with in the same session). Targets:
CPU <= 2 % of a core, RSS <= 150 MB, p99 <= 10 ms, replay >= 500x real time.

    .venv/bin/python benchmarks/bench_daemon.py [--live-s 60] [--out FILE.json] [--model M.onnx]
        [--no-replay]
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "monitor"))

from daemon_helpers import FakeVehicle, free_udp_port, start_monitor, stop_process  # noqa: E402
from prometheus_client import CollectorRegistry  # noqa: E402

from monitor.daemon.config import cli_overrides, load_config  # noqa: E402
from monitor.daemon.live import Daemon  # noqa: E402
from monitor.daemon.sdnotify import Notifier  # noqa: E402

DEFAULT_OUT = ROOT / "benchmarks" / "results" / "bench_daemon.json"
CACHE = ROOT / "bench_results" / "daemon_30min"
SHIPPED = ROOT / "models" / "hexa-x-rpm.onnx"
TARGETS = {"cpu_percent": 2.0, "rss_mb": 150.0, "latency_p99_ms": 10.0, "replay_x_realtime": 500.0}
TICK_S = os.sysconf("SC_CLK_TCK")


def _model(tmp: Path) -> tuple[Path, str]:
    if SHIPPED.exists():
        return SHIPPED, "shipped models/hexa-x-rpm.onnx"
    from training.fixtures import make_test_model

    return make_test_model(tmp / "hexa-x-rpm.onnx", bias=-0.03), "tiny test model (no shipped one)"


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK_S  # utime, stime


def _status_kb(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return 0


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100.0 * (len(s) - 1))))]


def bench_live(model: Path, live_s: float) -> dict[str, Any]:
    port = free_udp_port()
    mon = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{port}", "--model", str(model)],
        env={"FDI_OUTPUT_NAMED_VALUE_HZ": "10", "OMP_NUM_THREADS": "1"},
    )
    time.sleep(1.0)
    v = FakeVehicle(port, speed=1.0, duration_s=live_s).start()
    steady_from = 12.0  # window full (10 s) plus margin
    while v.t_s < steady_from and not v.done:
        time.sleep(0.1)
    cpu0, wall0 = _cpu_s(mon.pid), time.perf_counter()
    v.join(live_s + 30.0)
    cpu1, wall1 = _cpu_s(mon.pid), time.perf_counter()
    rss_kb, hwm_kb = _status_kb(mon.pid, "VmRSS"), _status_kb(mon.pid, "VmHWM")
    rc, _, err, _ = stop_process(mon)
    v.stop()
    if rc != 0:
        raise RuntimeError(f"fdi-monitor failed: {err[-2000:]}")
    lat_ms = [
        1000.0 * (t_rx - v.send_times[boot_ms])
        for t_rx, boot_ms, name in v.got.named_rx
        if name == "FDI_R1" and boot_ms in v.send_times and boot_ms / 1000.0 > steady_from
    ]
    if not lat_ms:
        raise RuntimeError("no NAMED_VALUE_FLOAT matched a state")
    return {
        "stream_hz": 10.0,
        "seconds_measured": round(wall1 - wall0, 2),
        "cpu_percent_of_one_core": round(100.0 * (cpu1 - cpu0) / (wall1 - wall0), 3),
        "rss_mb": round(rss_kb / 1024.0, 1),
        "rss_peak_mb": round(hwm_kb / 1024.0, 1),
        "latency_ms": {
            "n": len(lat_ms),
            "p50": round(statistics.median(lat_ms), 3),
            "p99": round(_pct(lat_ms, 99.0), 3),
            "max": round(max(lat_ms), 3),
        },
        "messages_sent_by_vehicle": v.sent,
    }


def _thirty_minute_log() -> Path:
    log = CACHE / "flight_00000.bin"
    if not log.exists():
        print("generating a 30-minute simulated flight (once; cached in bench_results/) ...")
        subprocess.run(
            [
                str(ROOT / ".venv" / "bin" / "fdi-sitl"),
                "generate",
                "--out",
                str(CACHE),
                "--flights",
                "1",
                "--seed",
                "3",
                "--duration",
                "1800",
                "--mission",
                "hover",
                "--faults",
                "none",
                "--wind",
                "light",
                "--no-progress",
            ],
            check=True,
        )
    return log


def bench_replay(model: Path, tmp: Path) -> dict[str, Any]:
    log = _thirty_minute_log()
    out = tmp / "replay.jsonl"
    pairs = {"link.url": str(log), "model.path": str(model), "output.jsonl": str(out)}
    cfg = load_config(None, environ={}, cli=cli_overrides(pairs))
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=io.StringIO())
    t0 = time.perf_counter()
    asyncio.run(d.run())
    wall = time.perf_counter() - t0
    return {
        "log_s": round(d.summary.duration_s, 1),
        "wall_s": round(wall, 3),
        "x_realtime": round(d.summary.duration_s / wall, 1),
        "evaluations": d.summary.evaluations,
        "valid": d.summary.valid,
        "alerts": len(d.summary.alerts),
        "log_mb": round(log.stat().st_size / 2**20, 1),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--live-s", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--model", type=Path, help="another model (a baseline), not the shipped one")
    ap.add_argument(
        "--no-replay",
        action="store_true",
        help="live part only (the 30-minute flight takes minutes to simulate)",
    )
    args = ap.parse_args()
    tmp = ROOT / "bench_results" / "daemon_tmp"
    tmp.mkdir(parents=True, exist_ok=True)
    model, model_note = (args.model, str(args.model)) if args.model else _model(tmp)
    live = bench_live(model, args.live_s)
    replay = None if args.no_replay else bench_replay(model, tmp)
    measured = {
        "cpu_percent": live["cpu_percent_of_one_core"],
        "rss_mb": live["rss_peak_mb"],
        "latency_p99_ms": live["latency_ms"]["p99"],
        "replay_x_realtime": replay["x_realtime"] if replay else None,
    }
    met = {
        k: (measured[k] >= t if k == "replay_x_realtime" else measured[k] <= t)
        for k, t in TARGETS.items()
        if measured[k] is not None
    }
    result = {
        "machine": {
            "python": platform.python_version(),
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
        },
        "model": model_note,
        "live": live,
        "replay": replay,
        "targets": TARGETS,
        "measured": measured,
        "met": met,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
