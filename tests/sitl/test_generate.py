"""sitl.generate: planning, presets, determinism, manifest, and logs that the readers accept."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader

from monitor.errors import ConfigError
from monitor.logs.readers import read_bin
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.timeline import build_timeline
from sitl.generate import GenerateOptions, apply_preset, generate, options_from_args, plan_flights
from sitl.labels import read_label

ROOT = Path(__file__).resolve().parents[2]


def test_single_faults_draw_continuous_severities() -> None:
    plans = plan_flights(GenerateOptions(out=Path("x"), flights=200, seed=3, faults="single"))
    sev = np.array([f.faults[0][2] for f in plans])
    assert all(len(f.faults) == 1 for f in plans)
    assert sev.min() >= 0.01 and sev.max() <= 0.20
    assert len(np.unique(sev)) == 200  # continuous, not five levels
    off_grid = np.abs(sev / 0.05 - np.round(sev / 0.05)) > 0.02
    assert off_grid.mean() > 0.5
    assert {f.faults[0][0] for f in plans} == set(range(1, 7))  # every rotor gets faults


def test_severity_list_fixed_faults_onsets_and_missions() -> None:
    base = GenerateOptions(out=Path("x"), flights=40, seed=1, duration_s=30.0)
    listed = plan_flights(GenerateOptions(**{**base.__dict__, "severities": (0.0, 0.05, 0.1)}))
    assert {f.faults[0][2] for f in listed} <= {0.0, 0.05, 0.1}
    fixed = plan_flights(
        GenerateOptions(**{**base.__dict__, "fixed_faults": ((3, 0.12, 20.0), (5, 0.07, None))})
    )
    assert all(f.faults == ((3, "tip_loss", 0.12, 20.0), (5, "tip_loss", 0.07, 0.0)) for f in fixed)
    rand = plan_flights(GenerateOptions(**{**base.__dict__, "faults": "random", "onset": "random"}))
    assert all(len(f.faults) == 6 for f in rand)
    onsets = [f.faults[0][3] for f in rand]
    assert 7.5 <= min(onsets) and max(onsets) <= 19.5 and len(set(onsets)) > 30
    mix = plan_flights(GenerateOptions(**{**base.__dict__, "mission": "mix"}))
    assert {f.mission for f in mix} == {"hover", "paper", "trajectory", "random"}
    assert all(
        not f.faults for f in plan_flights(GenerateOptions(**{**base.__dict__, "faults": "none"}))
    )
    # the plan of flight i depends on (seed, i) only
    assert (
        plan_flights(GenerateOptions(**{**base.__dict__, "flights": 5})) == plan_flights(base)[:5]
    )


def test_presets() -> None:
    sim = apply_preset(GenerateOptions(out=Path("x"), preset="paper-sim"))
    plans = plan_flights(sim)
    assert len(plans) == 200 and {p.mission for p in plans} == {"paper"}
    assert all(p.duration_s == 30.0 and len(p.faults) == 6 for p in plans)
    assert max(f[2] for p in plans for f in p.faults) <= 0.10
    assert all(f[3] == 0.0 for p in plans for f in p.faults)
    # command-line options win over the preset's
    assert options_from_args(["--out", "x", "--preset", "paper-sim", "--flights", "3"]).flights == 3
    exp = plan_flights(apply_preset(GenerateOptions(out=Path("x"), preset="paper-experiment")))
    faulty = [p for p in exp if p.faults]
    assert len(faulty) == 6 * 4 * 2 * 3 and len(exp) - len(faulty) == 2 * 3 * 2
    assert {(f.faults[0][0], f.faults[0][2]) for f in faulty} == {
        (r, s) for r in range(1, 7) for s in (0.05, 0.10, 0.15, 0.20)
    }
    assert {p.mission for p in exp} == {"hover", "trajectory"}
    assert all(0.4 * p.duration_s <= p.faults[0][3] <= 0.6 * p.duration_s for p in faulty)


@pytest.mark.parametrize(
    "change",
    [
        {"flights": 0},
        {"frame": "octa"},
        {"mission": "loop"},
        {"max_severity": 0.5},
        {"fixed_faults": ((7, 0.1, None),)},
        {"fixed_faults": ((1, 0.1, 99.0),)},
        {"wind": "gale"},
        {"cg_spread_mm": -1.0},
    ],
)
def test_bad_options_raise(change: dict, tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        generate(GenerateOptions(out=tmp_path, progress=False, **change))


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_generate_is_deterministic_for_any_jobs(tmp_path: Path) -> None:
    common = dict(
        flights=4,
        seed=11,
        duration_s=6.0,
        mission="hover",
        faults="single",
        onset="random",
        batch=2,
        progress=False,
    )
    m1 = generate(GenerateOptions(out=tmp_path / "a", jobs=1, **common))
    m2 = generate(GenerateOptions(out=tmp_path / "b", jobs=2, **common))
    a, b = _files(tmp_path / "a"), _files(tmp_path / "b")
    assert a == b and m1 == m2
    assert sorted(a) == sorted(
        [f"flight_{i:05d}.{ext}" for i in range(4) for ext in ("bin", "json")] + ["manifest.json"]
    )
    assert json.loads(a["manifest.json"]) == m1
    for e in m1["flights"]:
        assert hashlib.sha256(a[e["log"]]).hexdigest() == e["sha256"]
        label = read_label(tmp_path / "a" / e["label"])
        assert label["faults"] == e["faults"] and label["rotor_count"] == 6
        assert 0.01 <= label["faults"][0]["severity"] <= 0.20
    assert m1["arguments"]["seed"] == 11 and "jobs" not in m1["arguments"]
    assert m1["summary"]["flights"] == 4
    other = generate(
        GenerateOptions(out=tmp_path / "c", jobs=1, **{**common, "seed": 12, "flights": 1})
    )
    assert other["flights"][0]["sha256"] != m1["flights"][0]["sha256"]


def test_cli_logs_parse_with_pymavlink_and_inspect(tmp_path: Path) -> None:
    out = tmp_path / "data"
    cmd = [
        sys.executable,
        "-m",
        "sitl",
        "generate",
        "--out",
        str(out),
        "--flights",
        "2",
        "--seed",
        "5",
        "--duration",
        "20",
        "--mission",
        "paper",
        "--fault",
        "3:0.12@10",
        "--jobs",
        "1",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert "generate 2/2" in res.stderr  # the progress bar
    manifest = json.loads((out / "manifest.json").read_text())
    for e in manifest["flights"]:
        assert e["faults"] == [
            {"rotor": 3, "kind": "tip_loss", "severity": 0.12, "onset_s": 10.0, "blades": "all"}
        ]
        df = DFReader.DFReader_binary(str(out / e["log"]))
        counts: dict[str, int] = {}
        while (m := df.recv_msg()) is not None:
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
        df.close()
        for name in ("ATT", "RATE", "XKF1", "XKF4", "ESC", "RCOU", "BAT", "IMU", "VIBE", "PARM"):
            assert counts.get(name, 0) > 0, name
    if not (ROOT / "monitor" / "inspect.py").exists():
        pytest.skip("monitor/inspect.py (fdi-monitor inspect) is not in this checkout yet")
    for e in manifest["flights"]:
        res = subprocess.run(
            [sys.executable, "-m", "monitor", "inspect", "--json", str(out / e["log"])],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=ROOT,
        )
        assert res.returncode == 0, res.stderr
        info = json.loads(res.stdout)
        assert info["frame"] == "hexa-x" and info["rotor_count"] == 6
        assert info["rotor_channel"] == "rpm"
        assert info["windows"] > 0


@pytest.mark.parametrize(("frame", "rotors"), [("quad-x", 4), ("hexa-plus", 6)])
def test_other_frames_read_back_as_their_frame(tmp_path: Path, frame: str, rotors: int) -> None:
    m = generate(
        GenerateOptions(
            out=tmp_path,
            flights=1,
            seed=2,
            duration_s=8.0,
            frame=frame,
            mission="hover",
            progress=False,
        )
    )
    timeline = build_timeline(read_bin(tmp_path / m["flights"][0]["log"]), PipelineConfig())
    assert timeline.frame.name == frame and timeline.rotor_count == rotors
    assert timeline.rotor_channel == "rpm"
    # a simulated log may have a gap (the log-format effect); nothing else is amiss
    assert not [w for w in timeline.warnings if "data gap" not in w]
    assert read_label(tmp_path / m["flights"][0]["label"])["rotor_count"] == rotors


def test_cg_spread_widens_only_the_horizontal_cg_shift(tmp_path: Path) -> None:
    common = dict(
        flights=6, seed=21, duration_s=3.0, mission="hover", faults="none", progress=False, jobs=1
    )
    base = generate(GenerateOptions(out=tmp_path / "a", **common))
    wide = generate(GenerateOptions(out=tmp_path / "b", cg_spread_mm=20.0, **common))
    assert "cg_spread_mm" not in base["arguments"]  # default data sets keep their manifests
    assert wide["arguments"]["cg_spread_mm"] == 20.0

    def cg(d: Path) -> np.ndarray:
        return np.array([read_label(p)["flight"]["cg_shift_m"] for p in sorted(d.glob("f*.json"))])

    a, b = cg(tmp_path / "a"), cg(tmp_path / "b")
    assert np.abs(a).max() <= 0.004 + 1e-12 and np.abs(b[:, :2]).max() > 0.01
    assert np.abs(b[:, :2]).max() <= 0.04 + 1e-12
    np.testing.assert_array_equal(a[:, 2], b[:, 2])  # the vertical shift as by default
