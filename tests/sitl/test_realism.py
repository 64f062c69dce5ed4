"""The realism report's statistics: on the shared real logs they give the real column of
docs/realism.md (regression), and the command writes its table and JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sitl.realism import cut_effect, flat, log_stats, main

# (statistic, low, high) measured on the real logs; the ranges are the table's, a little widened
RRC_HOVER = [
    ("rcou_std_us", 35, 50),
    ("rcou_step_us", 35, 50),
    ("rcou_share_above_1hz", 0.65, 0.80),
    ("spread_us", 30, 65),
    ("rcou_wander_us", 9.0, 16.0),
    ("rate_rp_std_dps", 7.0, 9.0),
    ("rate_y_std_dps", 3.0, 4.5),
    ("imu_gyro_share_above_2hz", 0.70, 0.90),
    ("vibe_x_mps2", 2.5, 3.2),
    ("vibe_y_mps2", 4.8, 5.8),
    ("vibe_z_mps2", 9.0, 11.0),
    ("ekf_vel_step_std_mps", 0.009, 0.035),
    ("batt_drift_v_per_min", -0.40, -0.28),
    ("rcou_per_volt_us", -120, -60),
    ("rcou_rate_hz", 9.5, 9.9),
    ("rcou_jitter_ms", 1.0, 2.0),
    ("imu_instances", 3, 3),
    ("mot_bat_volt_max", 0, 0),
]


def _check(stats: dict[str, float], expected: list[tuple[str, float, float]]) -> None:
    bad = {k: stats.get(k) for k, lo, hi in expected if not lo <= stats.get(k, float("nan")) <= hi}
    assert not bad, bad


def test_rrc_good_prop_hover_gives_the_real_column(real_logs_dir: Path) -> None:
    st = log_stats(real_logs_dir / "quad_rrc_real_goodprop_hover_1.bin")
    assert not st["relaxed"] and st["hover_s"] > 30
    _check(flat(st), RRC_HOVER)
    assert 900 < st["format"]["parm_count"] < 1100


def test_andy_before_its_failure_and_discuss_0039(real_logs_dir: Path) -> None:
    andy = flat(log_stats(real_logs_dir / "quad_andy8901_real_crash_m1_thrustloss.bin", 29.7))
    _check(andy, [("rcou_std_us", 7, 14), ("rcou_step_us", 8, 12), ("spread_us", 60, 90)])
    d39 = flat(log_stats(real_logs_dir / "quad_discuss_real_ac346_nkf1_0039.bin"))
    _check(d39, [("rcou_std_us", 30, 50), ("rcou_step_us", 30, 46), ("spread_us", 22, 34)])
    d36 = flat(log_stats(real_logs_dir / "quad_discuss_real_ac344_nkf1_0036.bin"))
    _check(d36, [("rcou_step_us", 6, 10), ("rcou_wander_us", 7, 12)])  # the quiet end


def test_a_gap_is_found_and_a_cut_propeller_measured(real_logs_dir: Path) -> None:
    st = log_stats(real_logs_dir / "quad_rrc_real_propcut20mm_straight_1.bin")
    assert st["format"]["RCOU"]["longest_gap_s"] > 9.0
    good = log_stats(real_logs_dir / "quad_rrc_real_goodprop_hover_1.bin")
    cut = log_stats(real_logs_dir / "quad_rrc_real_propcut25mm_hover_1.bin")
    eff = cut_effect(good, cut)
    assert eff["cut_motor"] == 1 and 60 < eff["cut_motor_offset_us"] < 90
    assert 0.7 < eff["rate_std_ratio"] < 1.1


def test_command_prints_the_table_and_writes_json(
    real_logs_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = real_logs_dir / "quad_andy8901_real_crash_m1_thrustloss.bin"
    assert main([f"{log}@29.7", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "| RCOU std / mean step (us) |" in out
    rep = json.loads((tmp_path / "realism.json").read_text())
    assert rep["real"][0]["relaxed"] is True and rep["table"] in out
