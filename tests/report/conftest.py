"""One local Ray of 2 workers for every Ray test of tests/report (started once: ~10 s)."""

from __future__ import annotations

import importlib.util
from collections.abc import Iterator

import pytest


@pytest.fixture(scope="session")
def ray_local() -> Iterator[None]:
    if importlib.util.find_spec("ray") is None:  # not imported: onray sets Ray up first
        pytest.skip("Ray runs need the fleet extra: pip install '.[fleet]'")
    from monitor.report import onray

    onray.start_ray(None, num_cpus=2)
    yield
    onray.shutdown()
