"""``training.alertlevels``: the choice of a model's alert levels from its validation sweep."""

from __future__ import annotations

import pytest

from monitor.errors import FdiError
from training.alertlevels import Row, choose, quiet_level


def _rows(smooth: float, alarms: dict[float, int], detected: dict[float, int]) -> list[Row]:
    return [
        Row(smooth, w, alarms.get(w, 0), 0, detected.get(w, 0), 20, 10.0 if detected.get(w) else None)
        for w in (0.05, 0.06, 0.07, 0.08, 0.09, 0.10)
    ]


def test_the_quiet_level_is_the_lowest_from_which_every_higher_one_is_quiet() -> None:
    # quiet at 0.06, an alarm again at 0.07: quiet only from 0.08
    rows = _rows(1.0, {0.05: 3, 0.07: 1}, {})
    assert quiet_level(rows) == 0.08
    assert quiet_level(_rows(1.0, {0.10: 1}, {})) is None


def test_the_choice_adds_the_margin_and_keeps_the_averaging_that_detects_most() -> None:
    rows = _rows(1.0, {0.05: 4, 0.06: 2}, {0.08: 5, 0.09: 4}) + _rows(
        5.0, {0.05: 2}, {0.07: 6, 0.08: 3}
    )
    row, quiet = choose(rows, margin=0.01)
    # 1 s: quiet from 0.07, level 0.08 detects 5; 5 s: quiet from 0.06, level 0.07 detects 6
    assert (row.smooth_s, row.warning, quiet) == (5.0, 0.07, 0.06)


def test_a_quiet_default_rule_is_kept() -> None:
    rows = _rows(1.0, {}, {0.05: 9}) + _rows(5.0, {}, {0.06: 12})
    row, quiet = choose(rows, margin=0.01)
    assert (row.smooth_s, row.warning) == (1.0, 0.05) and quiet == 0.05


def test_no_quiet_level_is_an_error() -> None:
    with pytest.raises(FdiError, match="no level"):
        choose(_rows(1.0, {0.10: 1}, {}), margin=0.01)
