"""Write ``sitl/ardupilot_params.tsv``: the names and firmware defaults of the parameters an
ArduCopter 4.x log carries (its PARM records' ``Default`` column), read from a real 4.x log.
Only firmware defaults are kept, never the vehicle's own values.

    python scripts/ardupilot_params.py ../shared/data/real_logs/quad_andy8901_real_crash_m1_thrustloss.bin
"""

from __future__ import annotations

import sys
from pathlib import Path

from monitor.logs.dataflash import DataFlashLog

OUT = Path(__file__).resolve().parents[1] / "sitl" / "ardupilot_params.tsv"


def main(path: str) -> int:
    c = DataFlashLog(path).columns("PARM")
    if "Default" not in c:
        raise SystemExit(f"{path}: PARM has no Default column (an ArduCopter 4.1 log or older)")
    rows = dict(zip(c["Name"].tolist(), c["Default"].astype(float).tolist(), strict=True))
    lines = [f"{k}\t{v:.7g}" for k, v in sorted(rows.items()) if v == v]
    OUT.write_text("# name\tdefault (ArduCopter 4.x firmware defaults)\n" + "\n".join(lines) + "\n")
    print(f"{len(lines)} parameters -> {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
