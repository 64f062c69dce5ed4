"""Mutation fuzzing of the DataFlash reader and the live MAVLink decoder.

Seeds: pieces of the committed simulator fixtures and of the real logs (a log's FMT head with one
stretch of its records), and MAVLink 2 streams of the messages the daemon reads (ESC telemetry,
attitude, positions, outputs, parameters), some with NaN and infinite fields. A mutation program
(``Op`` list: byte flips, truncations, inserted garbage, bogus FMT records, absurd lengths, NaN /
Inf written over float fields, repeated chunks) turns a seed into one input. Each input runs
through the whole reading path (``DataFlashLog`` -> ``decode_log`` -> ``build_timeline``, or
``MavCodec.feed`` -> ``decode_mavlink`` -> ``StreamingPipeline``); the only exceptions allowed are
the monitor's own (``FdiError``: ``LogFormatError``, ``MissingDataError``, ...), each input must
finish within ``BOUND_S`` and the peak of memory it allocates stays under ``memory_bound``.

``tests/reliability/test_fuzz.py`` runs a short seeded set under hypothesis in ``make test``; the
full run is ``python tests/reliability/fuzzing.py --inputs 100000`` (docs/reliability.md).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import random
import signal
import struct
import sys
import time
import tracemalloc
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import ardupilotmega as mav2  # noqa: E402

from monitor.errors import FdiError  # noqa: E402
from monitor.logs.dataflash import DataFlashLog  # noqa: E402
from monitor.logs.decode import MavClock, decode_log, decode_mavlink  # noqa: E402
from monitor.pipeline.frames import FRAMES  # noqa: E402
from monitor.pipeline.timeline import build_timeline  # noqa: E402
from monitor.pipeline.window import StreamingPipeline  # noqa: E402

FIXTURES = ROOT / "tests" / "fixtures" / "daemon"
REAL_LOGS = ROOT.parent / "shared" / "data" / "real_logs"
BOUND_S = 5.0  # per input
HEAD = b"\xa3\x95"
NAN_INF = (
    struct.pack("<f", math.nan),
    struct.pack("<f", math.inf),
    struct.pack("<f", -math.inf),
    struct.pack("<d", math.nan)[:4],
    b"\xff\xff\xff\x7f",
)


@dataclass(frozen=True)
class Op:
    kind: str  # flip, truncate, insert, fmt, length, naninf, repeat, delete
    at: float  # position as a fraction of the input
    value: int  # a byte, a length, a count, a seed


OPS = ("flip", "truncate", "insert", "fmt", "length", "naninf", "repeat", "delete")


def random_program(rng: random.Random) -> list[Op]:
    return [
        Op(rng.choice(OPS), rng.random(), rng.randrange(1 << 16)) for _ in range(rng.randint(1, 6))
    ]


def apply(data: bytes, program: list[Op]) -> bytes:
    buf = bytearray(data)
    for op in program:
        n = len(buf)
        i = min(int(op.at * n), max(n - 1, 0))
        rng = random.Random(op.value)
        if op.kind == "flip" and n:
            for _ in range(1 + op.value % 16):
                j = rng.randrange(n)
                buf[j] ^= 1 << rng.randrange(8)
        elif op.kind == "truncate":
            del buf[i:]
        elif op.kind == "insert":
            buf[i:i] = rng.randbytes(1 + op.value % 512)
        elif op.kind == "fmt":  # a FMT record with a random type id, length, format and name
            fmt = bytes(rng.choice(b"bBhHiIfdnNZqQcCeELMa") for _ in range(rng.randint(0, 20)))
            body = struct.pack(
                "<BB4s16s64s",
                rng.randrange(256),
                rng.randrange(256),
                rng.randbytes(4),
                fmt.ljust(16, b"\0"),
                b",".join(b"F%d" % k for k in range(len(fmt))).ljust(64, b"\0"),
            )
            buf[i:i] = HEAD + b"\x80" + body
        elif op.kind == "length":  # an existing FMT record's length byte set to an absurd value
            j = buf.find(HEAD + b"\x80", i)
            if j >= 0 and j + 4 < n:
                buf[j + 4] = rng.choice((0, 1, 3, 4, 255, rng.randrange(256)))
        elif op.kind == "naninf" and n >= 4:
            for _ in range(1 + op.value % 32):
                j = rng.randrange(max(n - 4, 1))
                buf[j : j + 4] = rng.choice(NAN_INF)
        elif op.kind == "repeat" and n:
            chunk = bytes(buf[i : i + 1 + op.value % 4096])
            buf[i:i] = chunk * (1 + op.value % 3)
        elif op.kind == "delete":
            del buf[i : i + 1 + op.value % 256]
    return bytes(buf)


# -- seeds -------------------------------------------------------------------------------------
def dataflash_seeds(real: bool = True) -> list[bytes]:
    """FMT head plus one stretch of records, from every fixture and (where present) real log."""
    paths = sorted(FIXTURES.glob("*.bin"))
    if real and REAL_LOGS.is_dir():
        paths += sorted(REAL_LOGS.glob("*.bin"))
    seeds = []
    for p in paths:
        data = p.read_bytes()
        head = _fmt_head(data)
        mid = len(data) // 2
        seeds.append(data[:65536])
        seeds.append(head + data[mid : mid + 49152])
    return seeds


def _fmt_head(data: bytes) -> bytes:
    """The bytes up to the last FMT record among the first 4096 records (the log's formats)."""
    end, at = 0, 0
    for _ in range(4096):
        at = data.find(HEAD + b"\x80", at)
        if at < 0:
            break
        end = at + 89
        at += 1
    return data[:end]


def mavlink_seeds(n: int = 8, seed: int = 1) -> list[bytes]:
    rng = random.Random(seed)
    return [_mav_stream(rng, rng.random() < 0.5) for _ in range(n)]


def _mav_stream(rng: random.Random, weird: bool) -> bytes:
    m = mav2.MAVLink(None, 1, 1)
    out = bytearray()

    def f() -> float:
        if weird and rng.random() < 0.1:
            return rng.choice((math.nan, math.inf, -math.inf, 1e38, -1e38))
        return rng.uniform(-1, 1)

    for k in range(20):
        ms = 1000 + 100 * k + (rng.randrange(-3000, 100) if weird and rng.random() < 0.05 else 0)
        ms = max(ms, 0)
        msgs = [
            mav2.MAVLink_heartbeat_message(13, 3, 209, 5, 4, 3),
            mav2.MAVLink_attitude_message(ms, f(), f(), f(), f(), f(), f()),
            mav2.MAVLink_local_position_ned_message(ms, f(), f(), f(), f(), f(), f()),
            mav2.MAVLink_esc_telemetry_1_to_4_message(
                [20] * 4, [1600] * 4, [500] * 4, [0] * 4, [rng.randrange(65536)] * 4, [k] * 4
            ),
            mav2.MAVLink_servo_output_raw_message(
                ms * 1000 % 2**32, 0, *[rng.randrange(65536) for _ in range(16)]
            ),
            mav2.MAVLink_param_value_message(b"FRAME_CLASS", f(), 9, 10, 1),
            mav2.MAVLink_sys_status_message(0, 0, 0, 500, 16000, 1200, 80, 0, 0, 0, 0, 0, 0),
        ]
        for msg in msgs:
            out += msg.pack(m)
    return bytes(out)


# -- targets -----------------------------------------------------------------------------------
def run_dataflash(data: bytes) -> str:
    """The reading path of a .bin; returns how it ended ("ok" or the FdiError's class)."""
    try:
        df = DataFlashLog(data, name="<fuzz>")
        logdata = decode_log(df)
        build_timeline(logdata)
    except FdiError as exc:
        return type(exc).__name__
    return "ok"


def run_mavlink(data: bytes) -> str:
    """The live path: codec -> decode -> the streaming pipeline, in chunks as UDP delivers them."""
    from monitor.daemon.link import MavCodec

    codec, clock = MavCodec(), MavClock()
    pipe = StreamingPipeline(FRAMES["hexa-x"], "rpm")
    rng = random.Random(len(data))
    at = 0
    while at < len(data):
        step = rng.randint(1, 600)
        for msg in codec.feed(data[at : at + step]):
            try:
                for s in decode_mavlink(msg, clock):
                    pipe.push(s)
            except (ValueError, TypeError, KeyError, AttributeError):
                codec.parse_errors += 1  # what the daemon's rx task counts and skips
        at += step
    return "ok"


def memory_bound(data: bytes) -> int:
    """Bytes an input may allocate at its peak: 60 x its size (decoded float64 columns) + 32 MiB."""
    return 60 * len(data) + (32 << 20)


class Hang(Exception):
    pass


def _alarm(_sig: int, _frame: FrameType | None) -> None:
    raise Hang


def check(target: Callable[[bytes], str], data: bytes, measure_memory: bool = True) -> str:
    """Run one input; raises AssertionError on a hang or a memory bound exceeded; anything but an
    FdiError propagates."""
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, BOUND_S)
    if measure_memory:
        tracemalloc.start()
    try:
        outcome = target(data)
        peak = tracemalloc.get_traced_memory()[1] if measure_memory else 0
    except Hang:
        raise AssertionError(f"input of {len(data)} bytes ran past {BOUND_S} s") from None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        if measure_memory:
            tracemalloc.stop()
    assert peak <= memory_bound(data), f"peak {peak} bytes for an input of {len(data)}"
    return outcome


# -- the full run ------------------------------------------------------------------------------
def inputs(seeds: list[bytes], n: int, seed: int) -> Iterator[tuple[int, bytes]]:
    rng = random.Random(seed)
    for k in range(n):
        yield k, apply(rng.choice(seeds), random_program(rng))


def campaign(
    name: str,
    target: Callable[[bytes], str],
    seeds: list[bytes],
    n: int,
    seed: int,
    memory_every: int,
    progress: Callable[[dict[str, object]], None] | None = None,
) -> dict[str, object]:
    outcomes: Counter[str] = Counter()
    failures: list[str] = []
    slowest = 0.0
    t0 = time.perf_counter()
    for k, data in inputs(seeds, n, seed):
        t = time.perf_counter()
        try:
            outcomes[check(target, data, measure_memory=k % memory_every == 0)] += 1
        except Exception as exc:  # a failure of the reader: recorded with the input's index
            failures.append(f"input {k}: {type(exc).__name__}: {exc}"[:300])
        slowest = max(slowest, time.perf_counter() - t)
        if progress is not None and (k + 1) % 5000 == 0 and k + 1 < n:
            progress(_result(name, k + 1, seed, seeds, outcomes, failures, slowest, t0))
    return _result(name, n, seed, seeds, outcomes, failures, slowest, t0)


def _result(
    name: str,
    n: int,
    seed: int,
    seeds: list[bytes],
    outcomes: Counter[str],
    failures: list[str],
    slowest: float,
    t0: float,
) -> dict[str, object]:
    wall = time.perf_counter() - t0
    return {
        "target": name,
        "inputs": n,
        "seed": seed,
        "seeds": len(seeds),
        "outcomes": dict(outcomes.most_common()),
        "failures": len(failures),
        "first_failures": failures[:10],
        "slowest_input_s": round(slowest, 4),
        "mean_input_ms": round(1000 * wall / max(n, 1), 3),
        "wall_s": round(wall, 1),
        "bound_s": BOUND_S,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--inputs", type=int, default=100_000, help="DataFlash inputs")
    ap.add_argument("--mavlink-inputs", type=int, default=100_000, help="MAVLink inputs")
    ap.add_argument("--seed", type=int, default=20261218)
    ap.add_argument("--memory-every", type=int, default=50, help="trace memory every Nth input")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "fuzz.json")
    args = ap.parse_args(argv)
    logging.disable(logging.WARNING)  # every mutated log warns; the outcomes are counted
    args.out.parent.mkdir(parents=True, exist_ok=True)
    results: list[dict[str, object]] = []

    def save(partial: dict[str, object] | None = None) -> None:  # a long run may be cut short
        rows = results + ([{**partial, "partial": True}] if partial else [])
        args.out.write_text(json.dumps(rows, indent=2) + "\n")

    for name, target, seeds, n in (
        ("dataflash", run_dataflash, dataflash_seeds(), args.inputs),
        ("mavlink", run_mavlink, mavlink_seeds(), args.mavlink_inputs),
    ):
        results.append(campaign(name, target, seeds, n, args.seed, args.memory_every, save))
        save()
        print(json.dumps(results[-1]), flush=True)
    return 1 if any(r["failures"] for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
