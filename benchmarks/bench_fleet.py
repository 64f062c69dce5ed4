"""Fleet replay speed: logs per second on 2 local Ray workers against the serial loop, in one run.

The same jobs (``monitor.report.fleet.fleet_row``: the report's replay, its HTML page and its
table row, for each log) run one after the other in this process, then on a local Ray of
``--workers`` workers (started before the clock starts; its start time is recorded), in
alternating rounds, best of ``--repeat`` for each. The logs: the real logs in
../shared/data/real_logs (where present) and the committed simulator fixtures, each repeated to
make ``--logs`` jobs. The per-task overhead is the round trip of an empty Ray task.

    .venv/bin/python benchmarks/bench_fleet.py [--logs N] [--workers 2] [--repeat 2] [--out FILE]

Writes JSON (default benchmarks/results/bench_fleet.json). Target: at least 1.8x the serial loop
on 2 workers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
REAL_LOGS = ROOT.parent / "shared" / "data" / "real_logs"
FIXTURES = ROOT / "tests" / "fixtures" / "daemon"
DEFAULT_OUT = ROOT / "benchmarks" / "results" / "bench_fleet.json"
TARGET = 1.8


def source_logs(n: int, work: Path) -> list[Path]:
    """``n`` logs: the real ones and the fixtures (with their labels), copied round-robin."""
    base = sorted(REAL_LOGS.glob("*.bin")) if REAL_LOGS.is_dir() else []
    base += sorted(FIXTURES.glob("*.bin"))
    out = []
    for i in range(n):
        src = base[i % len(base)]
        d = work / f"set{i // len(base)}"
        d.mkdir(parents=True, exist_ok=True)
        dst = d / src.name
        shutil.copy(src, dst)
        if src.with_suffix(".json").is_file():
            shutil.copy(src.with_suffix(".json"), dst.with_suffix(".json"))
        out.append(dst)
    return out


def run(n: int, workers: int, repeat: int) -> dict[str, Any]:
    from monitor.report import onray
    from monitor.report.fleet import FleetJob, fleet_row
    from monitor.report.page import page_names

    work = Path(tempfile.mkdtemp(prefix="bench-fleet-"))
    try:
        logs = source_logs(n, work / "logs")
        jobs = [
            FleetJob(str(p), str(work / "out"), stem)
            for p, stem in zip(logs, page_names(logs), strict=True)
        ]
        fleet_row(jobs[0])  # this process warm too (imports, the model file in the page cache)
        t0 = time.perf_counter()
        onray.start_ray(None, num_cpus=workers)
        ray_start_s = time.perf_counter() - t0
        overhead_s = onray.task_overhead_s(200)
        list(onray.ray_map(fleet_row, jobs[:workers]))  # every worker has imported the monitor
        serial_s, ray_s, errors = [], [], 0
        for _ in range(repeat):
            t0 = time.perf_counter()
            rows = [fleet_row(j) for j in jobs]
            serial_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            outs = list(onray.ray_map(fleet_row, jobs))
            ray_s.append(time.perf_counter() - t0)
            errors = sum(1 for r in rows if r["error"]) + sum(1 for o in outs if not o.ok)
        task_s = [float(r["task_wall_s"]) for r in rows]
        onray.shutdown()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    best_serial, best_ray = min(serial_s), min(ray_s)
    return {
        "logs": n,
        "distinct_logs": len({Path(j.log).name for j in jobs}),
        "workers": workers,
        "repeat": repeat,
        "serial_s": serial_s,
        "ray_s": ray_s,
        "serial_logs_per_s": n / best_serial,
        "ray_logs_per_s": n / best_ray,
        "speedup": best_serial / best_ray,
        "target_speedup": TARGET,
        "meets_target": best_serial / best_ray >= TARGET,
        "ray_start_s": ray_start_s,
        "ray_task_overhead_s": overhead_s,
        "mean_task_s": sum(task_s) / len(task_s),
        "failed_rows": errors,
    }


def _read(path: str) -> str:
    try:
        return Path(path).read_text().strip()
    except OSError:
        return ""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--logs", type=int, default=16)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = p.parse_args()
    res = run(args.logs, args.workers, args.repeat)
    res["machine"] = {
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "load_avg_1m": os.getloadavg()[0],
        # 1: the kernel shares the CPUs between sessions first, so on a machine busy with other
        # sessions this run's workers share one session's part of the CPUs
        "sched_autogroup": _read("/proc/sys/kernel/sched_autogroup_enabled"),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(
        f"{res['logs']} logs: serial {res['serial_logs_per_s']:.2f} logs/s, Ray "
        f"{res['workers']} workers {res['ray_logs_per_s']:.2f} logs/s: {res['speedup']:.2f}x "
        f"(target {TARGET}x); Ray start {res['ray_start_s']:.1f} s, per-task overhead "
        f"{1e3 * res['ray_task_overhead_s']:.2f} ms -> {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
