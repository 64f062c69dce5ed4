"""``fdi-sitl generate``: simulated flights as DataFlash logs with label files, plus a manifest.

    fdi-sitl generate --out DIR --flights N --seed S [--duration SEC] [--frame F] [--mission M]
        [--faults none|single|double|triple|random] [--kind KIND] [--severities 0,0.05,...]
        [--max-severity F]
        [--fault ROTOR:SEVERITY[@ONSET_S]]... [--onset start|random] [--wind LEVEL]
        [--airframes K] [--airframe-seed S] [--cg-spread-mm SD] [--realism-off LIST]
        [--preset NAME] [--jobs J]

Faults: ``none``; ``single``, ``double``, ``triple`` (one, two or three distinct rotors drawn per
flight); ``random`` (every rotor damaged). ``--kind`` is the fault kind (``sitl.faults``):
``tip_loss`` (default), ``loe``, a motor/ESC failure (``dead``, ``forced`` (output held at 1000 us),
``stuck``, ``intermittent``), or ``motor``: a kind drawn per rotor from dead, forced, stuck,
intermittent and loe. The severity of tip_loss and loe comes from ``--severities`` (a choice per
rotor) or, without it, uniformly from 0.01 to ``--max-severity``; a motor/ESC failure has severity 1.
With ``--onset random`` the faults of one flight start apart: the first uniform in 25-65 % of the
flight, each further one 1-3 s after the one before. ``--fault`` (repeatable) fixes the faults of every flight instead. Onsets:
``start`` (0 s) or ``random`` (uniform in 25-65 % of the flight); ``--fault ...@T`` fixes it.
``--mission mix`` draws hover/paper/trajectory/random per flight. ``--airframes K`` draws K
airframes with ``--airframe-seed`` and assigns flight i to airframe i mod K (without it: the
reference airframe). ``--cg-spread-mm SD`` draws each flight's horizontal CG shift with standard
deviation SD (clipped at 2 SD) instead of the default 2 mm. The realism effects of
``sitl.effects`` are on unless ``--realism-off`` names them (``all``: every one).

Deterministic: flight i's plan and seed come from (seed, i) alone, flights are simulated in fixed
batches (``--batch``, default ``BATCH`` flights, in index order), and ``--jobs`` only changes how many batches run at
once, so the same seed gives byte-identical logs for any ``--jobs``. ``DIR/manifest.json`` holds
the data-defining arguments (not ``--out``/``--jobs``), each flight's files, label summary and
the SHA-256 of its log; it is itself deterministic (no clock), so its hash names the data set.

Python API: ``generate(GenerateOptions(...)) -> manifest dict``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import multiprocessing as mp
import os
import sys
import threading
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import IO, Any

import numpy as np

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name
from sitl.dflog import FIRMWARE, LogRates, write_log
from sitl.effects import EFFECT_NAMES
from sitl.labels import (
    FAULT_KINDS,
    MISSIONS,
    MOTOR_FAILURES,
    WIND_LEVELS,
    label_path,
    make_label,
    write_label,
)
from sitl.presets import PlannedFlight, flight_seed, preset_by_name

log = logging.getLogger(__name__)

BATCH = 50  # flights simulated together by default; fixed, so results never depend on --jobs
SIM_FRAMES = ("hexa-x", "hexa-plus", "quad-x", "octa-x", "octa-quad-x")
MANIFEST_SCHEMA = 1
_NOT_DATA = ("out", "jobs", "progress", "preset_applied", "ray")  # options not changing the data
FAULT_COUNTS = {"single": 1, "double": 2, "triple": 3}
DRAWN_KINDS = (*MOTOR_FAILURES, "loe")  # --kind motor draws one of these per rotor
GENERATE_KINDS = (*FAULT_KINDS, "motor")
ONSET_GAP_S = (1.0, 3.0)  # between the onsets of one flight's faults (--onset random)


@dataclass(frozen=True)
class GenerateOptions:
    out: Path
    flights: int = 10
    seed: int = 0
    duration_s: float = 30.0
    frame: str = "hexa-x"
    mission: str = "paper"  # hover | paper | trajectory | random | mix
    faults: str = "single"  # none | single | random
    severities: tuple[float, ...] | None = None
    max_severity: float = 0.20
    fixed_faults: tuple[tuple[int, float, float | None], ...] = ()  # (rotor, severity, onset_s)
    onset: str = "start"  # start | random
    wind: str = "calm"
    airframes: int = 0  # 0: the reference airframe; K: draw K airframes
    airframe_seed: int = 0
    cg_spread_mm: float | None = None  # per-flight horizontal CG shift sd; None: the default 2 mm
    kind: str = "tip_loss"
    fast_rates: bool = False
    realism_off: str = ""  # realism effects switched off (sitl.effects names, comma-separated)
    batch: int = BATCH  # flights per simulated batch (part of the data's definition)
    preset: str | None = None
    jobs: int = 0  # 0: every core
    progress: bool = True
    preset_applied: bool = False  # set once the preset's defaults are merged in
    # the batches on Ray: "" a local Ray of --jobs workers (2), else the cluster's address
    ray: str | None = None

    def check(self) -> None:
        from sitl.effects import Effects

        Effects.without(self.realism_off)  # names a bad effect
        if self.flights < 1:
            raise ConfigError(f"flights: need at least 1, got {self.flights}")
        if not 0.0 < self.duration_s <= 3600.0:
            raise ConfigError(f"duration: {self.duration_s} s not in (0, 3600]")
        if self.frame not in SIM_FRAMES:
            raise ConfigError(f"frame: {self.frame!r}; choose {', '.join(SIM_FRAMES)}")
        if self.mission not in (*MISSIONS, "mix"):
            raise ConfigError(f"mission: {self.mission!r}; choose {', '.join(MISSIONS)} or mix")
        if self.faults not in ("none", *FAULT_COUNTS, "random"):
            raise ConfigError(
                f"faults: {self.faults!r}; choose none, single, double, triple or random"
            )
        if self.onset not in ("start", "random"):
            raise ConfigError(f"onset: {self.onset!r}; choose start or random")
        if self.wind not in WIND_LEVELS:
            raise ConfigError(f"wind: {self.wind!r}; choose {', '.join(WIND_LEVELS)}")
        if self.kind not in GENERATE_KINDS:
            raise ConfigError(f"kind: {self.kind!r}; choose {', '.join(GENERATE_KINDS)}")
        top = FAULT_KINDS.get(self.kind, 1.0)
        if not 0.01 <= self.max_severity <= top:
            raise ConfigError(f"max-severity: {self.max_severity} not in 0.01..{top}")
        for s in self.severities or ():
            if not 0.0 <= s <= top:
                raise ConfigError(f"severities: {s} not in 0..{top}")
        rotors = frame_by_name(self.frame).rotor_count
        for rotor, sev, onset in self.fixed_faults:
            if not 1 <= rotor <= rotors or not 0.0 <= sev <= top or (onset or 0.0) < 0.0:
                at = "" if onset is None else f"@{onset}"
                raise ConfigError(
                    f"fault: {rotor}:{sev}{at} invalid for {self.frame} ({rotors} rotors)"
                )
            if onset is not None and onset >= self.duration_s:
                raise ConfigError(
                    f"fault: onset {onset} s is after the flight ({self.duration_s} s)"
                )
        if self.cg_spread_mm is not None and not 0.0 <= self.cg_spread_mm <= 50.0:
            raise ConfigError(f"cg-spread-mm: {self.cg_spread_mm} not in [0, 50]")
        if self.airframes < 0 or self.jobs < 0:
            raise ConfigError("airframes and jobs must not be negative")
        if self.batch < 1:
            raise ConfigError(f"batch: need at least 1 flight per batch, got {self.batch}")


# -- planning ---------------------------------------------------------------------------------
def plan_flights(opts: GenerateOptions) -> list[PlannedFlight]:
    """Every flight's mission, faults, wind and airframe, from (seed, index) alone."""
    if opts.preset is not None:
        planner = preset_by_name(opts.preset).planner
        if planner is not None:
            return planner(asdict(opts))
    rotors = frame_by_name(opts.frame).rotor_count
    missions = list(MISSIONS)
    out = []
    for i in range(opts.flights):
        rng = np.random.default_rng([opts.seed, i, 1])
        mission = str(rng.choice(missions)) if opts.mission == "mix" else opts.mission
        lo, hi = 0.25 * opts.duration_s, 0.65 * opts.duration_s
        onset = round(float(rng.uniform(lo, hi)), 2) if opts.onset == "random" else 0.0
        faults: list[tuple[int, str, float, float]] = []
        if opts.fixed_faults:
            for rotor, sev, at in opts.fixed_faults:
                faults.append((rotor, opts.kind, sev, onset if at is None else float(at)))
        elif opts.faults != "none":
            faults = _drawn_faults(opts, rng, rotors, onset)
        n_af = max(opts.airframes, 1)
        out.append(
            PlannedFlight(
                i,
                flight_seed(opts.seed, i),
                opts.frame,
                mission,
                opts.duration_s,
                opts.wind,
                i % n_af,
                tuple(faults),
            )
        )
    return out


def _drawn_faults(
    opts: GenerateOptions, rng: np.random.Generator, rotors: int, onset: float
) -> list[tuple[int, str, float, float]]:
    """The faults of one flight: rotors, kinds, severities and onsets (apart when random)."""
    if opts.faults == "single":  # one integer draw: single-fault data sets stay reproducible
        chosen = [int(rng.integers(1, rotors + 1))]
    elif opts.faults in FAULT_COUNTS:
        picked = rng.choice(rotors, FAULT_COUNTS[opts.faults], replace=False)
        chosen = [int(r) + 1 for r in picked]
    else:
        chosen = list(range(1, rotors + 1))
    out = []
    for k, rotor in enumerate(chosen):
        kind = str(rng.choice(DRAWN_KINDS)) if opts.kind == "motor" else opts.kind
        sev = 1.0 if kind in MOTOR_FAILURES else _severity(opts, rng)
        if opts.onset == "random" and k > 0 and opts.faults in FAULT_COUNTS:
            onset = round(onset + float(rng.uniform(*ONSET_GAP_S)), 2)
        out.append((rotor, kind, sev, min(onset, 0.95 * opts.duration_s)))
    return out


def _severity(opts: GenerateOptions, rng: np.random.Generator) -> float:
    if opts.severities:
        return float(opts.severities[int(rng.integers(len(opts.severities)))])
    return round(float(rng.uniform(0.01, opts.max_severity)), 6)


# -- simulation and writing (runs in worker processes) ----------------------------------------
@dataclass(frozen=True)
class _Batch:
    out: str
    flights: tuple[PlannedFlight, ...]
    airframes: tuple[Any, ...]  # sitl.airframe.AirframeParams, one per flight
    fast_rates: bool
    cg_spread_m: float | None = None
    realism_off: str = ""


def _flight_name(index: int) -> str:
    return f"flight_{index:05d}"


def _run_batch(batch: _Batch) -> list[dict[str, Any]]:
    from sitl.effects import Effects
    from sitl.faults import FaultSpec
    from sitl.sim import simulate
    from sitl.spec import FlightSpec

    effects = Effects.without(batch.realism_off)
    specs = [
        FlightSpec(
            frame=f.frame,
            mission=f.mission,
            duration_s=f.duration_s,
            wind=f.wind,
            seed=f.seed,
            airframe=af,
            cg_spread_m=batch.cg_spread_m,
            effects=effects,
            faults=tuple(
                FaultSpec(rotor=r, kind=k, severity=s, onset_s=o) for r, k, s, o in f.faults
            ),
        )
        for f, af in zip(batch.flights, batch.airframes, strict=True)
    ]
    traces = simulate(specs)
    out = []
    for f, af, tr in zip(batch.flights, batch.airframes, traces, strict=True):
        name = _flight_name(f.index)
        path = Path(batch.out) / f"{name}.bin"
        rates = LogRates.fast(tr.rate_hz) if batch.fast_rates else None
        write_log(tr, path, rates)
        label = make_label(
            frame=f.frame,
            faults=[
                {"rotor": r, "kind": k, "severity": s, "onset_s": o, **_blades(tr, r, k)}
                for r, k, s, o in f.faults
            ],
            seed=f.seed,
            mission=f.mission,
            wind=tr.label.get("wind", f.wind),
            airframe=tr.label.get("airframe", af.to_dict()),
            duration_s=f.duration_s,
            log=path.name,
        )
        extra = {k: v for k, v in tr.label.items() if k not in label}
        write_label(label_path(path), {**label, **extra})
        out.append(_entry(f, path, label))
    return out


def _blades(tr: Any, rotor: int, kind: str) -> dict[str, Any]:
    """The simulator's extra keys of a fault: cut blades, a forced output's value."""
    for fault in tr.label.get("faults", []):
        if fault.get("rotor") == rotor and fault.get("kind") == kind:
            return {k: fault[k] for k in ("blades", "pwm_us") if k in fault}
    return {}


def _entry(f: PlannedFlight, path: Path, label: dict[str, Any]) -> dict[str, Any]:
    data = path.read_bytes()
    return {
        "name": path.stem,
        "log": path.name,
        "label": label_path(path).name,
        "sha256": hashlib.sha256(data).hexdigest(),
        "bytes": len(data),
        "seed": f.seed,
        "mission": f.mission,
        "wind": f.wind,
        "airframe_id": label["airframe"].get("id"),
        "duration_s": f.duration_s,
        "faults": label["faults"],
    }


# -- progress ---------------------------------------------------------------------------------
class Progress:
    """A one-line progress bar on stderr (tqdm is not a runtime dependency)."""

    def __init__(self, total: int, label: str, stream: IO[str] | None = None, width: int = 30):
        self.total, self.label, self.width = total, label, width
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.t0 = self._last = time.monotonic()
        self._draw()

    def update(self, n: int) -> None:
        self.done += n
        now = time.monotonic()
        if now - self._last >= 0.1 or self.done >= self.total:
            self._last = now
            self._draw()

    def _draw(self) -> None:
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * self.width)
        el = time.monotonic() - self.t0
        rate = self.done / el if el > 0 else 0.0
        eta = f"{(self.total - self.done) / rate:.0f}s" if rate > 0 else "?"
        self.stream.write(
            f"\r{self.label} {self.done}/{self.total} [{bar:<{self.width}}] {rate:.1f}/s eta {eta} "
        )
        self.stream.flush()

    def close(self) -> None:
        self._draw()
        self.stream.write(f"- {time.monotonic() - self.t0:.1f}s\n")
        self.stream.flush()


# -- driver -----------------------------------------------------------------------------------
def _batches(opts: GenerateOptions, plans: list[PlannedFlight]) -> list[_Batch]:
    from sitl.airframe import draw_airframes, reference_airframe

    afs = (
        draw_airframes(opts.airframes, opts.airframe_seed, opts.frame)
        if opts.airframes
        else [reference_airframe(opts.frame)]
    )
    groups: dict[tuple[str, float], list[PlannedFlight]] = {}
    for p in plans:
        groups.setdefault((p.frame, p.duration_s), []).append(p)
    out = []
    for group in groups.values():
        for k in range(0, len(group), opts.batch):
            chunk = tuple(group[k : k + opts.batch])
            out.append(
                _Batch(
                    str(opts.out),
                    chunk,
                    tuple(afs[f.airframe] for f in chunk),
                    opts.fast_rates,
                    None if opts.cg_spread_mm is None else opts.cg_spread_mm / 1000.0,
                    opts.realism_off,
                )
            )
    return out


def _manifest(opts: GenerateOptions, entries: list[dict[str, Any]]) -> dict[str, Any]:
    args = {f.name: getattr(opts, f.name) for f in fields(opts) if f.name not in _NOT_DATA}
    args["severities"] = list(args["severities"]) if args["severities"] else None
    args["fixed_faults"] = [list(x) for x in args["fixed_faults"]]
    if args["cg_spread_mm"] is None:  # the default: manifests stay as they were without the option
        del args["cg_spread_mm"]
    sev = [f["severity"] for e in entries for f in e["faults"]]
    rotors = Counter(f["rotor"] for e in entries for f in e["faults"])
    summary = {
        "flights": len(entries),
        "healthy_flights": sum(1 for e in entries if not e["faults"]),
        "faults_per_rotor": {str(r): rotors[r] for r in sorted(rotors)},
        "severity": {"min": min(sev), "max": max(sev), "mean": round(float(np.mean(sev)), 6)}
        if sev
        else None,
        "missions": dict(sorted(Counter(e["mission"] for e in entries).items())),
        "airframes": sorted({str(e["airframe_id"]) for e in entries}),
        "duration_s": round(sum(e["duration_s"] for e in entries), 3),
    }
    return {
        "schema": MANIFEST_SCHEMA,
        "generator": "fdi-sitl generate",
        "firmware": FIRMWARE,
        "seed": opts.seed,
        "arguments": args,
        "summary": summary,
        "flights": entries,
    }


def generate(opts: GenerateOptions) -> dict[str, Any]:
    """Simulate, write every log and label, and ``out/manifest.json``; return the manifest."""
    opts = apply_preset(opts)
    opts.check()
    out = Path(opts.out)
    out.mkdir(parents=True, exist_ok=True)
    plans = plan_flights(opts)
    batches = _batches(opts, plans)
    jobs = min(opts.jobs or os.cpu_count() or 1, len(batches))
    bar = Progress(len(plans), "generate") if opts.progress else None
    entries: list[dict[str, Any]] = []
    t0 = time.monotonic()
    if opts.ray is not None:  # the same batches, so the same logs, on Ray
        from monitor.report.onray import ray_map

        absolute = [replace(b, out=str(Path(b.out).resolve())) for b in batches]  # other cwds
        for res in ray_map(_run_batch, absolute, address=opts.ray or None, num_cpus=opts.jobs or 2):
            entries += res.get()
            if bar:
                bar.update(len(res.get()))
    elif jobs <= 1:
        for b in batches:
            entries += _run_batch(b)
            if bar:
                bar.update(len(b.flights))
    else:
        with _pool_context().Pool(jobs) as pool:
            for res in pool.imap_unordered(_run_batch, batches):
                entries += res
                if bar:
                    bar.update(len(res))
    if bar:
        bar.close()
    entries.sort(key=lambda e: e["name"])
    manifest = _manifest(opts, entries)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    log.info(
        "%d flights in %.1f s with %d jobs -> %s", len(entries), time.monotonic() - t0, jobs, out
    )
    return manifest


def _pool_context() -> Any:
    """fork from a single-threaded caller (fast); otherwise forkserver, so that no worker is
    forked from a process holding other threads (a MAVLink library, a GUI)."""
    if threading.active_count() == 1:
        return mp.get_context("fork")
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(["sitl.generate", "sitl.sim"])
    return ctx


def apply_preset(opts: GenerateOptions) -> GenerateOptions:
    """Preset defaults for every option still at its default (explicit options win)."""
    if opts.preset is None or opts.preset_applied:
        return opts
    preset = preset_by_name(opts.preset)
    base = GenerateOptions(out=opts.out)
    changes = {k: v for k, v in preset.defaults.items() if getattr(opts, k) == getattr(base, k)}
    return replace(opts, **changes, preset_applied=True)


# -- command line -----------------------------------------------------------------------------
def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers separated by commas, got {text!r}"
        ) from None


def parse_fault(text: str) -> tuple[int, float, float | None]:
    """``ROTOR:SEVERITY[@ONSET_S]`` -> (rotor, severity, onset_s or None)."""
    try:
        head, _, at = text.partition("@")
        rotor, sev = head.split(":")
        return int(rotor), float(sev), float(at) if at else None
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected ROTOR:SEVERITY[@ONSET_S], got {text!r}"
        ) from None


def build_parser() -> argparse.ArgumentParser:
    d = GenerateOptions(out=Path("."))
    p = argparse.ArgumentParser(prog="fdi-sitl generate", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--flights", type=int, help=f"number of flights (default {d.flights})")
    p.add_argument("--seed", type=int, help="data-set seed (default 0)")
    p.add_argument(
        "--duration", dest="duration_s", type=float, help="flight length in s (default 30)"
    )
    p.add_argument("--frame", choices=SIM_FRAMES)
    p.add_argument("--mission", choices=(*MISSIONS, "mix"))
    p.add_argument("--faults", choices=("none", *FAULT_COUNTS, "random"))
    p.add_argument("--severities", type=_floats, help="severities to choose from, e.g. 0,0.05,0.1")
    p.add_argument("--max-severity", dest="max_severity", type=float, help="default 0.20")
    p.add_argument(
        "--fault",
        dest="fixed_faults",
        type=parse_fault,
        action="append",
        metavar="ROTOR:SEVERITY[@ONSET_S]",
        help="a fixed fault for every flight",
    )
    p.add_argument(
        "--kind",
        choices=GENERATE_KINDS,
        help="fault kind (default tip_loss; motor: drawn per rotor)",
    )
    p.add_argument("--onset", choices=("start", "random"))
    p.add_argument("--wind", choices=WIND_LEVELS)
    p.add_argument("--airframes", type=int, help="draw K airframes (default: the reference one)")
    p.add_argument("--airframe-seed", dest="airframe_seed", type=int)
    p.add_argument(
        "--cg-spread-mm",
        dest="cg_spread_mm",
        type=float,
        help="per-flight horizontal CG shift, standard deviation (default 2 mm)",
    )
    p.add_argument(
        "--fast-rates",
        dest="fast_rates",
        action="store_true",
        default=None,
        help="log every stream at the trace rate",
    )
    p.add_argument(
        "--realism-off",
        dest="realism_off",
        help=f"realism effects to switch off: all or some of {','.join(EFFECT_NAMES)} "
        "(default: all on)",
    )
    p.add_argument("--batch", type=int, help=f"flights simulated together (default {BATCH})")
    p.add_argument("--preset", help="paper-sim or paper-experiment")
    p.add_argument("--jobs", type=int, help="worker processes (default: every core)")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="batches on Ray: a local Ray of --jobs workers (default 2), or ADDRESS",
    )
    p.add_argument("--no-progress", dest="progress", action="store_false", default=None)
    return p


def options_from_args(argv: Sequence[str]) -> GenerateOptions:
    ns = build_parser().parse_args(list(argv))
    given = {k: v for k, v in vars(ns).items() if v is not None}
    if "fixed_faults" in given:
        given["fixed_faults"] = tuple(given["fixed_faults"])
    if "preset" in given:  # options given on the command line win over the preset's
        given = {**preset_by_name(given["preset"]).defaults, **given, "preset_applied": True}
    return GenerateOptions(**given)


def main(argv: Sequence[str]) -> int:
    opts = options_from_args(argv)
    manifest = generate(opts)
    s = manifest["summary"]
    print(f"{s['flights']} flights ({s['healthy_flights']} healthy) in {opts.out}/manifest.json")
    return 0
