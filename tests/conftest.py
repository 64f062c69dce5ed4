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
        pytest.skip(
            f"real logs folder {REAL_LOGS} is absent (expected at ../shared/data/real_logs)"
        )
    return REAL_LOGS


@pytest.fixture(autouse=True)
def clean_environ(monkeypatch: pytest.MonkeyPatch) -> None:
    """No FDI_* variable from the developer's shell leaks into a test."""
    for key in list(os.environ):
        if key.startswith("FDI_"):
            monkeypatch.delenv(key, raising=False)
