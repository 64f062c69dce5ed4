"""``python -m training.severallevel --model FILE --data DIR --out FILE.json [--apply]``: the gate
level of a model for several damaged rotors (``monitor.model.several``), chosen on its validation
flights.

The daemon publishes such a model's estimates, averaged as the vehicle's model's are (1 s unless
its card or config says otherwise), where two or more of them are at the level or above. The
level should therefore be one that a state with fewer than two damaged rotors does not reach:

1. every validation flight that the card names is judged as the daemon judges it
   (``training.evaluate``'s judge, the model alone), its estimates averaged over ``smooth_s``;
   as the daemon runs a model for several rotors (``monitor.daemon.engine``), on the windows as
   they are, never calibrated by an in-flight baseline (which a motor-output model alone would
   learn: its series would then not be the one the daemon gates on);
2. in every state where fewer than two rotors are damaged at all at that time (healthy flights,
   single faults, the time before a second onset), the second-largest estimate: a rotor with a
   little damage (the training flights' severities start at 1 %) is a damaged rotor, which the
   model for several rotors is there to size, and a level set above its estimate would close
   the gate on the states it serves;
3. the level is the smallest of a 0.5 % grid above every one of those, plus ``margin`` (1 point,
   as ``training.alertlevels``: the validation set is small).

A split's validation flights hold a few tenths of an hour of healthy flight. ``--healthy DIR``
adds healthy flights to step 2, generated for this choice with seeds of their own so that no
test set holds them; as in ``training.alertlevels``, a damaged flight there, or one the model has
seen (by name or by its log's hash), is an error.

``FILE.json`` holds the level, the largest such estimate, and how many states with two or more
damaged rotors open the gate at the level. ``--apply`` writes ``several_rotors`` into the model's
card (embedded and sidecar); the weights are not touched.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from monitor.decision import DecisionConfig
from monitor.model.baseline import BaselineConfig
from training.alertlevels import judged_flights, published, validation_judge

log = logging.getLogger(__name__)

GRID = 0.005
MARGIN = 0.01


def second_largest(sev: np.ndarray, truth: np.ndarray) -> tuple[list[float], list[float]]:
    """The second-largest estimate of each state (``sev``, states x rotors) with every estimate
    finite, split by the true severities (``truth``, the same shape) into the states with fewer
    than two damaged rotors and those with two or more; a rotor with any tip loss is damaged
    (step 2 of the module doc)."""
    damaged = (truth > 0.0).sum(axis=1)
    ok = np.isfinite(sev).all(axis=1)
    second = np.sort(sev, axis=1)[:, -2]
    return second[ok & (damaged < 2)].tolist(), second[ok & (damaged >= 2)].tolist()


def several_level(
    model_path: str | Path,
    data_dir: str | Path,
    smooth_s: float = DecisionConfig().smooth_s,
    margin: float = MARGIN,
    threads: int = 2,
    healthy: Sequence[str | Path] = (),
) -> dict[str, Any]:
    """The level and its evidence (module doc), as ``FILE.json`` holds them; ``healthy``: the
    folders of more healthy flights (``--healthy``)."""
    d = Path(data_dir)
    decision = DecisionConfig(smooth_s=smooth_s, from_model=False)
    raw = BaselineConfig(motor_outputs=False)
    j, read = validation_judge(model_path, d, decision, threads, None, healthy, raw)
    few: list[float] = []  # second-largest estimate, fewer than two damaged rotors
    many: list[float] = []  # the same, two or more
    for f, sev in zip(read, published(j, read), strict=True):
        f_few, f_many = second_largest(sev, f.lab.severity_at(f.t_end[: len(sev)]))
        few += f_few
        many += f_many
    if not few:
        raise ValueError("no validation state with fewer than two damaged rotors")
    top = max(few)
    quiet = math.floor(top / GRID + 1e-9) * GRID + GRID  # the grid level above every one
    level = round(quiet + margin, 4)
    opens = float(np.mean(np.array(many) >= level)) if many else None
    return {
        "model": str(model_path),
        "data": str(d),
        "several_rotors": {
            "level": level,
            "smooth_s": smooth_s,
            "chosen_on": (
                f"{judged_flights(j, read, d, healthy)}: the second-largest estimate of "
                f"{len(few)} states with fewer than two damaged rotors at most {top:.4f}, "
                f"below {quiet:.3f}; plus a margin of {margin:g} "
                "(training.severallevel)"
            ),
            "validation_states_with_several_opening": (
                None if opens is None else f"{opens:.1%} of {len(many)}"
            ),
        },
        "second_largest_few_max": round(top, 5),
        "second_largest_few_p99": round(float(np.percentile(few, 99)), 5),
        "second_largest_many_median": round(float(np.median(many)), 5) if many else None,
    }


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    parser = argparse.ArgumentParser(prog="python -m training.severallevel", description=__doc__)
    parser.add_argument("--model", required=True, help="the model for several damaged rotors")
    parser.add_argument("--data", required=True, help="the model's data (its validation flights)")
    parser.add_argument("--out", required=True, help="the level and its evidence (JSON)")
    parser.add_argument("--smooth-s", type=float, default=DecisionConfig().smooth_s)
    parser.add_argument("--margin", type=float, default=MARGIN)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--healthy",
        action="append",
        default=[],
        metavar="DIR",
        help="more healthy flights for the choice, none the model trained, validated or is tested on",
    )
    parser.add_argument("--apply", action="store_true", help="write the level into the card")
    args = parser.parse_args(argv)
    res = several_level(
        args.model, args.data, args.smooth_s, args.margin, args.threads, args.healthy
    )
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1) + "\n")
    print(json.dumps(res["several_rotors"], indent=1))
    if args.apply:
        from training.onnx_meta import write_card  # the train extra (onnx)

        write_card(args.model, several_rotors=res["several_rotors"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
