"""``fdi-sitl generate --ray``: the same batches on a local Ray of 2 workers, the same logs."""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import pytest

if importlib.util.find_spec("ray") is None:
    pytest.skip("Ray runs need the fleet extra: pip install '.[fleet]'", allow_module_level=True)

from sitl.generate import main as generate  # noqa: E402

ARGS = [
    "--flights",
    "2",
    "--batch",
    "1",
    "--duration",
    "6",
    "--mission",
    "hover",
    "--seed",
    "3",
    "--no-progress",
]


def test_generate_on_ray_writes_the_same_logs(
    ray_local: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # a relative --out, Ray started elsewhere: still written here
    assert generate(["--out", "ray", "--ray", "--jobs", "2", *ARGS]) == 0
    assert generate(["--out", "serial", "--jobs", "1", *ARGS]) == 0
    for name in ("flight_00000", "flight_00001"):
        for ext in (".bin", ".json"):
            a, b = tmp_path / "ray" / f"{name}{ext}", tmp_path / "serial" / f"{name}{ext}"
            assert a.read_bytes() == b.read_bytes(), f"{name}{ext}"
    ray_m = json.loads((tmp_path / "ray" / "manifest.json").read_text())
    serial_m = json.loads((tmp_path / "serial" / "manifest.json").read_text())
    assert ray_m == serial_m  # --ray is no part of the data's definition
    assert not any(p.name.endswith(".bin") for p in Path(os.getcwd()).iterdir())
