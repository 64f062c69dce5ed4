"""The public API of ``monitor`` (STYLE.md rule 6, httpx ``tests/test_exported_members.py``)."""

from __future__ import annotations

import importlib
import subprocess
import sys
import types

import pytest

import monitor

# Imported for their side effect of loading a heavy dependency: ``import monitor`` must not.
HEAVY = ("onnxruntime", "prometheus_client", "pymavlink", "torch", "yaml")


def test_all_is_sorted_unique_and_every_name_exists() -> None:
    assert monitor.__all__ == sorted(set(monitor.__all__), key=lambda n: (not n.isupper(), n))
    missing = [name for name in monitor.__all__ if not hasattr(monitor, name)]
    assert missing == []


def test_every_public_name_is_in_all() -> None:
    """Every non-underscore name of the package namespace (submodules aside) is listed."""
    public = {
        name
        for name, value in vars(monitor).items()
        if not name.startswith("_") and not isinstance(value, types.ModuleType)
    }
    assert public == set(monitor.__all__)


def test_the_readers_and_pipeline_api_is_exported() -> None:
    wanted = set(
        "DataFlashLog DataFlashWriter load_log iter_log_samples decode_log decode_mavlink MavClock"
        " PipelineConfig FEATURES_BASE build_timeline Timeline Windows windows log_windows"
        " StreamingPipeline".split()
    )
    assert wanted <= set(monitor.__all__)


@pytest.mark.parametrize(
    ("module", "names"),
    [
        # names other packages import from these modules (sitl/dflog.py, monitor.daemon.replay, ...)
        ("monitor.logs.dataflash", ("DataFlashLog", "DataFlashWriter", "FORMAT_CHARS")),
        ("monitor.logs.readers", ("read_bin", "load_log", "iter_log_samples")),
        ("monitor.pipeline.config", ("PipelineConfig",)),
        (
            "monitor.pipeline.resample",
            ("FEATURES_BASE", "wrap_pi", "assemble_states", "StatePlan", "RotorChannel"),
        ),
        (
            "monitor.pipeline.timeline",
            ("build_timeline", "Timeline", "Segment", "rotor_sources", "NO_RPM_WARNING"),
        ),
        (
            "monitor.pipeline.window",
            ("StreamingPipeline", "Windows", "relative_windows", "log_windows"),
        ),
    ],
)
def test_modules_keep_their_public_names(module: str, names: tuple[str, ...]) -> None:
    mod = importlib.import_module(module)
    assert [n for n in names if not hasattr(mod, n)] == []
    listed = getattr(mod, "__all__", None)
    if listed is not None:
        assert [n for n in listed if not hasattr(mod, n)] == []
        assert [n for n in names if n not in listed] == []


def test_package_names_are_the_modules_objects() -> None:
    from monitor.logs import dataflash, readers
    from monitor.pipeline import config, window

    assert monitor.DataFlashWriter is dataflash.DataFlashWriter
    assert monitor.read_bin is readers.read_bin
    assert monitor.PipelineConfig is config.PipelineConfig
    assert monitor.StreamingPipeline is window.StreamingPipeline


def test_import_monitor_is_light() -> None:
    code = f"import sys, monitor; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert out.stdout.strip() == ""
