"""``report.md`` of ``fdi-train evaluate``: the headline figures beside the ridge baseline's and
the all-zero predictor's, the alert figures, the held-out proof and the details behind them."""

from __future__ import annotations

import math
from typing import Any


def fmt_value(v: Any, sep: str = ", ") -> str:
    """A metric as report.md and the protocol tables print it (lists joined by ``sep``)."""
    if v is None:
        return "n/a"
    if isinstance(v, list):
        return sep.join(fmt_value(x, sep) for x in v)
    if isinstance(v, float):
        return f"{v:.2f}" if abs(v) < 100 else f"{v:.1f}"
    return str(v)


def report_md(
    name: str, m: dict[str, Any], extra: dict[str, Any], base: dict[str, Any] | None
) -> str:
    lines = [f"# Evaluation of `{name}`", "", *header_md(m, extra), "", *table_md(m, base), ""]
    lines += alerts_md(m, extra)
    lines += [
        f"Interval coverage on damaged rotors only: {fmt_value(extra['coverage_faulty_rotors'])}.",
        *bootstrap_md(extra.get("flight_bootstrap")),
        *confound_md(extra.get("cg_confound")),
        "",
        "## Error by severity",
        "",
        "| true severity | n | MAE (pt) | within 1 pt (%) |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {r['bin']} | {r['n']} | {r['mae_pt']} | {r['acc_1pt']} |" for r in extra["by_severity"]
    ]
    lines += [
        "",
        "Plots: `damage_error.png`, `confusion.png`, `pred_vs_true.png`, "
        "`error_by_severity.png`, `detection_delay.png`.",
        "",
    ]
    return "\n".join(lines)


def header_md(m: dict[str, Any], extra: dict[str, Any]) -> list[str]:
    """Which data, which flights (and the proof they are held out), which smoothing."""
    slope = extra.get("response_slope")
    overlap = extra.get("response_fit_overlap")
    return [
        f"Data `{extra['data']}`; {m['n_flights']} flights, {m['n_windows']} steady windows; "
        f"split `{m['split']}`"
        + ("" if extra["held_out"] else " (alert figures not held out)")
        + ".",
        *proof_md(extra.get("held_out_proof")),
        f"Estimates averaged over {extra['smooth_s']:g} s (0: each window alone). "
        f"Calibration: {extra['calibration'] or 'none'}"
        + (f"; damage-response correction, slope {slope:+.2f}" if slope else "")
        + (f" (**fitted on scored airframes {', '.join(overlap)}**)" if overlap else "")
        + ".",
        *baseline_md(extra.get("in_flight_baseline")),
        *noise_md(extra.get("noise_domain")),
    ]


def noise_md(n: dict[str, Any] | None) -> list[str]:
    """The windows left out for their noise (not judged by this model in the daemon), if any."""
    if not n:
        return []
    limits = [] if math.isinf(n["limit"]) else [f"{n['limit']:g} {n['unit']} a state"]
    if n.get("rate_limit_deg_s") is not None:
        limits.append(f"body rates {n['rate_limit_deg_s']:g} deg/s a state, per flight")
    return [
        f"Noise domain: {n['windows_refused']} of {n['windows']} windows "
        f"({n['windows_refused_pct']:g} %, on {n['flights_with_a_refused_window']} flights) "
        f"are noisier than {n['margin']:g} x the model's training flights "
        f"({'; '.join(limits)}): the daemon's UNKNOWN, left out of every figure "
        "(`--noise-margin 0` scores them)."
        + (
            f" A flight out of the domain for good is judged from then on by {n['noisy_model']}, "
            "the model for noisy vehicles, as the daemon hands it over (scored here)."
            if n.get("noisy_model")
            else " No model for noisy vehicles serves this model's frame and rotor channel "
            "(`--noisy-models`)."
        )
    ]


def proof_md(p: dict[str, Any] | None) -> list[str]:
    if not p:
        return []
    if "train_flights" not in p:
        return [f"Held out: checked by {p['check']}."]
    left = p.get("left_out", 0)
    after = p.get("after_model")
    also = (
        f" Nor among the {after['train_flights']} training or {after['val_flights']} validation "
        "flights of the model for after the in-flight baseline."
        if isinstance(after, dict)
        else ""
    )
    return [
        f"Held out: none of the {p['scored_flights']} scored flights is among the model's "
        f"{p['train_flights']} training or {p['val_flights']} validation flights (checked by "
        f"{p['check']})"
        + (f"; the folder's {left} training or validation flights were left out." if left else ".")
        + also
    ]


def table_md(m: dict[str, Any], base: dict[str, Any] | None) -> list[str]:
    """The accuracy figures: the model's, the ridge baseline's, an all-zero predictor's."""
    zero = m.get("zero_floor") or {}
    lines = ["| metric | model | ridge baseline | all-zero predictor |", "|---|---|---|---|"]
    for key in ("per_rotor_acc_1pt", "all_rotors_acc_1pt", "per_rotor_mae_pt", "isolation_acc"):
        b = fmt_value(base[key]) if base else "n/a"
        z = fmt_value(zero[key]) if key in zero else ""
        lines.append(f"| {key} | {fmt_value(m[key])} | {b} | {z} |")
    d = m["detection_delay_s"]
    return lines + [
        f"| healthy_false_alarm_per_hour | {fmt_value(m['healthy_false_alarm_per_hour'])} | | |",
        f"| detection_delay_s median / p90 | {fmt_value(d['median'])} / {fmt_value(d['p90'])} | | |",
        f"| missed_faults / n_faults | {m['missed_faults']} / {m['n_faults']} | | |",
        f"| interval_coverage_90 | {fmt_value(m['interval_coverage_90'])} | | |",
    ]


def alerts_md(m: dict[str, Any], extra: dict[str, Any]) -> list[str]:
    alerting = extra["healthy_flights_alerting"] or "none"
    return [
        f"Healthy flights: {extra['healthy_flights']} ({m['healthy_flight_hours']:.3f} h), "
        f"{extra['false_alarms']} alert(s); flights alerting: {alerting}.",
        f"Detections: {extra['detections']} of {m['n_faults']} faults; missed: "
        f"{extra['missed'] or 'none'}; alerts naming another rotor: "
        f"{extra['wrong_rotor_alerts'] or 'none'}; alerts before onset: "
        f"{extra['pre_onset_alerts'] or 'none'}.",
        *takeoff_md(extra),
        *detection_md(extra.get("detection_by_severity")),
    ]


def detection_md(d: dict[str, Any] | None) -> list[str]:
    """The faults scored for detection by severity: how many the alert rule names. Empty
    without faults (and for reports without the key)."""
    if not d or not any(b["n"] for b in d["bins"]):
        return []
    cells = [
        f"{b['bin']}: {b['named']} of {b['n']}"
        + (f" (median {b['median_delay_s']:g} s)" if b["median_delay_s"] is not None else "")
        for b in d["bins"]
        if b["n"]
    ]
    return [
        "Faults named by severity: " + "; ".join(cells) + f". Smallest named: "
        f"{fmt_value(d['smallest_named_pct'])} %; every fault named from "
        f"{fmt_value(d['all_named_from_pct'])} %."
    ]


def takeoff_md(extra: dict[str, Any]) -> list[str]:
    """Faults there before the first window (from take-off): named at any time or not; none in
    the delays above. Empty without such faults (and for reports without the keys)."""
    named = extra.get("takeoff_faults_named") or []
    missed = extra.get("takeoff_faults_missed") or []
    if not named and not missed:
        return []
    return [
        f"Faults there before the first window (from take-off; 5 % and more): {len(named)} of "
        f"{len(named) + len(missed)} named on the damaged rotor; missed: {missed or 'none'}."
    ]


def baseline_md(b: dict[str, Any] | None) -> list[str]:
    if not b:
        return []
    when = b["learnt_after_first_window_s"] or {}
    loose = b.get("unreferenced_max_severity")
    unreferenced = f", {100 * loose:g} % on a flight without one" if loose is not None else ""
    return [
        f"In-flight baseline ({b['steady_states']} steady states while every rotor reads below "
        f"{100 * b['max_severity']:g} % against the flight's calibration"
        f"{unreferenced}; after it, model "
        f"{'`' + b['after_model'] + '`' if b.get('after_model') else 'the same'}; the ridge "
        "baseline calibrated alike): learnt on "
        f"{b['flights_learnt']} flights (median {fmt_value(when.get('median'))} s, at most "
        f"{fmt_value(when.get('max'))} s after the first window); abandoned on "
        f"{len(b['abandoned'])}, too few steady states on {len(b['too_few_steady_states'])}."
    ]


def confound_md(c: dict[str, Any] | None) -> list[str]:
    if not c:
        return []
    return [
        "",
        f"Flight-variation confound (an oracle, `details.json` `cg_confound`): all rotors "
        f"{fmt_value(c['all_rotors_acc_1pt'])} %; with each faulty-rotor group's error fitted "
        f"as linear in the flight's CG shift removed {fmt_value(c['all_rotors_acc_1pt_cg_removed'])} % "
        f"({fmt_value(c['all_rotors_acc_1pt_cg_removed_shuffled'])} % with the flights' CG shifts "
        f"shuffled: chance), in all its drawn variation {fmt_value(c['all_rotors_acc_1pt_variation_removed'])} % "
        f"({fmt_value(c['all_rotors_acc_1pt_variation_removed_shuffled'])} % shuffled), only its mean "
        f"error {fmt_value(c['all_rotors_acc_1pt_bias_removed'])} %.",
    ]


def bootstrap_md(b: dict[str, Any] | None) -> list[str]:
    if not b:
        return []
    per = ", ".join(f"{lo:.2f}-{hi:.2f}" for lo, hi in b["per_rotor_acc_1pt"])
    lo, hi = b["all_rotors_acc_1pt"]
    iso = b["isolation_acc"]
    return [
        f"Flight bootstrap ({b['resamples']} draws of the {b['flights']} flights, "
        f"{100 * b['level']:g} % intervals): per-rotor {per}; all rotors {lo:.2f}-{hi:.2f}"
        + ("" if iso is None else f"; isolation {iso[0]:.2f}-{iso[1]:.2f}")
        + "."
    ]
