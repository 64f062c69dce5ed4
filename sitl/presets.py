"""Named data sets for ``fdi-sitl generate --preset NAME``: the paper's two data sets.

A preset sets option defaults (explicit command-line options still win) and may replace the
flight planner with its own fixed list of flights.

* ``paper-sim``: the paper's simulated data set: 200 flights of 30 s flying the paper's mission
  (climb 2 m, forward 5 m, descend 2 m), tip loss on every rotor, each drawn uniformly up to 10 %
  of the span, from the start of the flight, calm air.
* ``paper-experiment``: the paper's flight tests: single-rotor tip loss of 0, 5, 10, 15 and 20 % on
  each rotor, in hover and in full-trajectory flights (take-off, climb, cruise, descent, landing),
  ``PAPER_EXPERIMENT_REPEATS`` flights per case (``--flights`` sets the repeats here), each flight
  healthy first with the fault introduced mid-flight (onset uniform in 40-60 % of the flight).
  The 0 % case is a healthy flight: 6 rotors x 4 severities x 2 missions x repeats faulty flights
  plus 2 missions x repeats x 2 healthy ones (as many healthy flights as per rotor and severity,
  twice over).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from monitor.errors import ConfigError
from monitor.pipeline.frames import frame_by_name

PAPER_EXPERIMENT_SEVERITIES = (0.05, 0.10, 0.15, 0.20)
PAPER_EXPERIMENT_REPEATS = 3
PAPER_EXPERIMENT_MISSIONS = ("hover", "trajectory")


@dataclass(frozen=True)
class PlannedFlight:
    """One flight to simulate: everything but the airframe object, which the index selects."""

    index: int
    seed: int
    frame: str
    mission: str
    duration_s: float
    wind: str
    airframe: int  # index into the drawn airframes (0 with the reference airframe)
    faults: tuple[tuple[int, str, float, float], ...]  # (rotor, kind, severity, onset_s)


Planner = Callable[[dict[str, Any]], list[PlannedFlight]]


@dataclass(frozen=True)
class Preset:
    name: str
    description: str
    defaults: dict[str, Any] = field(default_factory=dict)
    planner: Planner | None = None


def flight_seed(seed: int, index: int) -> int:
    """The seed of flight ``index`` of a data set: independent of batches and --jobs."""
    return int(np.random.SeedSequence([seed, index]).generate_state(1, dtype=np.uint32)[0])


def _paper_experiment(opts: dict[str, Any]) -> list[PlannedFlight]:
    repeats = int(opts.get("flights") or PAPER_EXPERIMENT_REPEATS)
    if repeats < 1:
        raise ConfigError(f"flights: paper-experiment needs at least 1 repeat, got {repeats}")
    frame = str(opts["frame"])
    rotors = frame_by_name(frame).rotor_count
    duration = float(opts["duration_s"])
    cases: list[tuple[str, int, float]] = []
    for mission in PAPER_EXPERIMENT_MISSIONS:
        cases += [(mission, 0, 0.0)] * (2 * repeats)
        for rotor in range(1, rotors + 1):
            for sev in PAPER_EXPERIMENT_SEVERITIES:
                cases += [(mission, rotor, sev)] * repeats
    out = []
    for i, (mission, rotor, sev) in enumerate(cases):
        s = flight_seed(int(opts["seed"]), i)
        rng = np.random.default_rng([int(opts["seed"]), i, 1])
        onset = round(float(rng.uniform(0.4, 0.6)) * duration, 2)
        faults = ((rotor, str(opts["kind"]), sev, onset),) if rotor else ()
        n_af = max(int(opts["airframes"]), 1)
        out.append(
            PlannedFlight(i, s, frame, mission, duration, str(opts["wind"]), i % n_af, faults)
        )
    return out


PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "paper-sim",
            "200 flights of 30 s, the paper's mission, random tip loss up to 10 % on every rotor",
            {
                "flights": 200,
                "duration_s": 30.0,
                "mission": "paper",
                "faults": "random",
                "max_severity": 0.10,
                "onset": "start",
                "wind": "calm",
            },
        ),
        Preset(
            "paper-experiment",
            "single-rotor tip loss 0/5/10/15/20 % on each rotor, hover and full trajectory, "
            "healthy first then the fault mid-flight",
            {
                "flights": PAPER_EXPERIMENT_REPEATS,
                "duration_s": 60.0,
                "faults": "single",
                "wind": "calm",
            },
            _paper_experiment,
        ),
    )
}


def preset_by_name(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ConfigError(f"preset: unknown {name!r}; known: {', '.join(PRESETS)}") from None
