"""monitor.model.infer: loading, metadata checks, prediction, calibration hook (a tiny real ONNX model)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest

from monitor.errors import ModelError
from monitor.model.calibrate import Calibration
from monitor.model.infer import (
    METADATA_KEY,
    Z90,
    Model,
    ModelMeta,
    find_model,
    read_metadata,
    sidecar_path,
)
from training.fixtures import make_test_model


def _windows(n: int = 4, rpm: float = 5000.0) -> np.ndarray:
    x = np.zeros((n, 100, 18), dtype=np.float32)
    x[..., 12:] = rpm
    return x


def test_load_and_predict(tmp_path: Path) -> None:
    model = Model.load(make_test_model(tmp_path / "m.onnx"))
    assert model.meta.frame == "hexa-x" and model.meta.rotor_count == 6
    x = _windows()
    x[1, :, 12 + 2] = 5100.0  # rotor 3 spins 2 % faster
    pred = model.predict(x)
    assert pred.severity.shape == pred.lo.shape == pred.hi.shape == (4, 6)
    assert pred.severity.dtype == np.float32
    assert np.argmax(pred.severity[1]) == 2
    assert pred.severity[1, 2] == pytest.approx(0.1 * 5 / 6, rel=1e-4)
    assert np.all(pred.severity[0] == 0.0)
    assert np.all(pred.lo <= pred.severity) and np.all(pred.severity <= pred.hi)
    assert np.all(pred.hi[1] > pred.lo[1])


def test_predict_batches_match_single(tmp_path: Path) -> None:
    model = Model.load(make_test_model(tmp_path / "m.onnx"), threads=2)
    rng = np.random.default_rng(0)
    x = _windows(7) + rng.normal(0, 30, (7, 100, 18)).astype(np.float32)
    whole = model.predict(x).severity
    parts = model.predict(x, batch=3).severity
    np.testing.assert_allclose(whole, parts, atol=1e-6)


def test_check_compatible_refuses_mismatch(tmp_path: Path) -> None:
    model = Model.load(make_test_model(tmp_path / "m.onnx"))
    model.check_compatible("hexa-x", "rpm", 10.0, model.meta.feature_names)
    with pytest.raises(ModelError, match="frame is 'quad-x'"):
        model.check_compatible("quad-x", "rpm", 10.0)
    with pytest.raises(ModelError, match="rotor channel is 'pwm', the model needs 'rpm'"):
        model.check_compatible("hexa-x", "pwm", 10.0)
    with pytest.raises(ModelError, match="rate is 20 Hz"):
        model.check_compatible("hexa-x", "rpm", 20.0)
    with pytest.raises(ModelError, match="features are"):
        model.check_compatible("hexa-x", "rpm", 10.0, ["pn"] * 18)


def test_wrong_window_shape_is_model_error(tmp_path: Path) -> None:
    model = Model.load(make_test_model(tmp_path / "m.onnx"))
    with pytest.raises(ModelError, match=r"needs \(B, 100, 18\)"):
        model.predict(np.zeros((2, 50, 18), np.float32))


def test_metadata_embedded_and_sidecar_agree(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "m.onnx", rotor_channel="pwm")
    embedded = {p.key: p.value for p in onnx.load(str(path)).metadata_props}[METADATA_KEY]
    assert json.loads(embedded) == json.loads(sidecar_path(path).read_text())
    assert read_metadata(path).rotor_channel == "pwm"


def test_sidecar_used_when_not_embedded(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "m.onnx")
    proto = onnx.load(str(path))
    del proto.metadata_props[:]
    onnx.save(proto, str(path))
    assert Model.load(path).meta.name == "tiny-test"
    sidecar_path(path).unlink()
    with pytest.raises(ModelError, match="has no metadata"):
        Model.load(path)


@pytest.mark.parametrize("content", [b"", b"not an onnx file at all"])
def test_bad_files_are_model_errors(tmp_path: Path, content: bytes) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(content)
    with pytest.raises(ModelError, match="not a readable ONNX model"):
        Model.load(bad)
    with pytest.raises(ModelError, match="not found"):
        Model.load(tmp_path / "missing.onnx")


def test_bad_metadata_names_key(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "m.onnx")
    proto = onnx.load(str(path))
    data = json.loads(proto.metadata_props[0].value)
    del data["norm_scale"]
    proto.metadata_props[0].value = json.dumps(data)
    onnx.save(proto, str(path))
    with pytest.raises(ModelError, match="missing key.*norm_scale"):
        Model.load(path)


def test_calibration_applied_before_normalisation(tmp_path: Path) -> None:
    model = Model.load(make_test_model(tmp_path / "m.onnx"))
    x = _windows(1)
    x[0, :, 12 + 4] = 5100.0  # rotor 5 reads 2 % high on this airframe when healthy
    share = [1.0] * 6
    share[4] = 1.02
    g = np.exp(-np.mean(np.log(share)))
    cal = Calibration("hexa-x", "rpm", tuple(s * g for s in share))
    assert model.predict(x).severity[0, 4] > 0.05
    assert np.all(model.predict(x, calibration=cal).severity[0] < 1e-3)
    assert model.predict(x).severity[0, 4] > 0.05  # the model keeps no calibration of its own
    with pytest.raises(ModelError, match="calibration is for rotor channel 'pwm'"):
        model.predict(x, calibration=Calibration("hexa-x", "pwm", (1.0,) * 6))


def test_response_correction_divides_a_calibrated_severity(tmp_path: Path) -> None:
    plain = Model.load(make_test_model(tmp_path / "plain.onnx"))
    model = Model.load(make_test_model(tmp_path / "m.onnx", response_slope=-2.0))
    x = _windows(1)
    share = (1.04, 0.98, 1.0, 0.99, 1.0, 0.99)
    x[0, :, 12:] *= np.asarray(share, np.float32)  # the vehicle's healthy baseline
    x[0, :, 12] *= 1.02  # then rotor 1 spins 2 % faster than its baseline
    g = np.exp(-np.mean(np.log(share)))
    cal = Calibration("hexa-x", "rpm", tuple(s * g for s in share))
    base, got = plain.predict(x, calibration=cal), model.predict(x, calibration=cal)
    factor = 1.0 - 2.0 * np.log(cal.share[0])  # rotor 1 runs above its share: it reads too little
    assert factor < 1.0 and base.severity[0, 0] > 0.05
    assert got.severity[0, 0] == pytest.approx(base.severity[0, 0] / factor, rel=1e-5)
    assert got.hi[0, 0] - got.lo[0, 0] == pytest.approx(
        (base.hi[0, 0] - base.lo[0, 0]) / factor, rel=1e-4
    )
    # without a calibration there is nothing to correct for
    np.testing.assert_array_equal(model.predict(x).severity, plain.predict(x).severity)


def test_response_slope_must_be_sane(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "m.onnx")
    proto = onnx.load(str(path))
    data = json.loads(proto.metadata_props[0].value)
    data["response_slope"] = 50.0
    proto.metadata_props[0].value = json.dumps(data)
    onnx.save(proto, str(path))
    with pytest.raises(ModelError, match="response_slope"):
        Model.load(path)


def test_find_model_by_sidecar(tmp_path: Path) -> None:
    rpm = make_test_model(tmp_path / "hexa-x-rpm.onnx")
    pwm = make_test_model(tmp_path / "hexa-x-pwm.onnx", rotor_channel="pwm")
    make_test_model(tmp_path / "quad-x-rpm.onnx", frame="quad-x", rotor_count=4)
    assert find_model(tmp_path, "hexa-x", "rpm") == rpm
    assert find_model(tmp_path, "hexa-x", "pwm", 10.0) == pwm
    with pytest.raises(ModelError, match="no model"):
        find_model(tmp_path, "hexa-plus", "rpm")


MODELS = Path(__file__).resolve().parents[2] / "models"
SHIPPED = sorted(
    [*MODELS.glob("*.json"), *MODELS.glob("realistic/*.json"), *MODELS.glob("experimental/*.json")]
)


@pytest.mark.parametrize("sidecar", SHIPPED, ids=[str(p.relative_to(MODELS)) for p in SHIPPED])
def test_shipped_metadata_loads_and_writes_the_same_json(sidecar: Path) -> None:
    data = json.loads(sidecar.read_text())
    meta = ModelMeta.from_dict(data, str(sidecar))
    assert meta.to_dict() == data  # every key, in the file's order, with its value
    assert list(meta.to_dict()) == list(data)
    assert ModelMeta.from_dict(json.loads(meta.to_json())) == meta
    assert read_metadata(sidecar.with_suffix(".onnx")) == meta


def test_metadata_defaults_and_types_from_the_fields() -> None:
    data = {
        "name": "m",
        "frame": "hexa-x",
        "rotor_count": "6",
        "rotor_channel": "rpm",
        "rate_hz": 10,
        "window": 100.0,
        "feature_names": [f"rotor{i}" for i in range(1, 7)],
        "norm_offset": [0] * 6,
        "norm_scale": [1] * 6,
        "baseline_share": None,
    }
    meta = ModelMeta.from_dict(data)
    assert (meta.rotor_count, meta.window, meta.rate_hz) == (6, 100, 10.0)
    assert isinstance(meta.rate_hz, float) and meta.norm_scale == (1.0,) * 6
    assert meta.baseline_share == () and meta.interval_z == Z90 and meta.metrics == {}
    assert list(meta.to_dict())[:4] == ["format", "name", "version", "arch"]
    with pytest.raises(ModelError, match="norm_scale"):
        ModelMeta.from_dict({k: v for k, v in data.items() if k != "norm_scale"})
    with pytest.raises(ModelError, match="bad value"):
        ModelMeta.from_dict({**data, "window": "many"})


@pytest.mark.skipif(not (MODELS / "hexa-x-rpm.onnx").exists(), reason="no shipped models")
def test_the_frames_of_the_experimental_folder_only_with_it() -> None:
    """hexa-plus and the octa frames read UNKNOWN with the shipped models ("no model"); with
    ``model.models_dir: models/experimental`` their experimental models judge them, from motor
    outputs or ESC rpm (an octa-quad CW_X through the permutation by motor position)."""
    from monitor.model.infer import ShippedModels
    from monitor.pipeline.frames import FRAMES, same_geometry

    default = ShippedModels("", "")
    experimental = ShippedModels("", str(MODELS / "experimental"))
    for frame in ("hexa-plus", "octa-x", "octa-quad-x"):
        with pytest.raises(ModelError, match="no model"):
            default(FRAMES[frame], "pwm")
        model = experimental(FRAMES[frame], "pwm")
        assert model.meta.name == f"{frame}-pwm" and model.meta.alert_levels, frame
        assert len(model.meta.rotor_index) == FRAMES[frame].rotor_count
        rpm = experimental(FRAMES[frame], "rpm")
        assert rpm.meta.name == f"{frame}-rpm" and rpm.meta.alert_levels, frame
    assert "octa-quad-x" in [f.name for f, _ in same_geometry(FRAMES["octa-quad-cw-x"])]
