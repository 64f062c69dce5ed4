"""monitor.model.stats: statistics kept over a stream."""

import numpy as np
import pytest

from monitor.model.stats import RunningMedian


def test_the_running_median_is_numpy_s_median_of_every_prefix() -> None:
    rng = np.random.default_rng(3)
    for values in (rng.normal(size=301), rng.integers(0, 4, size=200).astype(float)):  # ties too
        med = RunningMedian()
        assert np.isnan(med.median()) and len(med) == 0
        for k, v in enumerate(values):
            med.add(float(v))
            assert len(med) == k + 1
            assert med.median() == pytest.approx(float(np.median(values[: k + 1])), abs=1e-12)
