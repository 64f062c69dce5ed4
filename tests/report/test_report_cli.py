"""``fdi-monitor report``: pages and PNGs from the daemon's own replay; light imports; clear errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from monitor.__main__ import main as fdi_monitor
from monitor.report import FLEET_EXTRA, MissingExtraError, require

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "daemon"
FAULT = FIXTURES / "hover_r4_tip15_at15s.bin"
HEAVY = ("ray", "plotly", "pandas", "pyarrow", "matplotlib", "websockets")


def test_report_modules_import_light() -> None:
    """``import monitor`` and every report module leave the fleet extra unimported."""
    mods = "monitor, monitor.report, monitor.report.record, monitor.report.page, "
    mods += "monitor.report.png, monitor.report.cli, monitor.report.fleet, monitor.report.onray"
    code = f"import sys, {mods}; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == ""


def test_a_missing_extra_names_the_install() -> None:
    with pytest.raises(MissingExtraError, match=r"pip install '\.\[fleet\]'"):
        require("no_such_module_fdi", "the post-flight report")
    assert FLEET_EXTRA == "pip install '.[fleet]'"


def test_the_report_replays_as_the_daemon_does(tmp_path: Path) -> None:
    """Same states as ``fdi-monitor --connect LOG --output x.jsonl``: one code path."""
    pytest.importorskip("plotly", reason="the report needs the fleet extra")
    from monitor.report.record import replay_log

    jsonl = tmp_path / "states.jsonl"
    assert fdi_monitor(["--connect", str(FAULT), "--output", str(jsonl)]) == 0
    lines = [json.loads(x) for x in jsonl.read_text().splitlines()]
    rec = replay_log(FAULT)
    assert len(lines) == len(rec.t_s)
    assert [x["monitor_state"] for x in lines] == rec.monitor_state
    assert [x["rotor_states"] for x in lines] == rec.rotor_states
    sev = np.array([x["severity"] or [np.nan] * 6 for x in lines], dtype=float)
    np.testing.assert_allclose(sev, rec.severity, atol=1e-5)
    assert rec.truth is not None and rec.truth[0].rotor == 4 and rec.truth[0].onset_s == 15.0
    assert [v.rotor for v in rec.damaged()] == [4]


def test_report_command_writes_page_and_png(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("plotly", reason="the report needs the fleet extra")
    pytest.importorskip("matplotlib", reason="the PNG needs the fleet extra")
    out = tmp_path / "out"
    assert (
        fdi_monitor(["report", str(FAULT), str(FIXTURES / "hover_healthy.bin"), "--out", str(out)])
        == 0
    )
    for stem in ("hover_r4_tip15_at15s", "hover_healthy"):
        assert (out / f"{stem}.html").stat().st_size > 1_000_000  # plotly.js inline
        assert (out / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "Rotor 4 FAULT" in text and "All 6 rotors HEALTHY" in text
    page = (out / "hover_r4_tip15_at15s.html").read_text()
    assert "Truth (simulator label): rotor 4 tip loss 15.0 % from t = 15.0 s." in page
    assert "hexa-x-rpm" in page  # the model used


def test_report_of_a_missing_log_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("plotly", reason="the report needs the fleet extra")
    assert fdi_monitor(["report", str(tmp_path / "nope.bin"), "--out", str(tmp_path)]) == 2
    assert "no such log file" in capsys.readouterr().err


def test_a_bad_log_fails_its_page_only(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("plotly", reason="the report needs the fleet extra")
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\xa3\x95" + b"\x00" * 500)
    out = tmp_path / "out"
    assert fdi_monitor(["report", str(bad), str(FAULT), "--out", str(out), "--no-png"]) == 1
    assert (out / "hover_r4_tip15_at15s.html").is_file() and not (out / "bad.html").exists()


def test_a_real_log_out_of_the_models_domain_has_a_page(
    real_logs_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A real log of a frame that no model of the models folder serves (ArduPilot SITL's
    hexa-plus, judged against hexa-X models only): the page says why there is no verdict, in the
    vehicle's own six rotors, and never calls a rotor healthy."""
    pytest.importorskip("plotly", reason="the report needs the fleet extra")
    from monitor.report.page import verdict_words, write_page
    from monitor.report.record import monitor_config, replay_log
    from training.fixtures import make_test_model

    models = tmp_path / "hexa-x-models"
    models.mkdir()
    make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm")
    make_test_model(models / "hexa-x-pwm.onnx", rotor_channel="pwm")
    log = real_logs_dir / "hexaplus_rrc_sitl_m3_fail_crash.bin"
    monkeypatch.setenv("FDI_MODEL_MODELS_DIR", str(models))
    rec = replay_log(log, monitor_config(log))
    assert rec.rotor_count == 6 and rec.frame is not None and rec.frame.name == "hexa-plus"
    assert set(rec.monitor_state) == {"UNKNOWN"} and rec.unknown_share == 1.0
    words, named = verdict_words(rec)
    assert words.startswith("No verdict") and "out of domain" in words and named == []
    assert {v.state for v in rec.final()} == {"UNKNOWN"}
    page = write_page(rec, tmp_path, "hexa-plus").read_text()
    assert "class='UNKNOWN'" in page
