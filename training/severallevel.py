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
3. the quiet level is the smallest of a 0.5 % grid above every one of those, plus ``margin``
   (1 point, as ``training.alertlevels``: the validation set is small). Without ``--beside``
   it is the level.

``--beside FILE``: the vehicle's model that the daemon runs this one beside (its in-flight
model and baseline as the daemon picks them). A gate that opens on a single fault costs less
than one that stays shut on two damaged rotors: the several-rotor model sizes one damaged rotor
a little worse than the vehicle's model, while the vehicle's model sizes two or three damaged
rotors far too low. With the vehicle's model's series on the same validation states, the level
is the one of the grid, up to the quiet level, that the pair sizes best with:

4. for each level, the pair's published series (``monitor.model.several``'s gate) state by
   state; the level kept is the one whose worst rotor is within 1 point of the truth on the
   most states with two or more damaged rotors (on a tie the higher level), among the levels
   at which
   - on the states with fewer than two damaged rotors, no rotor's share of states within 1
     point falls by more than ``tolerance`` (0.1 point of that share) against the quiet level,
     where the gate opens on none of them;
   - no more states publish a rotor below 2 % at the naming level (5 %, the daemon's warning
     level) or above, where the vehicle's model alone reads it below, than at the quiet level.

   The quiet level meets both, so the rule never picks a level the pair sizes worse with.

A split's validation flights hold a few tenths of an hour of healthy flight. ``--healthy DIR``
adds healthy flights to step 2, generated for this choice with seeds of their own so that no
test set holds them; as in ``training.alertlevels``, a damaged flight there, or one the model has
seen (by name or by its log's hash), is an error.

``FILE.json`` holds the level, the largest such estimate, how many states with two or more
damaged rotors open the gate at the level and, with ``--beside``, the figures of every level of
the grid. ``--apply`` writes ``several_rotors`` into the model's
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
from monitor.errors import FdiError
from monitor.model.baseline import BaselineConfig
from monitor.model.several import opens
from training.alertlevels import Flight, judged_flights, published, validation_judge
from training.evaluate import Selection, load_model, make_judge

log = logging.getLogger(__name__)

GRID = 0.005
MARGIN = 0.01
TOLERANCE_PT = 0.1  # points of the within-1-point share a state with one damaged rotor may lose
NAMED = DecisionConfig().warning_severity
HEALTHY = 0.02  # a rotor below this is not damaged for the naming check


def second_largest(sev: np.ndarray, truth: np.ndarray) -> tuple[list[float], list[float]]:
    """The second-largest estimate of each state (``sev``, states x rotors) with every estimate
    finite, split by the true severities (``truth``, the same shape) into the states with fewer
    than two damaged rotors and those with two or more; a rotor with any tip loss is damaged
    (step 2 of the module doc)."""
    damaged = (truth > 0.0).sum(axis=1)
    ok = np.isfinite(sev).all(axis=1)
    second = np.sort(sev, axis=1)[:, -2]
    return second[ok & (damaged < 2)].tolist(), second[ok & (damaged >= 2)].tolist()


def sizing_levels(
    own: Sequence[np.ndarray],
    several: Sequence[np.ndarray],
    truth: Sequence[np.ndarray],
    quiet: float,
    tolerance_pt: float = TOLERANCE_PT,
) -> tuple[float, list[dict[str, Any]]]:
    """Step 4 of the module doc: per flight the vehicle's model's published series ``own``, the
    several-rotor model's averaged series ``several`` and the true severities ``truth`` (each
    states x rotors). Returns the level kept and the figures of every level of the grid up to
    ``quiet``, which the gate uses above it."""
    o, s, y = (
        np.concatenate([np.asarray(a, np.float64) for a in arrs]) for arrs in (own, several, truth)
    )
    ok = np.isfinite(o).all(axis=1) & np.isfinite(s).all(axis=1)
    o, s, y = o[ok], s[ok], y[ok]
    many = (y > 0.0).sum(axis=1) >= 2
    n_grid = math.floor(quiet / GRID + 1e-9)
    levels = sorted({round(k * GRID, 4) for k in range(1, n_grid + 1)} | {round(quiet, 4)})
    rows: list[dict[str, Any]] = []
    few_at_quiet: np.ndarray | None = None
    for level in reversed(levels):  # the quiet level first: the others are measured against it
        gate = opens(s, level)
        pub = np.where(gate[:, None], s, o)
        within = np.abs(pub - y) <= 0.01
        few_share = 100.0 * within[~many].mean(axis=0) if (~many).any() else np.zeros(y.shape[1])
        if few_at_quiet is None:
            few_at_quiet = few_share
        new_names = (pub >= NAMED) & (o < NAMED) & (y < HEALTHY)
        rows.append(
            {
                "level": level,
                "many_worst_rotor_within_1pt_pct": (
                    round(float(100.0 * within[many].mean(axis=0).min()), 2) if many.any() else None
                ),
                "many_all_within_1pt_pct": (
                    round(float(100.0 * within[many].all(axis=1).mean()), 2) if many.any() else None
                ),
                "few_largest_loss_pt": round(float((few_at_quiet - few_share).max()), 3),
                "states_newly_naming_a_rotor_below_2pct": int(new_names.any(axis=1).sum()),
                "many_opening_pct": round(float(100.0 * gate[many].mean()), 1)
                if many.any()
                else None,
            }
        )
    rows.reverse()
    names_at_quiet = rows[-1]["states_newly_naming_a_rotor_below_2pct"]
    fit = [
        r
        for r in rows
        if r["few_largest_loss_pt"] <= tolerance_pt
        and r["states_newly_naming_a_rotor_below_2pct"] <= names_at_quiet
    ]
    if not many.any():
        return round(quiet, 4), rows
    best = max(fit, key=lambda r: (r["many_worst_rotor_within_1pt_pct"], r["level"]))
    return float(best["level"]), rows


def several_level(
    model_path: str | Path,
    data_dir: str | Path,
    smooth_s: float = DecisionConfig().smooth_s,
    margin: float = MARGIN,
    threads: int = 2,
    healthy: Sequence[str | Path] = (),
    beside: str | Path | None = None,
    tolerance_pt: float = TOLERANCE_PT,
) -> dict[str, Any]:
    """The level and its evidence (module doc), as ``FILE.json`` holds them; ``healthy``: the
    folders of more healthy flights (``--healthy``); ``beside``: the vehicle's model
    (``--beside``)."""
    d = Path(data_dir)
    decision = DecisionConfig(smooth_s=smooth_s, from_model=False)
    raw = BaselineConfig(motor_outputs=False)
    j, read = validation_judge(model_path, d, decision, threads, None, healthy, raw)
    few: list[float] = []  # second-largest estimate, fewer than two damaged rotors
    many: list[float] = []  # the same, two or more
    series = published(j, read)
    truths = [f.lab.severity_at(f.t_end[: len(sev)]) for f, sev in zip(read, series, strict=True)]
    for sev, truth in zip(series, truths, strict=True):
        f_few, f_many = second_largest(sev, truth)
        few += f_few
        many += f_many
    if not few:
        raise ValueError("no validation state with fewer than two damaged rotors")
    top = max(few)
    above = math.floor(top / GRID + 1e-9) * GRID + GRID  # the grid level above every one
    quiet = round(above + margin, 4)
    chosen_on = (
        f"{judged_flights(j, read, d, healthy)}: the second-largest estimate of "
        f"{len(few)} states with fewer than two damaged rotors at most {top:.4f}, "
        f"below {above:.3f}; plus a margin of {margin:g}"
    )
    level = quiet
    rows: list[dict[str, Any]] = []
    if beside is not None:
        own = _beside_series(beside, read, decision, threads, j.cfg)
        level, rows = sizing_levels(own, series, truths, quiet, tolerance_pt)
        kept = next(r for r in rows if r["level"] == level)
        name = Path(beside).name
        if level < quiet:
            chosen_on += (
                f"; beside {name} the pair sizes the states with two or more damaged rotors "
                f"best at {level:g}: worst rotor within 1 point on "
                f"{kept['many_worst_rotor_within_1pt_pct']} % of them "
                f"({rows[-1]['many_worst_rotor_within_1pt_pct']} % at {quiet:g}), the states "
                f"with fewer losing at most {kept['few_largest_loss_pt']:g} point"
            )
        else:
            chosen_on += (
                f"; beside {name} no lower level sizes the states with two or more damaged "
                "rotors better within the limits of step 4"
            )
    opens = float(np.mean(np.array(many) >= level)) if many else None
    return {
        "model": str(model_path),
        "data": str(d),
        "several_rotors": {
            "level": level,
            "smooth_s": smooth_s,
            "chosen_on": chosen_on + " (training.severallevel)",
            "validation_states_with_several_opening": (
                None if opens is None else f"{opens:.1%} of {len(many)}"
            ),
        },
        "quiet_level": quiet,
        "second_largest_few_max": round(top, 5),
        "second_largest_few_p99": round(float(np.percentile(few, 99)), 5),
        "second_largest_many_median": round(float(np.median(many)), 5) if many else None,
        **({"beside": str(beside), "tolerance_pt": tolerance_pt, "levels": rows} if rows else {}),
    }


def _beside_series(
    beside: str | Path,
    read: Sequence[Flight],
    decision: DecisionConfig,
    threads: int,
    cfg: Any,
) -> list[np.ndarray]:
    """What the vehicle's model publishes on the flights ``read`` (windows of ``cfg``), as the
    daemon runs it: its in-flight model and baseline where it has them, no several-rotor model."""
    model = load_model(beside, threads, True)
    sel = Selection([f.lab for f in read], "flight", False, {"check": "validation flights"})
    jb = make_judge(beside, model, sel, None, None, decision, threads, None, "auto", None)
    if jb.cfg != cfg:
        raise FdiError(f"{beside} reads other windows than the several-rotor model ({jb.cfg})")
    return published(jb, read)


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
    parser.add_argument(
        "--beside",
        metavar="FILE",
        help="the vehicle's model it runs beside: the level the pair sizes best with (step 4)",
    )
    parser.add_argument("--tolerance", type=float, default=TOLERANCE_PT, help="points (step 4)")
    parser.add_argument("--apply", action="store_true", help="write the level into the card")
    args = parser.parse_args(argv)
    res = several_level(
        args.model,
        args.data,
        args.smooth_s,
        args.margin,
        args.threads,
        args.healthy,
        args.beside,
        args.tolerance,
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
