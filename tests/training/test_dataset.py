"""training.dataset: windows from tiny real logs through the monitor pipeline, labels, splits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monitor.errors import FdiError
from training.dataset import build_dataset, list_flights, open_dataset
from training.splits import make_split, split_flights


def test_build_from_logs_labels_and_cache(flights_dir: Path) -> None:
    ds = build_dataset(flights_dir, stride=5, rebuild=True)
    assert ds.meta["frame"] == "hexa-x" and ds.meta["rotor_channel"] == "rpm"
    assert ds.x.shape[1:] == (100, 18) and ds.x.dtype == np.float32
    assert isinstance(ds.x, np.memmap)
    assert len(ds.flights) == 12 and ds.y.shape == (len(ds), 6)
    bal = ds.meta["class_balance"]
    assert bal["windows"] == len(ds) == bal["healthy"] + sum(bal["faulty_by_rotor"])
    assert bal["transition"] == int(ds.transition.sum()) > 0
    labels = {lab.name: lab for lab in list_flights(flights_dir)}
    span = 99 / 10.0
    for k, f in enumerate(ds.flights):
        lab, m = labels[f["name"]], ds.flight == k
        t, y, tr = ds.t_end_s[m], ds.y[m], ds.transition[m]
        if lab.healthy:
            assert np.all(y == 0) and not tr.any()
            continue
        fault = lab.faults[0]
        onset, r = fault["onset_s"], fault["rotor"] - 1
        np.testing.assert_allclose(y[t >= onset, r], fault["severity"], rtol=1e-6)
        assert np.all(y[t < onset] == 0)
        if onset > 0:
            np.testing.assert_array_equal(tr, (t - span < onset) & (onset <= t))
        else:
            assert not tr.any()
    # The rotor channel carries the damage: a damaged rotor spins faster than the others.
    faulty = (ds.y.max(axis=1) > 0.05) & ~ds.transition
    rot = np.asarray(ds.x[faulty][:, :, 12:]).mean(axis=1)
    assert np.all(np.argmax(rot, axis=1) == np.argmax(ds.y[faulty], axis=1))
    again = build_dataset(flights_dir, stride=5)
    assert again.path == ds.path and len(again) == len(ds)
    np.testing.assert_array_equal(open_dataset(ds.path).y, ds.y)


def test_pwm_channel_dataset(flights_dir: Path) -> None:
    ds = build_dataset(flights_dir, stride=20, rotor_channel="pwm")
    assert ds.meta["rotor_channel"] == "pwm"
    rot = np.asarray(ds.x[:, :, 12:])
    assert 1300 < rot.mean() < 1700


@pytest.mark.parametrize("kind", ["flight", "random"])
def test_splits(flights_dir: Path, kind: str) -> None:
    ds = build_dataset(flights_dir, stride=5)
    sp = make_split(ds, kind, seed=3, val_frac=0.2, test_frac=0.25)
    all_idx = np.concatenate([sp.train, sp.val, sp.test])
    assert np.array_equal(np.sort(all_idx), np.arange(len(ds)))
    fl = {name: set(ds.flight[getattr(sp, name)]) for name in ("train", "val", "test")}
    if kind == "flight":
        assert not (fl["train"] & fl["test"]) and not (fl["train"] & fl["val"])
        assert len(fl["test"]) == 3 and len(sp.test_flights) == 3
    else:
        assert fl["train"] & fl["test"]  # overlapping flights: why it flatters
    again = make_split(ds, kind, seed=3, val_frac=0.2, test_frac=0.25)
    np.testing.assert_array_equal(again.test, sp.test)


def test_train_only_flights_leave_the_other_sides_unchanged() -> None:
    names = [f"main-{i:02d}" for i in range(20)] + [f"wide-{i:02d}" for i in range(8)]
    base = split_flights(names[:20], names[:20], 0.2, 0.25, seed=3)
    tr, va, te = split_flights(names, names, 0.2, 0.25, seed=3, train_only=["wide-"])
    assert (va, te) == (base[1], base[2])
    assert tr == base[0] | {n for n in names if n.startswith("wide-")}
    with pytest.raises(FdiError, match="too few"):
        split_flights(names[:2] + names[20:], names[:2] + names[20:], 0.2, 0.25, 3, ["wide-"])


def test_two_processes_building_one_cache(flights_dir: Path, tmp_path: Path) -> None:
    """Two training runs started together build the same cache: neither reads a half-written
    one (each writes a private folder that is renamed into place)."""
    import multiprocessing as mp

    cache = tmp_path / "cache"
    ctx = mp.get_context("fork")
    procs = [
        ctx.Process(target=build_dataset, args=(flights_dir, cache, 10.0, 100, 20))
        for _ in range(2)
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    assert sorted(q.name for q in tmp_path.iterdir()) == ["cache"]
    ds = open_dataset(cache)
    one = build_dataset(flights_dir, tmp_path / "alone", stride=20)
    np.testing.assert_array_equal(np.asarray(ds.x), np.asarray(one.x))


def test_bad_folders(tmp_path: Path) -> None:
    with pytest.raises(FdiError, match="not found"):
        build_dataset(tmp_path / "nope")
    (tmp_path / "a.json").write_text("{broken")
    with pytest.raises(FdiError, match="no labelled logs"):
        build_dataset(tmp_path)


def test_calibrate_cli_round_trip(tmp_path: Path) -> None:
    """``fdi-monitor calibrate`` on two healthy logs of an airframe with a motor spread learns
    that spread; applied, it equalises the rotors of a third flight of the same airframe."""
    import subprocess
    import sys

    from conftest import write_flight

    from monitor.model.calibrate import Calibration
    from monitor.pipeline.window import log_windows
    from training.dataset import pipeline_cfg

    spread = (1.02, 0.99, 1.0, 0.985, 1.01, 0.995)
    logs = [write_flight(tmp_path, f"h{i}", 40 + i, spread=spread, airframe="7") for i in range(3)]
    out = tmp_path / "airframe.yaml"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "monitor",
            "calibrate",
            str(logs[0]),
            str(logs[1]),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    cal = Calibration.load(out)
    assert cal.n_flights == 2 and cal.rotor_channel == "rpm" and cal.frame == "hexa-x"
    expect = np.asarray(spread) / np.exp(np.mean(np.log(spread)))
    np.testing.assert_allclose(cal.share, expect, atol=2e-3)
    _, w = log_windows(logs[2], pipeline_cfg(10.0, 100, 50))
    fixed = cal.apply(w.x, list(range(12, 18)))
    before = np.log(w.x[..., 12:]).mean(axis=(0, 1))
    after = np.log(fixed[..., 12:]).mean(axis=(0, 1))
    assert np.ptp(after) < 0.004 < np.ptp(before)
    bad = subprocess.run(
        [sys.executable, "-m", "monitor", "calibrate", str(tmp_path / "x.bin"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and "error" in bad.stderr.splitlines()[-1]


def test_merge_parts(flights_dir: Path, tmp_path: Path) -> None:
    from training.protocols import merge

    out = merge(tmp_path / "merged", [flights_dir])
    merged = list_flights(out)
    assert len(merged) == 12 and all(lab.name.startswith(flights_dir.name) for lab in merged)
    ds = build_dataset(out, stride=20)
    assert ds.meta["manifest_hash"] != build_dataset(flights_dir, stride=20).meta["manifest_hash"]


def test_val_flights_are_the_split_validation_side(flights_dir: Path, tmp_path: Path) -> None:
    """The linked folder holds exactly the validation flights of a run's flight split, and a
    model's evaluation on it scores every one (it is not the model's own data)."""
    from training.protocols import val_flights

    cfg = {"seed": 0, "val_frac": 0.25, "test_frac": 0.25}
    names = val_flights(flights_dir, tmp_path / "val", train_only=(), **cfg)
    ds = build_dataset(flights_dir, stride=20)
    split = make_split(ds, "flight", cfg["seed"], cfg["val_frac"], cfg["test_frac"])
    want = sorted({ds.flights[int(k)]["name"] for k in np.unique(ds.flight[split.val])})
    assert names == want and len(names) == 3
    assert sorted(lab.name for lab in list_flights(tmp_path / "val")) == want
    with pytest.raises(FdiError, match="no validation flight"):
        val_flights(flights_dir, tmp_path / "none", val_frac=0.0, train_only=())


def test_calibrate_airframes_and_table(tmp_path: Path) -> None:
    from conftest import write_flight

    from monitor.model.calibrate import Calibration
    from training.protocols import calibrate_airframes, table

    spreads = {
        "a": (1.02, 0.99, 1.0, 0.985, 1.01, 0.995),
        "b": (0.98, 1.01, 1.0, 1.015, 0.99, 1.005),
    }
    (tmp_path / "cal").mkdir()
    for i, (af, spread) in enumerate(spreads.items()):
        write_flight(tmp_path / "cal", f"h{i}", 60 + i, airframe=af, spread=spread)
    write_flight(tmp_path / "cal", "faulty", 70, fault=(2, 0.1, 5.0), airframe="a")
    files = calibrate_airframes(tmp_path / "cal", tmp_path / "out")
    assert [f.name for f in files] == ["a.yaml", "b.yaml"]
    share_b = Calibration.load(tmp_path / "out" / "b.yaml").share
    assert np.argmax(share_b) == 3 and np.argmin(share_b) == 0
    rep = tmp_path / "rep"
    rep.mkdir()
    metrics = {
        "n_flights": 2,
        "n_windows": 10,
        "split": "flight",
        "per_rotor_acc_1pt": [99.0] * 6,
        "all_rotors_acc_1pt": 95.0,
        "per_rotor_mae_pt": [0.2] * 6,
        "isolation_acc": 100.0,
        "healthy_false_alarm_per_hour": 0.0,
        "detection_delay_s": {"median": 2.0, "p90": 3.0},
        "interval_coverage_90": 90.0,
    }
    (rep / "metrics.json").write_text(__import__("json").dumps(metrics))
    row = table([rep]).splitlines()[-1]
    assert row.startswith("| rep | 2 | 10 | flight |") and "| 95.00 |" in row
