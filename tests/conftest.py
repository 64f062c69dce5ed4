"""Shared fixtures: the real logs in ../shared (read in place, never copied) and a clean environment."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
REAL_LOGS = SHARED / "data" / "real_logs"


def real_log_paths() -> list[Path]:
    return sorted(REAL_LOGS.glob("*.bin")) if REAL_LOGS.is_dir() else []


@pytest.fixture
def real_logs_dir() -> Path:
    if not REAL_LOGS.is_dir():
        pytest.skip(f"real logs folder {REAL_LOGS} is absent (it lives in ../shared/data/real_logs)")
    return REAL_LOGS


@pytest.fixture(autouse=True)
def clean_environ(monkeypatch: pytest.MonkeyPatch) -> None:
    """No FDI_* variable from the developer's shell leaks into a test."""
    for key in list(os.environ):
        if key.startswith("FDI_"):
            monkeypatch.delenv(key, raising=False)


# tests/monitor/ has no __init__.py and pytest puts tests/ on sys.path, so a bare `import monitor`
# found that folder as a namespace package: monitor/__init__.py never ran and the package's
# re-exports (monitor.load_log, ...) were missing; submodules still loaded through the editable
# install. A regular package anywhere on sys.path wins over a namespace folder: append the root.
import sys  # noqa: E402

if str(ROOT) not in sys.path:
    sys.path.append(str(ROOT))
