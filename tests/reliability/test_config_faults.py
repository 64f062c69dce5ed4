"""Config and model faults: the daemon refuses to start with a one-line message naming the
problem (exit 2), for a missing or corrupt model (the models for noisy vehicles included),
metadata that does not fit the graph, an empty models folder, unknown YAML keys, wrong types and
unsafe YAML; a bad reload keeps the old config (tests/monitor/test_systemd.py waits for each
reload's READY=1)."""

from __future__ import annotations

from pathlib import Path

import pytest
from daemon_helpers import free_udp_port, start_monitor

from monitor.daemon.config import load_config
from monitor.errors import ConfigError
from training.fixtures import make_test_model, save_onnx, tiny_meta, tiny_onnx


def run(
    args: list[str], tmp: Path, models: Path | None = None, noisy: Path | None = None
) -> tuple[int, str]:
    env = {"FDI_MODEL_MODELS_DIR": str(models)} if models is not None else {}
    if noisy is not None:
        env["FDI_MODEL_NOISY_MODELS_DIR"] = str(noisy)
    p = start_monitor(["--connect", f"udpin:127.0.0.1:{free_udp_port()}", *args], env=env)
    try:
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    return p.returncode, err


def assert_refused(rc: int, err: str, words: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("fdi-monitor: error:"), last
    assert words in last, last


def test_missing_model(tmp_path: Path) -> None:
    rc, err = run(["--model", str(tmp_path / "none.onnx")], tmp_path)
    assert_refused(rc, err, "model.path: model file")


def test_corrupt_model(tmp_path: Path) -> None:
    good = make_test_model(tmp_path / "good.onnx")
    bad = tmp_path / "bad.onnx"
    data = good.read_bytes()
    bad.write_bytes(data[: len(data) // 2])  # truncated in the middle of the graph
    (tmp_path / "bad.json").write_text((tmp_path / "good.json").read_text())
    rc, err = run(["--model", str(bad)], tmp_path)
    assert_refused(rc, err, "not a readable ONNX model")


def test_metadata_that_does_not_fit_the_graph(tmp_path: Path) -> None:
    """A quad's metadata (16 features) on a graph that takes 18."""
    meta = tiny_meta("quad-x", 4, "rpm", 10.0, 100)
    proto = tiny_onnx(18, list(range(12, 18)))
    path = save_onnx(proto, meta, tmp_path / "mismatch.onnx")
    rc, err = run(["--model", str(path)], tmp_path)
    assert_refused(rc, err, "does not fit the graph")


def test_corrupt_metadata(tmp_path: Path) -> None:
    meta = tiny_meta()
    path = save_onnx(tiny_onnx(18, meta.rotor_index), meta, tmp_path / "m.onnx")
    import onnx

    model = onnx.load(path)
    for prop in model.metadata_props:
        prop.value = prop.value[: len(prop.value) // 2]  # JSON cut in half
    onnx.save(model, path)
    rc, err = run(["--model", str(path)], tmp_path)
    assert_refused(rc, err, "not valid JSON")


def test_corrupt_shipped_model_in_the_models_folder(tmp_path: Path) -> None:
    make_test_model(tmp_path / "hexa-x-rpm.onnx")
    (tmp_path / "hexa-x-pwm.onnx").write_bytes(b"\x08\x07garbage" * 50)
    rc, err = run([], tmp_path, models=tmp_path)
    assert_refused(rc, err, "model.models_dir:")
    assert "hexa-x-pwm.onnx" in err


def test_corrupt_model_for_noisy_vehicles(tmp_path: Path) -> None:
    """The models for noisy vehicles are checked at start-up too, not when a flight needs them."""
    noisy = tmp_path / "noisy"
    noisy.mkdir()
    (noisy / "hexa-x-rpm.onnx").write_bytes(b"\x08\x07garbage" * 50)
    rc, err = run([], tmp_path, noisy=noisy)
    assert_refused(rc, err, "model.noisy_models_dir:")
    assert "hexa-x-rpm.onnx" in err
    (noisy / "hexa-x-rpm.onnx").unlink()
    rc, err = run([], tmp_path, noisy=noisy)
    assert_refused(rc, err, "model.noisy_models_dir: no .onnx model")


def test_empty_models_folder(tmp_path: Path) -> None:
    rc, err = run([], tmp_path, models=tmp_path)
    assert_refused(rc, err, "model.models_dir: no .onnx model")


@pytest.mark.parametrize(
    ("yaml_text", "words"),
    [
        ("decision:\n  warning_severty: 0.05\n", "decision.warning_severty: unknown key"),
        ("bogus_section:\n  a: 1\n", "bogus_section: unknown key"),
        ("decision:\n  warning_severity: lots\n", "decision.warning_severity: expected float"),
        ("link:\n  queue_size: 1.5\n", "link.queue_size: expected int"),
        ("plausibility:\n  frozen_rotor_s: -1\n", "plausibility.frozen_rotor_s"),
        ("plausibility:\n  enabled: 3\n", "plausibility.enabled"),
        ("decision: [1, 2]\n", "decision: expected a mapping"),
        ("decision:\n  warning_severity: 0.05\n  x: [\n", "not valid YAML"),
    ],
)
def test_bad_yaml_refused(tmp_path: Path, yaml_text: str, words: str) -> None:
    """In process: the loader the daemon runs at start and on SIGHUP (the CLI's exit code 2 for
    a ConfigError is the test below and tests/monitor/test_config.py)."""
    cfg = tmp_path / "fdi.yaml"
    cfg.write_text(yaml_text)
    with pytest.raises(ConfigError) as exc:
        load_config(cfg, environ={}, cli={})
    assert words in str(exc.value)


def test_bad_yaml_exits_2(tmp_path: Path) -> None:
    cfg = tmp_path / "fdi.yaml"
    cfg.write_text("decision:\n  warning_severty: 0.05\n")
    rc, err = run(["--config", str(cfg)], tmp_path)
    assert_refused(rc, err, "decision.warning_severty: unknown key")


def test_yaml_is_loaded_safely(tmp_path: Path) -> None:
    """A YAML tag that would run a command under an unsafe loader is refused, and runs nothing."""
    marker = tmp_path / "pwned"
    cfg = tmp_path / "fdi.yaml"
    cfg.write_text(f'link: !!python/object/apply:os.system ["touch {marker}"]\n')
    rc, err = run(["--config", str(cfg)], tmp_path)
    assert_refused(rc, err, "not valid YAML")
    assert not marker.exists()
