"""A quad-X is served: a simulated quad-X log is judged by the shipped ``models/quad-x-rpm.onnx``
from its ESC rpm, or by ``models/quad-x-pwm.onnx`` from its motor outputs (picked by frame and
rotor channel), not left UNKNOWN; its damaged rotor is named. A frame with no model stays UNKNOWN
with that reason."""

from __future__ import annotations

import asyncio
import io
import json
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import ROOT
from prometheus_client import CollectorRegistry

from monitor.daemon.config import MonitorConfig, cli_overrides, load_config
from monitor.daemon.live import Daemon
from monitor.daemon.sdnotify import Notifier
from sitl.generate import GenerateOptions, generate

MODELS = ROOT / "models"
QUAD_MODEL = MODELS / "quad-x-pwm.onnx"
QUAD_RPM_MODEL = MODELS / "quad-x-rpm.onnx"


@pytest.fixture(scope="module")
def quad_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two realistic quad-X flights of 40 s: healthy, and rotor 3 losing 20 % of its tip at 12 s.
    The simulator writes ESC rpm: the daemon reads it with the rpm model, and the motor outputs
    where the motor-output model is given (``model.path``)."""
    out = tmp_path_factory.mktemp("quad")
    for name, faults in (("healthy", ()), ("r3", ((3, 0.20, 12.0),))):
        opts = GenerateOptions(
            out=out / name,
            flights=1,
            seed=7,
            frame="quad-x",
            duration_s=40.0,
            mission="hover",
            faults="none" if not faults else "single",
            fixed_faults=faults,
            wind="calm",
            jobs=1,
            progress=False,
        )
        generate(opts)
    return out


def _replay(log: Path, tmp_path: Path, **cli: str) -> tuple[Daemon, list[dict[str, object]], str]:
    out = tmp_path / f"{log.parent.name}.jsonl"
    pairs = {"link.url": str(log), "model.models_dir": str(MODELS), "output.jsonl": str(out)}
    pairs.update(cli)
    cfg: MonitorConfig = load_config(None, environ={}, cli=cli_overrides(pairs))
    stdout = io.StringIO()
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=stdout)
    assert asyncio.run(d.run()) == 0
    return d, [json.loads(s) for s in out.read_text().splitlines()], stdout.getvalue()


@pytest.mark.parametrize("channel", ["rpm", "pwm"])
@pytest.mark.parametrize(("name", "rotors"), [("healthy", set()), ("r3", {3})])
def test_a_quad_x_log_is_served_by_the_quad_model(
    quad_logs: Path, name: str, rotors: set[int], channel: str, tmp_path: Path
) -> None:
    model = QUAD_RPM_MODEL if channel == "rpm" else QUAD_MODEL
    if not model.exists():
        pytest.skip(f"models/{model.name} is not shipped")
    log = quad_logs / name / "flight_00000.bin"
    given = {} if channel == "rpm" else {"model.path": str(QUAD_MODEL)}
    d, lines, text = _replay(log, tmp_path, **given)
    assert model.name in d.summary.model, text
    assert not d.engine.domain_error, text
    valid = [x for x in lines if x["severity"] is not None]
    assert len(valid) > 0.5 * len(lines), text  # judged, not UNKNOWN
    assert all(len(x["severity"]) == 4 for x in valid)  # type: ignore[arg-type]
    assert {a.rotor for a in d.summary.alerts if a.is_alert} <= rotors | {0}, text
    if rotors:
        # the model card's levels (chosen on its validation flights) ask for more than this
        # flight's estimate; the estimate names the rotor, and the daemon's default levels alert
        (damaged,) = rotors
        last = np.array([x["severity"] for x in valid[-50:]])
        assert np.all(last.argmax(axis=1) == damaged - 1), text
        assert d.engine.decision_cfg.warning_severity > 0.05
        d, _, text = _replay(log, tmp_path, **given, **{"decision.from_model": "false"})
        assert rotors == {a.rotor for a in d.summary.alerts if a.is_alert}, text
