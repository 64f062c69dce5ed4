"""Several damaged rotors: a second model beside the vehicle's, and the gate between the two.

The vehicle's damage model is trained on one damaged rotor at a time. It reads each rotor's share
of the total against the others, so with two or three rotors damaged the others no longer form a
healthy reference and it sizes them low (docs/multi-fault.md). A model trained on one to three
damaged rotors sizes those well but one damaged rotor less well than the single-rotor model. The
daemon runs both on every window and publishes, per state, the estimates of one of them:

- the several-rotor model's (averaged as the vehicle's model's are) where two or more of its
  averaged estimates are at its card's ``several_rotors.level`` or above;
- the vehicle's model's everywhere else.

The level is chosen on the several-rotor model's validation flights (``training.severallevel``):
at most the quiet level (the smallest level, on a 0.5 % grid, that no state with fewer than two
damaged rotors reaches in its second-largest estimate, plus a margin of 1 point), and below it
the level at which the pair sizes the states with two or more damaged rotors best, as long as the
states with fewer keep their accuracy (0.1 point) and no more healthy rotors are named. A gate
that opens on a single fault costs little: the several-rotor model sizes it almost as well. A
state judged by the several-rotor model is counted (``SeveralGate.judged``).

Calibration: the several-rotor model reads the windows with the calibration the vehicle's model
reads where that model judges the whole flight itself (``reads_flight_baseline``): with the
in-flight baseline on and no model for after it (an ESC-RPM vehicle with ``in_flight_baseline``
enabled), the flight's own baseline, once learnt, calibrates both, so that a vehicle's healthy
spread (propellers, motor tilt) opens the gate no more than it moves the vehicle's model. Where a
model for after the baseline takes over (the motor-output pair), the several-rotor model keeps
the vehicle's calibration: it was trained, and its level chosen, on uncalibrated windows, as the
model before the baseline was.

Failure modes: a second rotor below the level is sized by the single-rotor model, which reads it
low; a single fault that opens the gate is sized by the several-rotor model, a little less well;
two rotors damaged so alike that the several-rotor model reads their common part as a healthy
level are not told apart either (protocol (c), docs/multi-fault.md).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from monitor.decision import SeverityFilter

F64 = npt.NDArray[np.float64]


def reads_flight_baseline(after: object | None) -> bool:
    """Whether the several-rotor model reads the in-flight baseline's calibration once it is
    learnt: where no model for after the baseline is given (``after`` None), the vehicle's model
    judges those calibrated windows itself, and the several-rotor model beside it reads them too
    (module docstring)."""
    return after is None


def opens(severity: npt.ArrayLike, level: float) -> npt.NDArray[np.bool_]:
    """The gate's rule: two or more of the several-rotor model's averaged estimates at ``level``
    or above; ``severity`` (R,) or (N, R), one answer per state."""
    s = np.asarray(severity, dtype=np.float64)
    return np.asarray(np.count_nonzero(s >= level, axis=-1) >= 2)


class SeveralGate:
    """The several-rotor estimates' average and the gate's choice, state by state."""

    def __init__(self, level: float, smooth_s: float) -> None:
        self.level = float(level)
        self.smoother = SeverityFilter(smooth_s)
        self.judged = 0  # states published from the several-rotor model
        self.open = False  # the last state's choice

    def reset(self) -> None:
        self.smoother.reset()
        self.open = False

    def resmooth(self, smooth_s: float) -> None:
        self.smoother = SeverityFilter(smooth_s)
        self.open = False

    def choose(
        self,
        t_s: float,
        own: tuple[F64, F64, F64],
        several: tuple[npt.ArrayLike, npt.ArrayLike, npt.ArrayLike],
    ) -> tuple[F64, F64, F64]:
        """``own``: the vehicle's model's averaged (severity, lo, hi) of this state; ``several``:
        the several-rotor model's window estimates. Returns what is published."""
        s, lo, hi = self.smoother.update(t_s, *several)
        self.open = bool(opens(s, self.level))
        if not self.open:
            return own
        self.judged += 1
        return s, lo, hi


def gate_series(
    level: float,
    smooth_s: float,
    t_s: npt.ArrayLike,
    own: tuple[npt.ArrayLike, ...],
    several: tuple[npt.ArrayLike, ...],
) -> tuple[npt.NDArray[np.float32], ...]:
    """``SeveralGate`` over a whole flight's valid states, for offline evaluation: ``own`` the
    vehicle's model's averaged (severity, lo, hi), ``several`` the several-rotor model's window
    estimates, each (N, R). Returns the published (severity, lo, hi)."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    mine = [np.asarray(a, dtype=np.float64) for a in own]
    theirs = [np.asarray(a, dtype=np.float64) for a in several]
    if any(a.shape != mine[0].shape or a.shape[0] != t.shape[0] for a in (*mine, *theirs)):
        raise ValueError(f"own and several must be (N, R) with N = {t.shape[0]}")
    gate = SeveralGate(level, smooth_s)
    out = np.empty((3,) + mine[0].shape, dtype=np.float32)
    for i in range(t.shape[0]):
        chosen = gate.choose(
            float(t[i]),
            (mine[0][i], mine[1][i], mine[2][i]),
            (theirs[0][i], theirs[1][i], theirs[2][i]),
        )
        out[0, i], out[1, i], out[2, i] = chosen
    return out[0], out[1], out[2]
