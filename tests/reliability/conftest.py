"""tests/reliability: the monitor under bad inputs, faulty links, floods, long runs and attacks.

The live-link helpers (``FakeVehicle``, ``start_monitor``) are tests/monitor's ``daemon_helpers``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "monitor"))
