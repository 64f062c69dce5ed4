"""``fdi-monitor fleet`` on a local Ray of 2 workers: the table, the index, failures as rows."""

from __future__ import annotations

import importlib.util
import math
import shutil
from pathlib import Path

import pytest

if importlib.util.find_spec("ray") is None:  # not imported here: onray sets Ray up first
    pytest.skip("fleet runs need the fleet extra: pip install '.[fleet]'", allow_module_level=True)
pd = pytest.importorskip("pandas", reason="the fleet table needs the fleet extra")

from monitor.errors import FrameError  # noqa: E402
from monitor.pipeline.frames import frame_by_name  # noqa: E402
from monitor.report import onray  # noqa: E402
from monitor.report.fleet import FleetJob, find_logs, fleet_row, main  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures" / "daemon"


@pytest.fixture
def logdir(tmp_path: Path) -> Path:
    d = tmp_path / "logs"
    (d / "a").mkdir(parents=True)
    (d / "b").mkdir()
    for name in ("hover_r4_tip15_at15s", "hover_healthy"):
        shutil.copy(FIXTURES / f"{name}.bin", d / "a" / f"{name}.bin")
        shutil.copy(FIXTURES / f"{name}.json", d / "a" / f"{name}.json")
    shutil.copy(FIXTURES / "hover_healthy.bin", d / "b" / "hover_healthy.bin")  # same stem
    (d / "b" / "garbage.bin").write_bytes(b"\xa3\x95" + bytes(range(256)) * 4)
    data = (FIXTURES / "hover_healthy.bin").read_bytes()
    (d / "b" / "truncated.bin").write_bytes(data[:300])
    (d / "b" / "empty.bin").write_bytes(b"")
    return d


def test_fleet_on_two_ray_workers(ray_local: None, logdir: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main([str(logdir), "--out", str(out), "--num-cpus", "2"]) == 0
    df = pd.read_parquet(out / "fleet.parquet")
    assert len(df) == 6
    assert list(pd.read_csv(out / "fleet.csv")["log"]) == list(df["log"])
    by = {
        Path(p).relative_to(logdir).as_posix(): row
        for p, row in zip(df["log"], df.to_dict("records"), strict=True)
    }
    fault = by["a/hover_r4_tip15_at15s.bin"]
    assert fault["error"] == "" and fault["damaged_rotors"] == "4"
    assert fault["rotor4_state"] == "FAULT"
    assert 0.10 < fault["rotor4_severity"] < 0.20
    assert fault["first_alert_rotor"] == 4 and 15.0 < fault["first_alert_s"] < 25.0
    assert fault["truth_rotors"] == "4" and fault["frame"] == "hexa-x"
    assert 0.0 < fault["unknown_share"] < 0.5 and "window filling" in fault["unknown_reasons"]
    healthy = by["a/hover_healthy.bin"]
    assert [healthy[f"rotor{k}_state"] for k in range(1, 7)] == ["HEALTHY"] * 6
    assert healthy["vehicle"] == "sim:ref"
    for bad in ("b/garbage.bin", "b/empty.bin"):
        assert by[bad]["error"], bad  # a row with its error, the run went on
    short = by["b/truncated.bin"]  # a log, but nothing the monitor can judge: UNKNOWN, no error
    assert short["error"] == "" and short["verdict"].startswith("No verdict")
    assert short["rotor1_state"] == "UNKNOWN"
    pages = {p for p in df["page"] if p}
    assert len(pages) == 4  # the two hover_healthy logs: two pages
    index = (out / "index.html").read_text()
    for p in pages:
        assert (out / p).is_file() and f"href='{p}'" in index


def test_serial_and_ray_rows_agree(ray_local: None, tmp_path: Path) -> None:
    logs = [FIXTURES / "hover_r4_tip15_at15s.bin", FIXTURES / "hover_healthy.bin"]
    jobs = [FleetJob(str(p), str(tmp_path), p.stem, pages=False) for p in logs]
    serial = [fleet_row(j) for j in jobs]
    on_ray = [o.get() for o in onray.ray_map(fleet_row, jobs)]
    for a, b in zip(serial, on_ray, strict=True):
        for k in ("verdict", "damaged_rotors", "first_alert_s", "rotor4_severity", "alerts"):
            assert a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])), k


def test_ray_map_keeps_order_and_turns_failures_into_outcomes(ray_local: None) -> None:
    outs = list(onray.ray_map(frame_by_name, ["hexa-x", "nope", "quad-x"], ahead=2))
    assert [o.ok for o in outs] == [True, False, True]
    assert outs[0].get().name == "hexa-x" and outs[2].get().name == "quad-x"
    assert "FrameError" in outs[1].error and "nope" in outs[1].error
    with pytest.raises(FrameError):
        outs[1].get()


def test_local_ray_is_small(ray_local: None) -> None:
    import ray

    assert ray.cluster_resources().get("CPU") == 2.0
    assert ray.util.get_node_ip_address() == "127.0.0.1"  # its servers bind the loopback only
    assert onray.task_overhead_s(20) < 1.0


def test_find_logs_takes_folders_and_globs(logdir: Path) -> None:
    assert len(find_logs([str(logdir)])) == 6
    assert [p.name for p in find_logs([str(logdir / "a" / "*.bin")])] == [
        "hover_healthy.bin",
        "hover_r4_tip15_at15s.bin",
    ]
    assert find_logs([str(logdir / "nothing*.bin")]) == []
