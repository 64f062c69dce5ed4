"""``fdi-monitor inspect LOG [--json]``: what the monitor sees in a log, through the one pipeline.

Prints the firmware, frame, rotor count, rotor channel kind (``rpm`` or ``pwm``), in-flight
duration, the rate of each canonical stream (and of the raw messages behind them), the number of
windows, their noise (the medians of what a model card's noise domain reads: body-rate and
rotor-channel step noise per state, ``monitor.model.noise``) and the warnings. ``--json`` prints
one JSON object with the keys ``frame``, ``rotor_count``, ``rotor_channel``, ``flight_s``,
``streams`` (name -> Hz), ``windows``, ``noise``, ``warnings``, plus ``firmware``,
``frame_class``, ``frame_type``, ``rotor_sources``, ``segments``, ``messages`` (raw type -> Hz),
``dropped`` and ``config``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from monitor.model.noise import RATE_FEATURES, rate_noise, step_noise
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.resample import channel_unit
from monitor.pipeline.timeline import Timeline, build_timeline
from monitor.pipeline.window import windows

# Raw messages worth showing in the text report (all of them go into --json).
KEY_MESSAGES = (
    "ATT",
    "RATE",
    "XKF1",
    "NKF1",
    "ESC",
    "RCOU",
    "EV",
    "ATTITUDE",
    "LOCAL_POSITION_NED",
    "ESC_TELEMETRY_1_TO_4",
    "ESC_TELEMETRY_5_TO_8",
    "SERVO_OUTPUT_RAW",
    "HEARTBEAT",
)


def report(path: str | Path, cfg: PipelineConfig) -> dict[str, Any]:
    """The inspect report of one log as a JSON-ready dict."""
    from monitor.logs.readers import load_log

    log = load_log(path)
    tl = build_timeline(log, cfg)
    ws = windows(tl, cfg)
    n_windows = len(ws)
    return {
        "log": str(path),
        "firmware": tl.firmware,
        "frame": tl.frame.name,
        "frame_class": tl.frame.frame_class,
        "frame_type": tl.frame.frame_type,
        "rotor_count": tl.rotor_count,
        "rotor_channel": tl.rotor_channel,
        "rotor_sources": [f"{s}.{f}" for s, f in tl.rotor_sources],
        "flight_s": round(tl.flight_s, 3),
        "segments": _segments(tl),
        "streams": {k: round(v, 3) for k, v in tl.stream_rates_hz.items()},
        "messages": {k: round(v, 3) for k, v in sorted(log.message_rates_hz.items())},
        "windows": n_windows,
        "noise": _noise(ws.x, tl),
        "dropped": {k: v for k, v in tl.dropped.items() if v},
        "skipped_records": log.skipped,
        "truncated": log.truncated,
        "warnings": tl.warnings,
        "config": asdict(cfg),
    }


def _noise(x: np.ndarray, tl: Timeline) -> dict[str, Any] | None:
    """The medians over the windows of what a model's noise domain reads
    (``monitor.model.noise``): body-rate and rotor-channel step noise per state."""
    if not len(x):
        return None
    names = list(tl.feature_names)
    rotors = [names.index(f"rotor{k + 1}") for k in range(tl.rotor_count)]
    return {
        "body_rates_deg_s": round(
            float(np.median(rate_noise(x, [names.index(f) for f in RATE_FEATURES]))), 3
        ),
        "rotor_channel": round(float(np.median(step_noise(x, rotors))), 3),
        "unit": channel_unit(tl.rotor_channel),
    }


def _segments(tl: Timeline) -> list[dict[str, float | int]]:
    return [
        {
            "t_start_s": round(float(s.t_s[0]), 3),
            "t_end_s": round(float(s.t_s[-1]), 3),
            "states": len(s),
        }
        for s in tl.segments
    ]


def _hz(rates: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.1f}" for k, v in rates.items()) or "none"


def format_text(rep: dict[str, Any]) -> str:
    cfg = rep["config"]
    segs = rep["segments"]
    spans = ", ".join(f"{s['t_start_s']:.1f}-{s['t_end_s']:.1f} s" for s in segs)
    sources = rep["rotor_sources"]
    messages = {k: v for k, v in rep["messages"].items() if k in KEY_MESSAGES}
    lines = [
        f"log:           {rep['log']}",
        f"firmware:      {rep['firmware'] or 'unknown'}",
        f"frame:         {rep['frame']} (FRAME_CLASS {rep['frame_class']}, "
        f"FRAME_TYPE {rep['frame_type']})",
        f"rotors:        {rep['rotor_count']}",
        f"rotor channel: {rep['rotor_channel']} ({sources[0]} .. {sources[-1]})",
        f"flight:        {rep['flight_s']:.1f} s in {len(segs)} segment(s)"
        + (f": {spans}" if segs else ""),
        f"streams (Hz):  {_hz(rep['streams'])}",
        f"messages (Hz): {_hz(messages)}",
        f"windows:       {rep['windows']} ({cfg['window']} states at {cfg['rate_hz']:g} Hz, "
        f"stride {cfg['stride']})",
        _noise_line(rep["noise"]),
        f"warnings:      {len(rep['warnings']) or 'none'}",
    ]
    lines += [f"  - {w}" for w in rep["warnings"]]
    return "\n".join(lines)


def _noise_line(n: dict[str, Any] | None) -> str:
    if n is None:
        return "noise:         no window"
    return (
        f"noise:         body rates {n['body_rates_deg_s']:.2f} deg/s, rotor channels "
        f"{n['rotor_channel']:.1f} {n['unit']} per state (medians over the windows: what a "
        "model's noise domain reads, monitor.model.noise)"
    )


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="fdi-monitor inspect",
        description="Show what the monitor sees in a log: frame, rotor channel, rates, windows.",
    )
    parser.add_argument("log", help="a DataFlash .bin or a .tlog")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--rate-hz", type=float, default=PipelineConfig.rate_hz)
    parser.add_argument("--window", type=int, default=PipelineConfig.window)
    parser.add_argument("--stride", type=int, default=PipelineConfig.stride)
    parser.add_argument("--max-gap-s", type=float, default=PipelineConfig.max_gap_s)
    parser.add_argument("--rotor-channel", choices=("auto", "rpm", "pwm"), default="auto")
    parser.add_argument("-v", "--verbose", action="store_true", help="log the pipeline's notes")
    args = parser.parse_args(list(argv))
    if not args.verbose:  # the report lists the warnings itself
        logging.getLogger("monitor.pipeline.timeline").setLevel(logging.WARNING)
    cfg = PipelineConfig(
        rate_hz=args.rate_hz,
        window=args.window,
        stride=args.stride,
        max_gap_s=args.max_gap_s,
        rotor_channel=args.rotor_channel,
    )
    rep = report(args.log, cfg)
    try:
        print(json.dumps(rep, indent=2) if args.json else format_text(rep), flush=True)
    except BrokenPipeError:  # `fdi-monitor inspect LOG | head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0
