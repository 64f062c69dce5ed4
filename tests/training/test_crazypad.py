"""The CrazyPAD method check (training.crazypad): real quadcopter flights with a cut propeller."""

from __future__ import annotations

import gzip
import json
import math
from pathlib import Path

import numpy as np
import pytest

from monitor.errors import FdiError
from training import crazypad
from training.crazypad import FAULTY_MOTOR, load, score

# read in place, never copied (like the real logs, tests/conftest.py)
CRAZYPAD = Path(__file__).resolve().parents[3] / "shared" / "data" / "fault_datasets" / "crazypad"
HEADER = (
    "timestamp,motor.m1,motor.m2,motor.m3,motor.m4,pwm.m1_pwm,pwm.m2_pwm,pwm.m3_pwm,pwm.m4_pwm,"
    "pm.vbatMV,stateEstimate.x,stateEstimate.y,stateEstimate.z,stateEstimate.vx,stateEstimate.vy,"
    "stateEstimate.vz,stateEstimate.ax,stateEstimate.ay,stateEstimate.az,stateEstimate.roll,"
    "stateEstimate.yaw"
)


def write_flight(
    path: Path, trim: list[float], m3_rise: float, seed: int, extra: str = "", n: int = 400
) -> None:
    """A motor_data CSV: 100 ground rows (motors off), then ``n`` hover rows whose motor log
    shares are ``trim`` (percent) plus ``m3_rise`` on M3, with command noise, then ``extra``."""
    rng = np.random.default_rng(seed)
    rows = [HEADER]
    for i in range(100):
        rows.append(f"{i * 10.0},0,0,0,0,0,0,0,0,4000,0,0,0,0,0,0,0,0,0,0.1,0")
    log_share = np.array(trim) / 100.0
    log_share[FAULTY_MOTOR - 1] += m3_rise / 100.0
    for i in range(n):
        cmd = 40000.0 * np.exp(log_share + rng.normal(0.0, 0.01, 4))
        m = ",".join(f"{v:.0f}" for v in cmd)
        rows.append(
            f"{(100 + i) * 10.0},{m},0,0,0,0,3700,0,0,0.5,0.01,-0.01,0.0,0,0,0,{rng.normal():.3f},0"
        )
    text = "\n".join(rows) + "\n" + extra
    path.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(path, "wt") as f:
        f.write(text)


CONTROLLER_HEADER = (
    "timestamp,stateEstimate.x,stateEstimate.y,stateEstimate.z,controller.cmd_thrust,"
    "controller.cmd_roll,controller.cmd_pitch,controller.cmd_yaw,controller.r_roll,"
    "controller.r_pitch,controller.r_yaw,controller.accelz"
)


def write_controller(path: Path, yaw_pct: float, seed: int, n: int = 300) -> None:
    """A controller_data CSV: ground rows, then hover rows whose yaw output is ``yaw_pct`` of
    the thrust command, and a few fast-turning rows (not steady) with another yaw output."""
    rng = np.random.default_rng(seed)
    rows = [CONTROLLER_HEADER] + [f"{i},0,0,0,0,0,0,0,0,0,0,1" for i in range(50)]
    for i in range(n):
        th = 40000.0 + rng.normal(0, 200)
        rows.append(f"{i},0,0,0.5,{th:.0f},0,0,{th * yaw_pct / 100:.1f},0.01,-0.01,0.02,1")
    rows += [f"{i},0,0,0.5,40000,0,0,20000,0.0,0.0,1.5,1" for i in range(n // 2)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(rows) + "\n")


@pytest.fixture
def small_set(tmp_path: Path) -> Path:
    """Three healthy flights of series E1 (trim +8 % on M3) and two with M3 5 % above it."""
    trim = [2.0, -4.0, 8.0, -6.0]
    base = tmp_path / "motor_data"
    for i in range(3):
        write_flight(base / "normal_flight" / f"E1_log0{i}.csv.gz", trim, 0.0, seed=i)
    write_flight(
        base / "cut_propeller_M3_2mm" / "E1_log00.csv.gz",
        trim,
        5.0,
        seed=10,
        extra="12,not,a,row\n13," + ",".join(["nan"] * 20) + "\n",
    )
    write_flight(base / "cut_propeller_M3_2mm" / "E1_log01.csv.gz", trim, 5.0, seed=11)
    ctrl = tmp_path / "controller_data"
    for i, yaw in enumerate((6.0, 6.4, 6.2)):
        write_controller(ctrl / "normal_flight" / f"E1_log0{i}.csv", yaw, seed=i)
    write_controller(ctrl / "cut_propeller_M3_1mm" / "E1_log00.csv", 8.0, seed=5)
    return tmp_path


def test_shares_skips_and_scores(small_set: Path) -> None:
    flights = load(small_set)
    assert [f.cut_mm for f in flights] == [0.0, 0.0, 0.0, 2.0, 2.0]
    assert [f.n_skipped for f in flights] == [0, 0, 0, 2, 0]  # the bad rows counted, skipped
    assert all(f.n_steady == 400 for f in flights)  # the ground rows are not steady
    modes = score(flights)
    series = modes["series"]["cuts"]
    assert modes["series"]["healthy_largest_deviation_pct_max"] < 0.3  # command noise only
    cut = series["2mm"]
    assert cut["isolation_m3_pct"] == 100.0 and cut["separated_pct"] == 100.0
    # the 5 % rise less its share of the mean over four motors (the log share is mean-free)
    assert cut["m3_deviation_pct"]["mean"] == pytest.approx(5.0 * 0.75, abs=0.2)
    # without the baseline the trim alone names M3 on every healthy flight
    assert modes["uncalibrated"]["cuts"]["0mm"]["isolation_m3_pct"] == 100.0
    one = modes["one_flight"]["cuts"]
    assert one["0mm"]["n"] == 3 * 2 and one["2mm"]["n"] == 2 * 3  # every other healthy flight
    # no other series: no baseline, no rows
    assert modes["other_series"]["cuts"] == {}
    assert math.isnan(modes["other_series"]["healthy_largest_deviation_pct_max"])


def test_spin_group_and_yaw_demand(small_set: Path) -> None:
    flights = load(small_set)
    cut = score(flights)["series"]["cuts"]["2mm"]
    # M3 up 3.75 %, the other three down 1.25 %: M1 is in M3's group, M2 and M4 are not
    assert cut["group_component_pct"]["mean"] == pytest.approx(0.5 * (3.75 - 1.25) + 1.25, abs=0.2)
    assert crazypad.group_component(np.array([1.0, -1.0, 3.0, -3.0])) == pytest.approx(4.0)
    yaw = crazypad.load_controller(small_set)
    assert [f.yaw_pct for f in yaw] == pytest.approx([6.0, 6.4, 6.2, 8.0], abs=0.05)
    assert all(f.n_steady == 300 for f in yaw)  # neither the ground nor the fast turn
    got = crazypad.score_yaw(yaw)
    assert got["healthy_yaw_pct"] == {"E1": [6.0, 6.4]}
    one = got["cuts"]["1mm"]
    assert one["above_every_healthy_pct"] == 100.0
    assert one["rise_pct"]["mean"] == pytest.approx(8.0 - 6.2, abs=0.05)
    assert got["cuts"]["0mm"]["above_every_healthy_pct"] is None


def test_no_controller_data_no_yaw_check(tmp_path: Path) -> None:
    assert crazypad.load_controller(tmp_path) == []
    assert crazypad.score_yaw([]) == {"healthy_yaw_pct": {}, "cuts": {}}


def test_too_few_steady_rows_leave_the_flight_out(tmp_path: Path) -> None:
    base = tmp_path / "motor_data"
    write_flight(base / "normal_flight" / "E1_log00.csv.gz", [0, 0, 0, 0], 0.0, seed=0)
    write_flight(base / "normal_flight" / "E1_log01.csv.gz", [0, 0, 0, 0], 0.0, seed=1, n=50)
    write_flight(base / "cut_propeller_M3_3mm" / "E1_log00.csv.gz", [0, 0, 0, 0], 9.0, seed=2)
    flights = load(tmp_path)
    assert flights[1].log_share is None and flights[1].n_steady == 50
    cuts = score(flights)["series"]["cuts"]
    # the one healthy flight with a share has no other to be read against; the cut flight has it
    assert "0mm" not in cuts and cuts["3mm"]["n"] == 1


def test_bad_input_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FdiError, match="no motor_data"):
        load(tmp_path)
    base = tmp_path / "motor_data"
    write_flight(base / "normal_flight" / "E1_log00.csv.gz", [0, 0, 0, 0], 0.0, seed=0)
    with pytest.raises(FdiError, match="both healthy"):
        load(tmp_path)
    bad = base / "cut_propeller_M3_1mm" / "E1_log00.csv"
    bad.parent.mkdir(parents=True)
    bad.write_text("timestamp,motor.m1,motor.m2\n0,1,2\n")
    with pytest.raises(FdiError, match=r"no column motor\.m3, motor\.m4"):
        load(tmp_path)
    bad.unlink()
    (base / "cut_propeller_M3_1mm" / "log00.csv").write_text(HEADER + "\n")
    with pytest.raises(FdiError, match="series"):
        load(tmp_path)


def test_cli_writes_the_report(small_set: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    assert crazypad.main(["--data", str(small_set), "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_flights"] == 5 and metrics["n_rows_skipped"] == 2
    assert metrics["controller_yaw"]["n_flights"] == 4
    report = (out / "report.md").read_text()
    assert "| series | 2mm | 2 | 100 % |" in report
    assert "| 1mm | 1 | +1.8" in report


@pytest.fixture
def crazypad_dir() -> Path:
    if not CRAZYPAD.is_dir():
        pytest.skip(f"CrazyPAD folder {CRAZYPAD} is absent (expected in ../shared/data)")
    return CRAZYPAD


def test_real_flights(crazypad_dir: Path) -> None:
    """The findings docs/evaluation.md reports from the real flights."""
    flights = load(crazypad_dir)
    assert len(flights) == 27 and sum(f.cut_mm == 0.0 for f in flights) == 12
    assert all(f.n_skipped == 0 and f.log_share is not None for f in flights)
    modes = score(flights)
    # the vehicle's own trim: M3 has the largest share on every healthy flight
    assert modes["uncalibrated"]["cuts"]["0mm"]["isolation_m3_pct"] == 100.0
    series = modes["series"]
    three = series["cuts"]["3mm"]
    assert three["isolation_m3_pct"] == 100.0 and three["separated_pct"] == 100.0
    assert 6.0 < three["m3_deviation_pct"]["mean"] < 11.0
    # 1 and 2 mm stay inside the healthy flights' spread on this vehicle
    assert series["cuts"]["1mm"]["separated_pct"] == 0.0
    assert series["cuts"]["2mm"]["separated_pct"] == 0.0
    spread = crazypad.healthy_spread(flights)
    assert sorted(spread) == ["E8", "E9"] and max(spread["E8"]) > 2.0  # the trim moves
    # the controller's yaw demand: every cut flight above every healthy flight of its session,
    # and its smallest rise above the largest of a healthy flight read against the others
    yaw = crazypad.score_yaw(crazypad.load_controller(crazypad_dir))
    assert all(yaw["cuts"][c]["above_every_healthy_pct"] == 100.0 for c in ("1mm", "2mm", "3mm"))
    lowest = min(yaw["cuts"][c]["rise_pct"]["min"] for c in ("1mm", "2mm", "3mm"))
    assert lowest > yaw["cuts"]["0mm"]["rise_pct"]["max"]
    # a baseline from the other session misses half the 3 mm flights
    assert modes["other_series"]["cuts"]["3mm"]["isolation_m3_pct"] < 100.0
