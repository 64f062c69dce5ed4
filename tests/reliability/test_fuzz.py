"""Fuzzing, the short seeded set of ``make test``: mutated real and simulated logs through the
DataFlash reader and mutated MAVLink streams through the live decoder (``fuzzing.py``; the
100,000-input run is ``python tests/reliability/fuzzing.py``, figures in docs/reliability.md)."""

from __future__ import annotations

import logging
import warnings
from collections.abc import Iterator

import pytest
from fuzzing import (
    OPS,
    Op,
    apply,
    check,
    dataflash_seeds,
    mavlink_seeds,
    run_dataflash,
    run_mavlink,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DF_SEEDS = dataflash_seeds()
MAV_SEEDS = mavlink_seeds()
PROGRAMS = st.lists(
    st.builds(
        Op,
        st.sampled_from(OPS),
        # no subnormals: a library loaded earlier in the process may set flush-to-zero
        st.floats(0.0, 1.0, allow_subnormal=False),
        st.integers(0, (1 << 16) - 1),
    ),
    min_size=1,
    max_size=6,
)
SHORT = settings(
    max_examples=300,
    derandomize=True,  # the same inputs every run: a failure is reproducible
    deadline=None,  # fuzzing.check bounds each input's time itself
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)


@pytest.fixture(autouse=True)
def quiet() -> Iterator[None]:
    logging.disable(logging.WARNING)  # every mutated log warns; outcomes are what is checked
    yield
    logging.disable(logging.NOTSET)


@SHORT
@given(seed=st.integers(0, len(DF_SEEDS) - 1), program=PROGRAMS)
def test_dataflash_reader_survives_mutations(seed: int, program: list[Op]) -> None:
    data = apply(DF_SEEDS[seed], program)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy warning is a failure too
        outcome = check(run_dataflash, data, measure_memory=seed % 7 == 0)
    assert outcome in ("ok", "LogFormatError", "FrameError", "MissingDataError", "PipelineError")


@settings(SHORT, max_examples=120)
@given(seed=st.integers(0, len(MAV_SEEDS) - 1), program=PROGRAMS)
def test_mavlink_decoder_survives_mutations(seed: int, program: list[Op]) -> None:
    data = apply(MAV_SEEDS[seed], program)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check(run_mavlink, data, measure_memory=seed % 3 == 0) == "ok"


def test_seeds_come_from_real_and_simulated_logs() -> None:
    assert len(DF_SEEDS) >= 4  # two committed fixtures, two pieces each
    assert all(s[:2] == b"\xa3\x95" for s in DF_SEEDS[:2])
    assert run_dataflash(DF_SEEDS[0]) == "ok" or run_dataflash(DF_SEEDS[0]).endswith("Error")
