"""The public API of ``sitl`` (STYLE.md rule 6): listed in ``__all__``, and ``import sitl`` light."""

from __future__ import annotations

import subprocess
import sys
import types

import sitl


def test_all_is_sorted_unique_and_every_name_exists() -> None:
    assert sitl.__all__ == sorted(set(sitl.__all__), key=lambda n: (not n.isupper(), n))
    assert [name for name in sitl.__all__ if not hasattr(sitl, name)] == []


def test_every_public_name_is_in_all() -> None:
    public = {
        name
        for name, value in vars(sitl).items()
        if not name.startswith("_") and not isinstance(value, types.ModuleType)
    }
    assert public == set(sitl.__all__)


def test_the_api_the_other_packages_use_is_exported() -> None:
    wanted = {
        "FlightSpec",
        "FaultSpec",
        "simulate",
        "Simulator",
        "GenerateOptions",
        "generate",
        "PRESETS",
        "read_label",
        "write_log",
    }
    assert wanted <= set(sitl.__all__)
    assert set(sitl.PRESETS) == {"paper-sim", "paper-experiment"}


def test_import_sitl_does_not_load_pymavlink() -> None:
    code = "import sys, sitl; print(sorted(m for m in ('pymavlink', 'torch') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
