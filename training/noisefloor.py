"""The severity noise floor of motor outputs: how much damage the RCOU noise of a healthy vehicle
hides in a 10 s window, on real logs and on simulated ones.

    python -m training.noisefloor --sim data/quad [--logs ../shared/data/real_logs] [--out FILE]

For each healthy flight, through the monitor's pipeline (``build_timeline``): the steady states
each motor's log share of the motor effort
(``effort_log_share``), its mean over consecutive 10 s stretches (100 states at 10 Hz, at least
half of them steady by the in-flight baseline's ``IN_FLIGHT_LIMITS``). Within a flight: the standard deviation of those 10 s means about the
flight's own mean (what an in-flight baseline leaves); between flights of one vehicle: the
difference of the flights' mean shares (what a calibration from another flight leaves).

The damage response, from the simulated damaged flights (never the real ones): the change of the
damaged motor's log share from before its onset to after it, per unit of severity, fitted through
the origin. The floor is the noise over the response, in points of severity; a detector with no
false alarm on a vehicle must sit about three of them above it.
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from monitor.errors import FdiError
from monitor.logs.readers import load_log
from monitor.model.baseline import IN_FLIGHT_LIMITS
from monitor.model.calibrate import rotor_log_share, steady_mask
from monitor.pipeline.timeline import PipelineConfig, build_timeline, pwm_min_param

log = logging.getLogger(__name__)
Array = npt.NDArray[np.float64]

STRETCH = 100  # states: 10 s at 10 Hz
MIN_STEADY = 0.5
REAL_HEALTHY = {  # vehicle -> healthy logs (SOURCES.md); andy up to its failure at 29.7 s
    "rrc": ["quad_rrc_real_goodprop_hover_1.bin", "quad_rrc_real_goodprop_straight_1.bin"],
    "discuss-0036": ["quad_discuss_real_ac344_nkf1_0036.bin"],
    "discuss-0039": ["quad_discuss_real_ac346_nkf1_0039.bin"],
    "andy": ["quad_andy8901_real_crash_m1_thrustloss.bin@29.0"],
}


def flight_shares(path: Path, end_s: float | None = None) -> tuple[Array, Array]:
    """(log shares of the steady states (N, R), their times (N,)) of one log."""
    logdata = load_log(path)
    tl = build_timeline(logdata, PipelineConfig(rotor_channel="pwm"))
    pwm_min = pwm_min_param(logdata.params, 1000.0)
    names = tl.feature_names
    cols = [names.index(f"rotor{k + 1}") for k in range(tl.rotor_count)]
    shares, times = [], []
    for seg in tl.segments:
        st = np.asarray(seg.states, dtype=np.float64)
        t = np.asarray(seg.t_s, dtype=np.float64)
        t0 = float(tl.segments[0].t_s[0])
        keep = steady_mask(st, names, IN_FLIGHT_LIMITS)
        if end_s is not None:
            keep &= t - t0 < end_s
        for start in range(0, st.shape[0] - STRETCH + 1, STRETCH):
            sel = keep[start : start + STRETCH]
            if sel.mean() < MIN_STEADY:
                continue
            eff = np.maximum(st[start : start + STRETCH][sel][:, cols] - pwm_min, 1.0)
            shares.append(rotor_log_share(eff).mean(axis=0))
            times.append(float(t[start]))
    r = len(cols)
    return (np.array(shares).reshape(-1, r), np.array(times))


def within_between(flights: Sequence[Array]) -> tuple[float, float]:
    """(sd of 10 s means about their flight's mean, rms of flight-mean differences), log share."""
    dev = [f - f.mean(axis=0) for f in flights if f.shape[0] >= 2]
    within = float(np.sqrt(np.mean(np.concatenate(dev) ** 2))) if dev else float("nan")
    means = [f.mean(axis=0) for f in flights if f.shape[0] > 0]
    diffs = [a - b for i, a in enumerate(means) for b in means[i + 1 :]]
    between = float(np.sqrt(np.mean(np.square(diffs)) / 2)) if diffs else float("nan")
    return within, between


def _sim_flights(sim: Path) -> list[tuple[Path, dict[str, object]]]:
    manifest = json.loads((sim / "manifest.json").read_text())
    out = []
    for f in manifest["flights"]:
        lp = sim / f"{f['name']}.bin"
        out.append((lp, json.loads(lp.with_suffix(".json").read_text())))
    return out


def response(sim: Path, limit: int = 80) -> tuple[float, int]:
    """Log share change of the damaged motor per unit severity (simulated damaged flights, from
    10 s before the onset to 2 s after it), fitted through the origin; and the flights used."""
    xs, ys = [], []
    for lp, label in _sim_flights(sim):
        faults = label.get("faults") or []
        if not isinstance(faults, list) or len(faults) != 1:
            continue
        fault = faults[0]
        try:
            sh, t = flight_shares(lp)
        except FdiError:
            continue
        if sh.shape[0] < 2:
            continue
        onset = float(fault["onset_s"])
        before, after = sh[t + 10.0 <= onset], sh[t >= onset + 2.0]
        if before.shape[0] and after.shape[0] and float(fault["severity"]) >= 0.05:
            k = int(fault["rotor"]) - 1
            xs.append(float(fault["severity"]))
            ys.append(float(after[:, k].mean() - before[:, k].mean()))
        if len(xs) >= limit:
            break
    x, y = np.array(xs), np.array(ys)
    return (float((x @ y) / (x @ x)) if x.size else float("nan")), int(x.size)


def sim_healthy(sim: Path, limit: int = 40) -> list[list[Array]]:
    """The healthy flights' stretches, grouped by drawn airframe (one vehicle each)."""
    by_af: dict[str, list[Array]] = {}
    n = 0
    for lp, label in _sim_flights(sim):
        if not label.get("faults") and n < limit:
            airframe = label.get("airframe")
            af = str(airframe.get("id") if isinstance(airframe, dict) else "")
            by_af.setdefault(af, []).append(flight_shares(lp)[0])
            n += 1
    return list(by_af.values())


def real_vehicles(logs: Path) -> dict[str, list[Array]]:
    out: dict[str, list[Array]] = {}
    for vehicle, names in REAL_HEALTHY.items():
        flights = []
        for name in names:
            file, _, end = name.partition("@")
            flights.append(flight_shares(logs / file, float(end) if end else None)[0])
        out[vehicle] = flights
    return out


def report(sim: Path, logs: Path | None) -> dict[str, object]:
    slope, n_resp = response(sim)
    rows: dict[str, object] = {}
    groups = {f"simulated healthy ({sim.name}), by airframe": sim_healthy(sim)}
    if logs is not None and logs.is_dir():
        groups.update({k: [v] for k, v in real_vehicles(logs).items()})
    for name, vehicles in groups.items():
        flights = [f for v in vehicles for f in v]
        within = within_between(flights)[0]
        betweens = [b for v in vehicles if len(v) >= 2 and np.isfinite(b := within_between(v)[1])]
        between = float(np.sqrt(np.mean(np.square(betweens)))) if betweens else float("nan")
        rows[name] = {
            "flights": len(flights),
            "stretches": int(sum(f.shape[0] for f in flights)),
            "within_sd_log_share": within,
            "between_rms_log_share": between,
            "within_floor_pct": 100 * within / slope,
            "between_floor_pct": 100 * between / slope,
        }
    return {"response_log_share_per_unit": slope, "response_flights": n_resp, "groups": rows}


def markdown(r: dict[str, object]) -> str:
    slope = float(r["response_log_share_per_unit"])  # type: ignore[arg-type]
    lines = [
        f"Damage response (simulated quad-X, {r['response_flights']} damaged flights, severity "
        f">= 5 %): the damaged motor's log share rises {slope:.3f} per unit severity "
        f"({slope / 100:.4f} per point).",
        "",
        "| flights | n | 10 s stretches | within a flight: sd (log share) | floor (points) | "
        "between flights: rms (log share) | floor (points) |",
        "|---|---|---|---|---|---|---|",
    ]
    groups = r["groups"]
    assert isinstance(groups, dict)
    for name, g in groups.items():
        lines.append(
            f"| {name} | {g['flights']} | {g['stretches']} | {g['within_sd_log_share']:.4f} | "
            f"{g['within_floor_pct']:.1f} | {g['between_rms_log_share']:.4f} | "
            f"{g['between_floor_pct']:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.noisefloor", description=__doc__)
    p.add_argument("--sim", type=Path, required=True, help="a generated data set (data/quad)")
    p.add_argument("--logs", type=Path, default=Path("../shared/data/real_logs"))
    p.add_argument("--out", type=Path, default=None, help="JSON of every figure")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    r = report(args.sim, args.logs)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(r, indent=1))
    print(markdown(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
