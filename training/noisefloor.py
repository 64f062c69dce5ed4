"""The severity noise floor of the rotor channels: how much damage the noise of a healthy
vehicle hides in a 10 s window, on real logs and on simulated ones.

    python -m training.noisefloor --sim data/quad [--channel pwm|rpm] [--logs DIR] [--out FILE]

For each healthy flight, through the monitor's pipeline (``build_timeline``, the rotor channel
``--channel``): the steady states, each rotor's log share of the rotor effort (motor output above
``MOT_PWM_MIN``, or ESC rpm), its mean over consecutive 10 s stretches (100 states at 10 Hz, at
least half of them steady by the in-flight baseline's ``IN_FLIGHT_LIMITS``). Within a flight: the
standard deviation of those 10 s means about the flight's own mean (what an in-flight baseline
leaves); between flights of one vehicle: the difference of the flights' mean shares (what a
calibration from another flight leaves).

The damage response, from the simulated damaged flights (never the real ones): the change of the
damaged rotor's log share from before its onset to after it, per unit of severity, fitted through
the origin. The floor is the noise over the response, in points of severity; a detector with no
false alarm on a vehicle must sit about three of them above it.

**Moment-free.** A moment on the airframe (a gust, the airframe's own unsteady airflow, a CG
offset) moves the rotor shares along the mixer's roll, pitch and yaw factors; a change of thrust
moves them all together. What is left of a share change once those four patterns are projected
out cannot come from a moment. The second set of figures is the same floor in that part: the
noise and the response along each rotor's own direction there (its column of the projection,
normalised). A frame with no more rotors than patterns (a quad) has no such part: every share
change of a quad is a moment, and so is a damaged rotor's. A motor output has none either on any
frame (up to the thrust curve's bend), because the mixer makes the outputs from those four
demands; what is left is the ESC rpm's, where each motor's own speed curve shapes it.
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
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import Frame, frame_by_name
from monitor.pipeline.resample import RotorChannel
from monitor.pipeline.timeline import build_timeline, pwm_min_param

log = logging.getLogger(__name__)
Array = npt.NDArray[np.float64]

STRETCH = 100  # states: 10 s at 10 Hz
NO_RESPONSE = 0.01  # log share per unit severity: below it a view does not see the damage
MIN_STEADY = 0.5
REAL_FRAME = (
    "quad-x"  # the real healthy flights' vehicles (SOURCES.md), judged on a quad's response
)
REAL_HEALTHY = {  # vehicle -> healthy logs (SOURCES.md); andy up to its failure at 29.7 s
    "rrc": ["quad_rrc_real_goodprop_hover_1.bin", "quad_rrc_real_goodprop_straight_1.bin"],
    "discuss-0036": ["quad_discuss_real_ac344_nkf1_0036.bin"],
    "discuss-0039": ["quad_discuss_real_ac346_nkf1_0039.bin"],
    "andy": ["quad_andy8901_real_crash_m1_thrustloss.bin@29.0"],
}


def moment_free(frame: Frame) -> Array:
    """The projection (R, R) that takes out of a share vector the collective, roll, pitch and yaw
    patterns of ``frame``'s mixer (module doc); zero where they span every rotor."""
    m = frame.motors
    a = np.stack(
        [np.ones(len(m)), [x.roll for x in m], [x.pitch for x in m], [x.yaw for x in m]], 1
    )
    p = np.eye(len(m)) - a @ np.linalg.pinv(a)
    return np.where(np.abs(p) < 1e-9, 0.0, p)


def directions(proj: Array) -> Array | None:
    """Each rotor's unit direction (R, R: column k for rotor k) in the part ``proj`` keeps; None
    where it keeps nothing."""
    norm = np.linalg.norm(proj, axis=0)
    return None if np.all(norm < 1e-9) else proj / np.where(norm < 1e-9, 1.0, norm)


def flight_shares(
    path: Path, end_s: float | None = None, channel: RotorChannel = "pwm"
) -> tuple[Array, Array]:
    """(log shares of the steady states' 10 s stretches (N, R), their start times (N,)) of one
    log, from its rotor channel ``channel``."""
    logdata = load_log(path)
    tl = build_timeline(logdata, PipelineConfig(rotor_channel=channel))
    zero = pwm_min_param(logdata.params, 1000.0) if channel == "pwm" else 0.0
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
            eff = np.maximum(st[start : start + STRETCH][sel][:, cols] - zero, 1.0)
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


def views(frame: Frame) -> dict[str, Array | None]:
    """The two readings of a share vector, each a matrix whose column k gives rotor k's value:
    its own share as read, and its component along its own direction in the moment-free part
    (None where the frame has none)."""
    return {"as_read": np.eye(frame.rotor_count), "moment_free": directions(moment_free(frame))}


def _sim_flights(sim: Path) -> list[tuple[Path, dict[str, object]]]:
    manifest = json.loads((sim / "manifest.json").read_text())
    out = []
    for f in manifest["flights"]:
        lp = sim / f"{f['name']}.bin"
        out.append((lp, json.loads(lp.with_suffix(".json").read_text())))
    return out


def sim_frame(sim: Path) -> Frame:
    """The frame of a generated set (its flights share one)."""
    frames = {str(label.get("frame", "hexa-x")) for _, label in _sim_flights(sim)}
    if len(frames) != 1:
        raise FdiError(f"{sim}: flights of several frames ({', '.join(sorted(frames))})")
    return frame_by_name(frames.pop())


def response(
    sim: Path, channel: RotorChannel = "pwm", limit: int = 80
) -> tuple[dict[str, float], int]:
    """Per view (``views``), the damaged rotor's log share change per unit severity (simulated
    damaged flights of 5 % and more, from 10 s before the onset to 2 s after it), fitted through
    the origin; and the flights used."""
    xs: list[float] = []
    ys: dict[str, list[float]] = {}
    vs = views(sim_frame(sim))
    for lp, label in _sim_flights(sim):
        faults = label.get("faults") or []
        if not isinstance(faults, list) or len(faults) != 1:
            continue
        fault = faults[0]
        try:
            sh, t = flight_shares(lp, channel=channel)
        except FdiError:
            continue
        if sh.shape[0] < 2:
            continue
        onset = float(fault["onset_s"])
        before, after = sh[t + 10.0 <= onset], sh[t >= onset + 2.0]
        if before.shape[0] and after.shape[0] and float(fault["severity"]) >= 0.05:
            k = int(fault["rotor"]) - 1
            xs.append(float(fault["severity"]))
            change = after.mean(axis=0) - before.mean(axis=0)
            for name, m in vs.items():
                if m is not None:
                    ys.setdefault(name, []).append(float(change @ m[:, k]))
        if len(xs) >= limit:
            break
    x = np.array(xs)
    slopes = {k: float((x @ np.array(y)) / (x @ x)) for k, y in ys.items()} if x.size else {}
    return slopes, int(x.size)


def sim_healthy(sim: Path, channel: RotorChannel = "pwm", limit: int = 40) -> list[list[Array]]:
    """The healthy flights' stretches, grouped by drawn airframe (one vehicle each)."""
    by_af: dict[str, list[Array]] = {}
    n = 0
    for lp, label in _sim_flights(sim):
        if not label.get("faults") and n < limit:
            airframe = label.get("airframe")
            af = str(airframe.get("id") if isinstance(airframe, dict) else "")
            by_af.setdefault(af, []).append(flight_shares(lp, channel=channel)[0])
            n += 1
    return list(by_af.values())


def real_vehicles(logs: Path, channel: RotorChannel = "pwm") -> dict[str, list[Array]]:
    """The real healthy flights' stretches by vehicle; a vehicle whose logs lack the rotor
    channel is left out with a warning."""
    out: dict[str, list[Array]] = {}
    for vehicle, names in REAL_HEALTHY.items():
        flights = []
        try:
            for name in names:
                file, _, end = name.partition("@")
                flights.append(flight_shares(logs / file, float(end) if end else None, channel)[0])
        except FdiError as exc:
            log.warning("%s left out: %s", vehicle, exc)
            continue
        out[vehicle] = flights
    return out


def _floors(vehicles: list[list[Array]], m: Array, slope: float) -> dict[str, float | None]:
    """Within- and between-flight noise of one group in one view, and the floors they make."""
    read = [[f @ m for f in v] for v in vehicles]
    within = within_between([f for v in read for f in v])[0]
    betweens = [b for v in read if len(v) >= 2 and np.isfinite(b := within_between(v)[1])]
    between = float(np.sqrt(np.mean(np.square(betweens)))) if betweens else float("nan")

    def floor(noise: float) -> float | None:  # None: no response to damage in this view
        return 100 * noise / slope if slope > NO_RESPONSE else None

    return {
        "within_sd_log_share": within,
        "between_rms_log_share": between,
        "within_floor_pct": floor(within),
        "between_floor_pct": floor(between),
    }


def report(sim: Path, logs: Path | None, channel: RotorChannel = "pwm") -> dict[str, object]:
    frame = sim_frame(sim)
    slopes, n_resp = response(sim, channel)
    groups = {f"simulated healthy ({sim.name}), by airframe": (frame, sim_healthy(sim, channel))}
    if logs is not None and logs.is_dir() and frame.name == REAL_FRAME:
        groups.update({k: (frame, [v]) for k, v in real_vehicles(logs, channel).items()})
    elif logs is not None and logs.is_dir():
        log.warning("the real logs (%s) are left out: %s, not %s", logs, REAL_FRAME, frame.name)
    rows: dict[str, object] = {}
    for name, (fr, vehicles) in groups.items():
        row: dict[str, object] = {
            "frame": fr.name,
            "flights": sum(len(v) for v in vehicles),
            "stretches": int(sum(f.shape[0] for v in vehicles for f in v)),
        }
        for view, m in views(fr).items():
            if m is not None and view in slopes:
                row[view] = _floors(vehicles, m, slopes[view])
        rows[name] = row
    return {
        "channel": channel,
        "frame": frame.name,
        "response_log_share_per_unit": slopes,
        "response_flights": n_resp,
        "groups": rows,
    }


def _pct(floor: float | None) -> str:
    return "no response" if floor is None else f"{floor:.1f}"


def markdown(r: dict[str, object]) -> str:
    slopes = r["response_log_share_per_unit"]
    assert isinstance(slopes, dict)
    said = "; ".join(
        f"{v.replace('_', '-')} {s:.3f} ({s / 100:.4f} per point)" for v, s in slopes.items()
    )
    lines = [
        f"Damage response (simulated {r['frame']}, rotor channel {r['channel']}, "
        f"{r['response_flights']} damaged flights, severity >= 5 %): the damaged rotor's log "
        f"share per unit severity, {said}.",
        "",
        "| flights | n | 10 s stretches | view | within a flight: sd (log share) | floor (points) "
        "| between flights: rms (log share) | floor (points) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    groups = r["groups"]
    assert isinstance(groups, dict)
    for name, g in groups.items():
        for view in ("as_read", "moment_free"):
            f = g.get(view)
            if f is None:
                continue
            lines.append(
                f"| {name} | {g['flights']} | {g['stretches']} | {view.replace('_', '-')} | "
                f"{f['within_sd_log_share']:.4f} | {_pct(f['within_floor_pct'])} | "
                f"{f['between_rms_log_share']:.4f} | {_pct(f['between_floor_pct'])} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m training.noisefloor", description=__doc__)
    p.add_argument("--sim", type=Path, required=True, help="a generated data set (data/quad)")
    p.add_argument("--channel", choices=("pwm", "rpm"), default="pwm", help="the rotor channel")
    p.add_argument("--logs", type=Path, default=Path("../shared/data/real_logs"))
    p.add_argument("--out", type=Path, default=None, help="JSON of every figure")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    r = report(args.sim, args.logs, args.channel)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(r, indent=1))
    print(markdown(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
