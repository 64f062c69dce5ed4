"""A hexa-X model serves a HEXA CW_X vehicle through the explicit permutation by motor position
(``monitor.pipeline.frames.position_permutation``, ``../shared/FRAMES.md``); alerts name the vehicle's own
motor numbers."""

from __future__ import annotations

import asyncio
import io
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import ROOT
from prometheus_client import CollectorRegistry

from monitor.daemon import mavout
from monitor.daemon.config import cli_overrides, load_config
from monitor.daemon.live import Daemon
from monitor.daemon.sdnotify import Notifier
from monitor.logs.dataflash import DataFlashLog
from monitor.pipeline.frames import FRAMES, position_permutation, same_geometry

FAULT_LOG = ROOT / "tests" / "fixtures" / "daemon" / "hover_r4_tip15_at15s.bin"
MODELS = ROOT / "models"
HEADER = 3  # A3 95 type


def test_hexa_cw_x_onto_hexa_x_by_position() -> None:
    order = position_permutation(FRAMES["hexa-cw-x"], FRAMES["hexa-x"])
    assert order == (2, 5, 6, 3, 1, 4)
    x, cw = FRAMES["hexa-x"].motors, FRAMES["hexa-cw-x"].motors
    for k, m in enumerate(order):  # same place, same spin: never by number alone
        a, b = x[k], cw[m - 1]
        assert (a.roll, a.pitch, a.rotation) == (b.roll, b.pitch, b.rotation)
    assert position_permutation(FRAMES["quad-cw-x"], FRAMES["quad-x"]) == (1, 3, 4, 2)
    assert position_permutation(FRAMES["hexa-x"], FRAMES["hexa-x"]) == (1, 2, 3, 4, 5, 6)


def test_other_geometries_have_no_permutation() -> None:
    assert position_permutation(FRAMES["hexa-plus"], FRAMES["hexa-x"]) is None
    assert position_permutation(FRAMES["hexa-h"], FRAMES["hexa-x"]) is None  # wider arms
    assert position_permutation(FRAMES["quad-x"], FRAMES["hexa-x"]) is None
    assert same_geometry(FRAMES["hexa-plus"]) == []
    assert "hexa-x" in {f.name for f, _ in same_geometry(FRAMES["hexa-cw-x"])}


def _as_cw_x(src: Path, dst: Path) -> tuple[int, ...]:
    """The hexa-X fixture rewritten as a HEXA CW_X vehicle flying the same flight: FRAME_TYPE 14,
    and each hexa-X motor's output and ESC instance moved to the CW_X motor at its position."""
    order = position_permutation(FRAMES["hexa-cw-x"], FRAMES["hexa-x"])
    assert order is not None
    shutil.copyfile(src, dst)
    df = DataFlashLog(src)
    buf = bytearray(dst.read_bytes())
    for off in df.offsets("PARM"):
        name = bytes(buf[off + HEADER + 8 : off + HEADER + 24]).rstrip(b"\0")
        if name == b"FRAME_TYPE":
            struct.pack_into("<f", buf, off + HEADER + 24, 14.0)
    for off in df.offsets("RCOU"):
        at = off + HEADER + 8
        old = struct.unpack_from("<6H", buf, at)
        new = list(old)
        for k, m in enumerate(order):  # hexa-X motor k + 1 -> CW_X motor m (output m)
            new[m - 1] = old[k]
        struct.pack_into("<6H", buf, at, *new)
    for off in df.offsets("ESC"):
        at = off + HEADER + 8
        buf[at] = order[buf[at]] - 1
    dst.write_bytes(bytes(buf))
    return order


def test_hexa_x_model_serves_a_cw_x_vehicle_naming_its_own_motor(tmp_path: Path) -> None:
    if not (MODELS / "hexa-x-rpm.onnx").exists():
        pytest.skip("models/hexa-x-rpm.onnx is not shipped yet (issue 4)")
    log = tmp_path / "cw_x_fault.bin"
    order = _as_cw_x(FAULT_LOG, log)
    assert DataFlashLog(log).params["FRAME_TYPE"] == 14.0
    vehicle_motor = order[4 - 1]  # the fixture damages hexa-X rotor 4
    assert vehicle_motor == 3
    out = tmp_path / "cw.jsonl"
    pairs = {"link.url": str(log), "model.models_dir": str(MODELS), "output.jsonl": str(out)}
    cfg = load_config(None, environ={}, cli=cli_overrides(pairs))
    stdout = io.StringIO()
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=stdout)
    assert asyncio.run(d.run()) == 0
    text = stdout.getvalue()
    assert d.engine.domain_error == "", text
    assert d.engine.model_order == order
    assert d.summary.valid > 0
    assert {a.rotor for a in d.summary.alerts} == {vehicle_motor}, text
    assert mavout.transition_text(d.summary.alerts[0])[1].startswith(
        f"FDI: rotor {vehicle_motor} damage "
    )
    # the same windows as the hexa-X flight, severities moved to the vehicle's numbering
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    peak = np.nanmax([x["severity"] for x in lines if x["severity"] is not None], axis=0)
    assert int(np.argmax(peak)) + 1 == vehicle_motor


def _replay_severities(log: Path, out: Path, calibration: Path | None) -> tuple[Daemon, np.ndarray]:
    pairs = {"link.url": str(log), "model.models_dir": str(MODELS), "output.jsonl": str(out)}
    if calibration is not None:
        pairs["model.calibration"] = str(calibration)
    cfg = load_config(None, environ={}, cli=cli_overrides(pairs))
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=io.StringIO())
    assert asyncio.run(d.run()) == (0 if d.summary.valid else 3)  # 3: judged nothing
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    return d, np.array([x["severity"] for x in lines if x["severity"] is not None])


def test_a_calibrated_cw_x_vehicle_is_served_with_its_baseline_reordered(tmp_path: Path) -> None:
    """A CW_X vehicle's calibration (its own motor numbers) is put in the hexa-X model's rotor
    order: the CW_X flight with it scores exactly as the same hexa-X flight with the same
    baseline written in hexa-X numbers."""
    if not (MODELS / "hexa-x-rpm.onnx").exists():
        pytest.skip("models/hexa-x-rpm.onnx is not shipped yet (issue 4)")
    from monitor.model.calibrate import Calibration

    log = tmp_path / "cw_x_fault.bin"
    order = _as_cw_x(FAULT_LOG, log)
    share = (1.004, 0.997, 1.002, 0.996, 1.003, 0.998)  # CW_X motors 1..6
    cw = Calibration(frame="hexa-cw-x", rotor_channel="rpm", share=share)
    cw.save(tmp_path / "cw.yaml")
    as_x = cw.in_model_order(order, "hexa-x")
    assert as_x.share == tuple(share[m - 1] for m in order)
    as_x.save(tmp_path / "x.yaml")
    d_cw, sev_cw = _replay_severities(log, tmp_path / "cw.jsonl", tmp_path / "cw.yaml")
    assert d_cw.engine.domain_error == "" and d_cw.engine.model_order == order
    d_x, sev_x = _replay_severities(FAULT_LOG, tmp_path / "x.jsonl", tmp_path / "x.yaml")
    assert d_x.engine.model_order is None and len(sev_x) == len(sev_cw) > 0
    # vehicle motor order[k] is hexa-X rotor k + 1
    np.testing.assert_allclose(sev_cw[:, [m - 1 for m in order]], sev_x, atol=1e-6)
    # the baseline is applied (not silently dropped); a hexa-X file on this vehicle is refused
    _, plain = _replay_severities(log, tmp_path / "plain.jsonl", None)
    assert np.abs(plain - sev_cw).max() > 0.002
    d_bad, _ = _replay_severities(log, tmp_path / "bad.jsonl", tmp_path / "x.yaml")
    assert "calibration is for frame 'hexa-x'" in d_bad.engine.domain_error


def test_octa_layouts_are_arducopters() -> None:
    """Octa X and octa-quad X as AP_MotorsMatrix lays them out: motor 1 of octa X front right at
    22.5 deg, CW; octa-quad X's coaxial pairs share an arm and spin apart."""
    octa = FRAMES["octa-x"].motors
    assert [m.rotation for m in octa] == [-1, -1, 1, 1, 1, 1, -1, -1]
    assert (octa[0].roll, octa[0].pitch) == pytest.approx((-0.2071068, 0.5))
    assert (octa[2].roll, octa[2].pitch) == pytest.approx((-0.5, 0.2071068))
    assert [m.test_order for m in octa] == [1, 5, 2, 4, 8, 6, 7, 3]
    quad = FRAMES["octa-quad-x"].motors
    for top, bottom in ((1, 6), (2, 5), (3, 8), (4, 7)):  # ArduPilot's numbering of the pairs
        a, b = quad[top - 1], quad[bottom - 1]
        assert (a.roll, a.pitch) == (b.roll, b.pitch) and a.rotation == -b.rotation
    assert same_geometry(FRAMES["octa-x"]) == []  # octa CW_X spins the other way round
    # a CW_X model serves an octa-quad X vehicle: its motor k reads the vehicle motor at entry k
    assert position_permutation(FRAMES["octa-quad-x"], FRAMES["octa-quad-cw-x"]) == (
        1,
        6,
        4,
        7,
        3,
        8,
        2,
        5,
    )
