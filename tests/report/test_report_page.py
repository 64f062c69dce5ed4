"""The page's pieces that need no browser: state runs, unique page names, the verdict words."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("plotly", reason="the report needs the fleet extra: pip install '.[fleet]'")

from monitor.report.page import page_names, runs, truth_words  # noqa: E402
from monitor.report.record import TruthFault  # noqa: E402


def test_runs_split_on_state_and_reason() -> None:
    t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    states = ["UNKNOWN", "UNKNOWN", "UNKNOWN", "HEALTHY", "HEALTHY", "FAULT"]
    why = ["window filling", "window filling", "stale: rates", "", "", ""]
    out = runs(t, states, why)
    assert [(s, r) for _, _, s, r in out] == [
        ("UNKNOWN", "window filling"),
        ("UNKNOWN", "stale: rates"),
        ("HEALTHY", ""),
        ("FAULT", ""),
    ]
    assert out[0][:2] == (0.0, 0.2) and out[2][:2] == (0.3, 0.5)
    assert out[-1][1] == pytest.approx(0.6)  # the last run: one step past its last state
    assert runs([], [], []) == []


def test_page_names_are_unique_where_stems_clash(tmp_path: Path) -> None:
    logs = [
        tmp_path / "a" / "flight_00000.bin",
        tmp_path / "b" / "flight_00000.bin",
        tmp_path / "c d" / "other.bin",
    ]
    names = page_names(logs)
    assert len(set(names)) == 3
    assert names[2] == "other"
    assert all(" " not in n and "/" not in n for n in names)


def test_truth_words() -> None:
    assert truth_words([]) == "Truth (simulator label): a healthy flight, no fault."
    words = truth_words([TruthFault(3, "tip_loss", 0.12, 20.0)])
    assert words == "Truth (simulator label): rotor 3 tip loss 12.0 % from t = 20.0 s."
