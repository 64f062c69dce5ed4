"""evaluate's figures on hand-made arrays (training.scores): isolation that counts only a
severity within the detection threshold, and the all-zero predictor's floor."""

from __future__ import annotations

import numpy as np

from monitor.decision import DecisionConfig
from training.scores import ISOLATION_MIN, accuracy_metrics, zero_floor


def damaged(n: int = 600, seed: int = 0) -> np.ndarray:
    """``n`` windows, one rotor in three damaged 5-20 %, the rest healthy."""
    rng = np.random.default_rng(seed)
    y = np.zeros((n, 6), np.float32)
    rows = np.arange(0, n, 3)
    y[rows, rng.integers(0, 6, rows.size)] = rng.uniform(0.05, 0.20, rows.size)
    return y


def test_isolation_threshold_is_the_daemons_detection_threshold() -> None:
    assert ISOLATION_MIN == DecisionConfig().warning_severity == 0.05


def test_a_predictor_1000_times_too_small_isolates_nothing() -> None:
    """It names the damaged rotor every time (the highest estimate), at a thousandth of its
    severity: no window is isolated."""
    y = damaged()
    m = accuracy_metrics(y, y / 1000.0)
    assert m["isolation_acc"] == 0.0
    assert accuracy_metrics(y, y)["isolation_acc"] == 100.0
    # 4 points low still isolates; 6 points low does not
    low = y.copy()
    low[y >= ISOLATION_MIN] -= 0.04
    assert accuracy_metrics(y, low)["isolation_acc"] == 100.0
    low[y >= ISOLATION_MIN] -= 0.02
    assert accuracy_metrics(y, low)["isolation_acc"] == 0.0


def test_isolation_needs_the_right_rotor() -> None:
    y = damaged()
    swapped = np.roll(y, 1, axis=1)  # the right severity on the next rotor
    assert accuracy_metrics(y, swapped)["isolation_acc"] == 0.0


def test_the_zero_floor_is_the_all_zero_predictors_score() -> None:
    """Two windows in three healthy and five healthy rotors in the other: an all-zero predictor
    is within 1 point on every healthy (window, rotor) pair."""
    y = damaged()
    floor = zero_floor(y)
    zero = accuracy_metrics(y, np.zeros_like(y))
    assert floor["all_rotors_acc_1pt"] == zero["all_rotors_acc_1pt"] == 66.667
    assert floor["per_rotor_acc_1pt"] == zero["per_rotor_acc_1pt"]
    assert all(v > 90.0 for v in floor["per_rotor_acc_1pt"])
    assert floor["isolation_acc"] == 0.0
    assert zero_floor(np.zeros((0, 6), np.float32))["all_rotors_acc_1pt"] is None


def test_a_fault_there_from_take_off_is_tallied_named_or_missed() -> None:
    """A fault whose onset comes before the first window has no delay to time: it is counted
    named where the damaged rotor alerts at all, missed where it never does, and a mid-flight
    fault is still timed from its onset."""
    from pathlib import Path

    from training.dataset import FlightLabel
    from training.evalreport import takeoff_md
    from training.evaluate import Alerts, tally_alerts

    t = np.arange(10.0, 40.0, 0.1)
    loud = np.zeros((t.size, 4), np.float32)
    loud[:, 1] = 0.12  # rotor 2 reads 12 % throughout
    quiet = np.zeros_like(loud)
    late = np.zeros_like(loud)
    late[t >= 25.0, 3] = 0.12

    def label(name: str, rotor: int, onset: float) -> FlightLabel:
        fault = {"rotor": rotor, "severity": 0.10, "onset_s": onset, "kind": "tip_loss"}
        return FlightLabel(name, Path(f"{name}.bin"), "quad-x", 4, (fault,), "af", "calm", "hover")

    a = Alerts()
    rule = DecisionConfig()
    tally_alerts(rule, label("seen", 2, 0.0), t, loud, 10.0, a)
    tally_alerts(rule, label("unseen", 2, 0.0), t, quiet, 10.0, a)
    tally_alerts(rule, label("early", 3, 5.0), t, loud, 10.0, a)  # rotor 2 alerts, not 3
    tally_alerts(rule, label("mid", 4, 24.0), t, late, 10.0, a)
    assert a.takeoff_named == ["seen (rotor 2, 10.0 %)"]
    assert a.takeoff_missed == ["unseen (rotor 2, 10.0 %)", "early (rotor 3, 10.0 %)"]
    assert len(a.delays) == 1 and 1.0 <= a.delays[0] <= 4.0 and a.missed == []
    extra = {"takeoff_faults_named": a.takeoff_named, "takeoff_faults_missed": a.takeoff_missed}
    assert "1 of 3 named" in takeoff_md(extra)[0]
    assert takeoff_md({}) == []


def test_detection_by_severity_bins_the_scored_faults() -> None:
    """Each scored fault lands in its severity bin, named or not; the smallest named severity
    and the severity from which every fault is named follow from the misses."""
    from training.evalreport import detection_md
    from training.evaluate import detection_by_severity

    d = detection_by_severity([(0.06, None), (0.07, 4.0), (0.11, None), (0.16, 2.0), (0.19, 3.0)])
    by = {b["bin"]: b for b in d["bins"]}
    assert by["5-7.5 %"] == {"bin": "5-7.5 %", "n": 2, "named": 1, "median_delay_s": 4.0}
    assert by["10-12.5 %"]["named"] == 0 and by["10-12.5 %"]["median_delay_s"] is None
    assert by["17.5-20 %"]["n"] == 1 and by[">= 20 %"]["n"] == 0
    assert d["smallest_named_pct"] == 7.0 and d["all_named_from_pct"] == 16.0
    assert "5-7.5 %: 1 of 2 (median 4 s)" in detection_md(d)[0]
    none = detection_by_severity([(0.08, None), (0.2, None)])
    assert none["smallest_named_pct"] is None and none["all_named_from_pct"] is None
    assert detection_by_severity([])["all_named_from_pct"] is None
    assert detection_md(detection_by_severity([])) == [] and detection_md(None) == []
