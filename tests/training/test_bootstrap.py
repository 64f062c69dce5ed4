"""The flight bootstrap of evaluate's accuracy figures (training.evaluate.flight_bootstrap)."""

from __future__ import annotations

import numpy as np

from training.scores import accuracy_metrics, flight_bootstrap, misses_by_flight


def flights(n_flights: int, windows: int, bad: set[int]) -> tuple[np.ndarray, ...]:
    """Rotor 1 at 6 %, the rest healthy; on the ``bad`` flights rotor 1 reads 2 points low and
    rotor 2 reads 6 % (the isolation fails there)."""
    y = np.zeros((n_flights * windows, 6), np.float32)
    y[:, 0] = 0.06
    pred = y.copy()
    flight = np.repeat(np.arange(n_flights), windows)
    for f in bad:
        rows = flight == f
        pred[rows, 0] = 0.04
        pred[rows, 1] = 0.07
    return y, pred, flight


def test_one_bad_flight_widens_the_interval() -> None:
    y, pred, flight = flights(20, 50, bad={7})
    point = accuracy_metrics(y, pred)
    boot = flight_bootstrap(y, pred, flight)
    assert boot is not None and boot["flights"] == 20
    assert point["all_rotors_acc_1pt"] == 95.0
    lo, hi = boot["all_rotors_acc_1pt"]
    # a fresh draw of 20 flights holds the bad one 0 to 3 times: 100 % down to about 85 %
    assert 85.0 <= lo < 95.0 and hi == 100.0
    assert boot["per_rotor_acc_1pt"][2] == [100.0, 100.0]  # rotor 3 right on every flight
    assert boot["per_rotor_acc_1pt"][0][0] < 95.0 < boot["per_rotor_acc_1pt"][0][1] + 1e-9
    assert boot["isolation_acc"][0] < 95.0


def test_windows_of_one_flight_are_not_independent_samples() -> None:
    """Twice the windows per flight leave the interval as it is; twice the flights narrow it."""
    widths = {}
    for n_f, n_w in ((20, 50), (20, 100), (40, 50)):
        bad = {3} if n_f == 20 else {3, 23}
        y, pred, flight = flights(n_f, n_w, bad)
        boot = flight_bootstrap(y, pred, flight)
        assert boot is not None
        lo, hi = boot["all_rotors_acc_1pt"]
        widths[(n_f, n_w)] = hi - lo
    assert widths[(20, 100)] == widths[(20, 50)]
    assert widths[(40, 50)] < widths[(20, 50)]


def test_no_interval_from_one_flight() -> None:
    y, pred, flight = flights(1, 50, bad=set())
    assert flight_bootstrap(y, pred, flight) is None


def test_misses_by_flight_names_the_flights_that_make_a_rotors_misses() -> None:
    y, pred, flight = flights(6, 10, bad={4})
    pred[np.flatnonzero(flight == 1)[:3], 0] = 0.049  # three windows 1.1 points low on flight 1
    names = [f"f{k}" for k in range(6)]
    rows = misses_by_flight(y, pred, flight, names)
    assert [r["flight"] for r in rows[0]] == ["f4", "f1"]
    assert rows[0][0] == {
        "flight": "f4",
        "missed": 10,
        "windows": 10,
        "max_severity_pct": 6.0,
        "mean_error_pt": -2.0,
    }
    assert rows[0][1]["missed"] == 3
    assert [r["flight"] for r in rows[1]] == ["f4"] and rows[2] == []


def test_cg_confound_finds_an_error_that_follows_the_flight() -> None:
    """Rotor 2 damaged on every flight; its estimate is off by 0.5 point per mm of the flight's
    CG shift along y (as a motor-output model's is), rotor 5's the other way, rotor 4's with
    another of the flight's variations: the CG fit explains the first two, the fit on every
    variation all three; noise neither can explain stays."""
    from training.scores import cg_confound

    rng = np.random.default_rng(4)
    n_flights, windows = 40, 60
    flight = np.repeat(np.arange(n_flights), windows)
    var = rng.normal(0.0, 2.0, (n_flights, 11))[flight]  # CG x, y, z (mm), the rest
    cg = var[:, :2]
    y = np.zeros((len(flight), 6), np.float32)
    y[:, 1] = 0.08
    pred = y.copy()
    pred[:, 1] += 0.005 * cg[:, 1]
    pred[:, 4] = np.clip(-0.005 * cg[:, 1], 0.0, None)
    pred[:, 3] = np.clip(0.004 * var[:, 7], 0.0, None)  # an error that follows no CG
    out = cg_confound(y, pred, var, flight)
    assert out is not None and [g["faulty_rotor"] for g in out["groups"]] == [2]
    g = out["groups"][0]
    assert g["r2_by_rotor"][1] > 0.99 and g["r2_by_rotor"][4] > 0.5
    assert abs(g["pt_per_mm"][1][1] - 0.5) < 0.01 and abs(g["pt_per_mm"][1][0]) < 0.01
    assert g["r2_by_rotor"][3] < 0.05  # rotor 4's error is not the CG's
    assert out["all_rotors_acc_1pt"] < 80.0 and out["all_rotors_acc_1pt_cg_removed"] < 95.0
    assert out["all_rotors_acc_1pt_variation_removed"] > 99.0 and g["flights"] == 40
    # the same fits with the flights' variations dealt to other flights: what chance explains
    # (12 numbers fitted on 40 flights' errors: some), well below the real fit
    assert out["all_rotors_acc_1pt_variation_removed_shuffled"] < 90.0
    assert out["all_rotors_acc_1pt_cg_removed_shuffled"] < out["all_rotors_acc_1pt_cg_removed"]
    noisy = pred + rng.normal(0.0, 0.01, pred.shape).astype(np.float32)
    noisy_out = cg_confound(y, noisy, var, flight)
    assert noisy_out is not None and noisy_out["all_rotors_acc_1pt_variation_removed"] < 90.0
    # no variation known (a real log): no figure
    assert cg_confound(y, pred, np.full_like(var, np.nan), flight) is None
