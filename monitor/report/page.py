"""The post-flight page: one self-contained HTML file per log, drawn with Plotly.

Plotly (not Bokeh) because one call embeds its whole JavaScript library in the page
(``plotly.offline.get_plotlyjs``), so the file opens offline with no server and no CDN, and its
SVG plots need no WebGL (a headless or software-rendered browser draws them). The page holds the
verdict in words, the published severity per rotor with its 90 % band and the alert thresholds,
the monitor and rotor states as a timeline, the rotor channel, attitude and rates, a top view of
the frame in ArduPilot's motor numbering, the flight path, and the model, calibration and
baseline used; for a simulated log the simulator's truth stands beside the estimate.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from monitor.report import require
from monitor.report.record import KIND, FlightRecord, TruthFault, _thin

STATE_COLOURS = {
    "HEALTHY": "#2ca02c",
    "SUSPECT": "#ff9f1c",
    "FAULT": "#d62728",
    "UNKNOWN": "#9e9e9e",
}
ROTOR_COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
)
_COUNTER = re.compile(r" \d+/\d+$")  # "window filling 12/100" -> "window filling"


def _go() -> Any:
    return require("plotly.graph_objects", "the post-flight report")


def _subplots() -> Any:
    return require("plotly.subplots", "the post-flight report").make_subplots


# -- the verdict in words -------------------------------------------------------------------
def verdict_words(rec: FlightRecord) -> tuple[str, list[int]]:
    """The verdict sentence and the rotors it names (ArduPilot motor numbers)."""
    if not np.isfinite(rec.severity).any():
        why = rec.domain_error or (rec.unknown_reasons[0][0] if rec.unknown_reasons else "")
        return f"No verdict: the monitor could not judge this flight ({why}).", []
    bad = rec.damaged()
    first = rec.first_alert
    alert = (
        f" First alert at t = {first.t_s:.1f} s (rotor {first.rotor} {first.new.name})."
        if first is not None
        else " No alert was raised."
    )
    if not bad:
        return f"All {rec.rotor_count} rotors HEALTHY at the end of the flight.{alert}", []
    parts = [
        f"Rotor {v.rotor} {v.state}: {KIND}, {100 * v.severity:.1f} % of blade span "
        f"(90 % interval {100 * v.lo:.1f}-{100 * v.hi:.1f} %)"
        for v in bad
    ]
    return "; ".join(parts) + "." + alert, [v.rotor for v in bad]


def truth_words(truth: Sequence[TruthFault]) -> str:
    if not truth:
        return "Truth (simulator label): a healthy flight, no fault."
    parts = [
        f"rotor {f.rotor} {f.kind.replace('_', ' ')} {100 * f.severity:.1f} % from t = "
        f"{f.onset_s:.1f} s"
        for f in truth
    ]
    return "Truth (simulator label): " + "; ".join(parts) + "."


# -- figures --------------------------------------------------------------------------------
def severity_figure(rec: FlightRecord) -> Any:
    """One row per rotor: the published severity, its 90 % band, the alert thresholds and, for a
    simulated log, the truth."""
    r = rec.rotor_count
    fig = _subplots()(
        rows=r,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.02,
        subplot_titles=[f"rotor {k + 1}" for k in range(r)],
    )
    keep = _thin(len(rec.t_s))
    t = rec.t_s[keep]
    for k in range(r):
        for trace in _rotor_severity_traces(rec, k, keep, t):
            fig.add_trace(trace, row=k + 1, col=1)
        fig.update_yaxes(title_text="%", row=k + 1, col=1)
    fig.update_xaxes(title_text="log time (s)", row=r, col=1)
    fig.update_layout(
        height=170 * r + 120,
        title="Published severity (% of blade span)",
        margin={"t": 70, "b": 40},
    )
    return fig


def _rotor_severity_traces(rec: FlightRecord, k: int, keep: Any, t: Any) -> list[Any]:
    """Rotor ``k``'s traces: band edges, severity, thresholds, truth (legend on the first rotor)."""
    go, show = _go(), k == 0
    warn, crit = 100 * rec.decision.warning_severity, 100 * rec.decision.critical_severity
    colour = ROTOR_COLOURS[k % len(ROTOR_COLOURS)]
    traces = [
        go.Scatter(
            x=t,
            y=100 * rec.hi[keep, k],
            mode="lines",
            line={"width": 0},
            showlegend=False,
            hoverinfo="skip",
        ),
        go.Scatter(
            x=t,
            y=100 * rec.lo[keep, k],
            mode="lines",
            line={"width": 0},
            fill="tonexty",
            fillcolor="rgba(31,119,180,0.2)",
            name="90 % interval",
            legendgroup="band",
            showlegend=show,
        ),
        go.Scatter(
            x=t,
            y=100 * rec.severity[keep, k],
            mode="lines",
            line={"color": colour},
            name=f"rotor {k + 1} severity",
        ),
    ]
    for level, y, dash in (("SUSPECT", warn, "dot"), ("FAULT", crit, "dash")):
        traces.append(
            go.Scatter(
                x=[t[0], t[-1]] if len(t) else [],
                y=[y, y],
                mode="lines",
                line={"color": STATE_COLOURS[level], "dash": dash, "width": 1},
                name=f"{level} threshold {y:g} %",
                legendgroup=level,
                showlegend=show,
                hoverinfo="skip",
            )
        )
    if rec.truth is not None:
        traces.append(
            go.Scatter(
                x=t,
                y=100 * _truth_series(rec.truth, k + 1, t),
                mode="lines",
                line={"color": "black", "dash": "longdash", "width": 1.5},
                name="truth",
                legendgroup="truth",
                showlegend=show,
            )
        )
    return traces


def _truth_series(truth: Sequence[TruthFault], rotor: int, t: Any) -> Any:
    y = np.zeros(len(t))
    for f in truth:
        if f.rotor == rotor and f.kind == "tip_loss":
            y[np.asarray(t) >= f.onset_s] = f.severity
    return y


def runs(
    t_s: Sequence[float] | Any, values: Sequence[str], reasons: Sequence[str]
) -> list[tuple[float, float, str, str]]:
    """Run-length (start, end, state, reason) of a state series; a run ends where the next
    begins, the last one a median step after its last state."""
    n = len(values)
    if n == 0:
        return []
    t = np.asarray(t_s, dtype=np.float64)
    step = float(np.median(np.diff(t))) if n > 1 else 0.1
    out: list[tuple[float, float, str, str]] = []
    start = 0
    for i in range(1, n + 1):
        if i == n or values[i] != values[start] or reasons[i] != reasons[start]:
            end = float(t[i]) if i < n else float(t[-1]) + step
            out.append((float(t[start]), end, values[start], reasons[start]))
            start = i
    return out


def states_figure(rec: FlightRecord) -> Any:
    go = _go()
    why = [_COUNTER.sub("", r) for r in rec.reasons]
    rows: list[tuple[str, list[str]]] = [("monitor", rec.monitor_state)]
    rows += [(f"rotor {k + 1}", [s[k] for s in rec.rotor_states]) for k in range(rec.rotor_count)]
    bars: dict[str, dict[str, list[Any]]] = {
        s: {"y": [], "x": [], "base": [], "text": []} for s in STATE_COLOURS
    }
    for name, values in rows:
        reasons = [w if v == "UNKNOWN" else "" for v, w in zip(values, why, strict=True)]
        for t0, t1, state, reason in runs(rec.t_s, values, reasons):
            b = bars.setdefault(state, {"y": [], "x": [], "base": [], "text": []})
            b["y"].append(name)
            b["x"].append(t1 - t0)
            b["base"].append(t0)
            b["text"].append(
                f"{name}: {state} {t0:.1f}-{t1:.1f} s" + (f" ({reason})" if reason else "")
            )
    fig = go.Figure()
    for state, b in bars.items():
        fig.add_trace(
            go.Bar(
                y=b["y"],
                x=b["x"],
                base=b["base"],
                orientation="h",
                name=state,
                marker={"color": STATE_COLOURS.get(state, "#444")},
                hovertext=b["text"],
                hoverinfo="text",
            )
        )
    order = [name for name, _ in rows]
    fig.update_layout(
        barmode="overlay",
        height=60 + 34 * len(rows),
        margin={"t": 50, "b": 40},
        title="Monitor and rotor states (hover: why UNKNOWN)",
        yaxis={"categoryorder": "array", "categoryarray": order[::-1]},
        xaxis={"title": "log time (s)"},
    )
    return fig


def rotors_figure(rec: FlightRecord, damaged: Sequence[int]) -> Any:
    go = _go()
    fig = go.Figure()
    unit = "rpm" if rec.channel == "rpm" else "µs"
    for k in range(rec.rotor_count):
        st = rec.streams.get(f"rotor{k + 1}")
        if st is None:
            continue
        hit = (k + 1) in damaged
        fig.add_trace(
            go.Scatter(
                x=st["t_s"],
                y=st["value"],
                mode="lines",
                name=f"motor {k + 1}" + (" (damaged)" if hit else ""),
                line={"width": 2.5 if hit else 1, "color": ROTOR_COLOURS[k % len(ROTOR_COLOURS)]},
            )
        )
    what = "ESC rpm" if rec.channel == "rpm" else "motor outputs (RCOU)"
    fig.update_layout(
        title=f"Rotor channel: {what}",
        height=360,
        margin={"t": 50, "b": 40},
        xaxis={"title": "log time (s)"},
        yaxis={"title": unit},
    )
    return fig


def attitude_figure(rec: FlightRecord) -> Any:
    go = _go()
    fig = _subplots()(
        rows=2,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.08,
        subplot_titles=["attitude (deg)", "body rates (deg/s)"],
    )
    for row, name, fields in (
        (1, "attitude", ("roll", "pitch", "yaw")),
        (2, "rates", ("p", "q", "r")),
    ):
        st = rec.streams.get(name)
        if st is None:
            continue
        for f in fields:
            if f in st:
                fig.add_trace(
                    go.Scatter(
                        x=st["t_s"], y=np.degrees(st[f]), mode="lines", name=f, line={"width": 1}
                    ),
                    row=row,
                    col=1,
                )
    fig.update_xaxes(title_text="log time (s)", row=2, col=1)
    fig.update_layout(height=480, title="Attitude and rates", margin={"t": 70, "b": 40})
    return fig


def frame_figure(rec: FlightRecord, damaged: Sequence[int]) -> Any:
    """Top view, nose up: x = right = -roll factor, y = forward = pitch factor (AP_MotorsMatrix)."""
    go = _go()
    fig = go.Figure()
    final = {v.rotor: v for v in rec.final()}
    true_rotors = {f.rotor for f in rec.truth or []}
    if rec.frame is None:
        fig.update_layout(title="Frame: unknown", height=420)
        return fig
    for m in rec.frame.motors:
        x, y = -m.roll, m.pitch
        fig.add_trace(
            go.Scatter(
                x=[0, x],
                y=[0, y],
                mode="lines",
                showlegend=False,
                line={"color": "#555", "width": 4},
                hoverinfo="skip",
            )
        )
    xs = [-m.roll for m in rec.frame.motors]
    ys = [m.pitch for m in rec.frame.motors]
    states = [final[m.number].state if m.number in final else "UNKNOWN" for m in rec.frame.motors]
    colours = [STATE_COLOURS.get(s, "#444") for s in states]
    ring = [4 if m.number in true_rotors else 1 for m in rec.frame.motors]
    text = [f"{m.number}" for m in rec.frame.motors]
    hover = [
        f"motor {m.number} ({'CW' if m.rotation < 0 else 'CCW'}): {s}"
        + (" (damaged)" if m.number in damaged else "")
        + (" (truth: damaged)" if m.number in true_rotors else "")
        for m, s in zip(rec.frame.motors, states, strict=True)
    ]
    fig.add_trace(
        go.Scatter(
            x=xs,
            y=ys,
            mode="markers+text",
            text=text,
            textfont={"size": 18, "color": "white"},
            hovertext=hover,
            hoverinfo="text",
            showlegend=False,
            marker={"size": 46, "color": colours, "line": {"width": ring, "color": "black"}},
        )
    )
    fig.add_annotation(
        x=0,
        y=0.85,
        ax=0,
        ay=0.6,
        xref="x",
        yref="y",
        axref="x",
        ayref="y",
        text="front",
        showarrow=True,
        arrowhead=2,
    )
    note = "<br><sup>thick ring: the simulator's damaged rotor</sup>" if true_rotors else ""
    fig.update_layout(
        title=f"Frame {rec.frame.name}, ArduPilot motor numbers{note}",
        height=460,
        xaxis={"range": [-0.9, 0.9], "visible": False},
        yaxis={"range": [-0.9, 0.9], "visible": False, "scaleanchor": "x"},
        margin={"t": 50, "b": 20},
    )
    return fig


def path_figure(rec: FlightRecord) -> Any:
    go = _go()
    fig = _subplots()(
        rows=1,
        cols=2,
        column_widths=[0.5, 0.5],
        subplot_titles=["top view (m, north up)", "height above start (m)"],
    )
    ekf = rec.streams.get("ekf")
    if ekf is None or "pn" not in ekf:
        fig.update_layout(title="Flight path: no EKF position in this log", height=380)
        return fig
    t, pn, pe, pd = ekf["t_s"], ekf["pn"], ekf["pe"], ekf.get("pd", np.zeros(len(ekf["t_s"])))
    fig.add_trace(
        go.Scatter(x=pe, y=pn, mode="lines", name="path", line={"color": "#1f77b4"}), row=1, col=1
    )
    fig.add_trace(
        go.Scatter(
            x=pe[:1], y=pn[:1], mode="markers", name="start", marker={"size": 10, "color": "green"}
        ),
        row=1,
        col=1,
    )
    fig.add_trace(
        go.Scatter(x=t, y=-(pd - pd[0]), mode="lines", name="height", line={"color": "#555"}),
        row=1,
        col=2,
    )
    first = rec.first_alert
    if first is not None and len(t):
        xe, yn = float(np.interp(first.t_s, t, pe)), float(np.interp(first.t_s, t, pn))
        fig.add_trace(
            go.Scatter(
                x=[xe],
                y=[yn],
                mode="markers",
                name="first alert",
                marker={"size": 12, "color": "red", "symbol": "x"},
            ),
            row=1,
            col=1,
        )
    fig.update_xaxes(title_text="east (m)", row=1, col=1)
    fig.update_yaxes(title_text="north (m)", scaleanchor="x", row=1, col=1)
    fig.update_xaxes(title_text="log time (s)", row=1, col=2)
    fig.update_layout(title="Flight path (EKF)", height=420, margin={"t": 70, "b": 40})
    return fig


# -- the page -------------------------------------------------------------------------------
def _table(title: str, rows: dict[str, str]) -> str:
    body = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows.items()
    )
    return f"<section class='info'><h3>{html.escape(title)}</h3><table>{body}</table></section>"


CSS = """
body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}
#verdict{font-size:1.3em;padding:.8em;border-radius:6px;border-left:8px solid #444;
 background:#f4f4f4}
#verdict.FAULT{border-color:#d62728}#verdict.SUSPECT{border-color:#ff9f1c}
#verdict.HEALTHY{border-color:#2ca02c}#verdict.UNKNOWN{border-color:#9e9e9e}
#truth{margin-top:.5em;padding:.5em .8em;background:#eef;border-radius:6px}
.info{display:inline-block;vertical-align:top;margin-right:2em}
table{border-collapse:collapse}th{text-align:left;padding-right:1em;font-weight:600}
td,th{border-bottom:1px solid #ddd;padding:2px 6px}
.row{display:grid;grid-template-columns:2fr 3fr;gap:1em}.row>div{min-width:0}pre{background:#f8f8f8;padding:.6em;overflow-x:auto}
"""


def _verdict_class(rec: FlightRecord, named: Sequence[int]) -> str:
    if not np.isfinite(rec.severity).any():
        return "UNKNOWN"
    states = {v.state for v in rec.final()}
    return "FAULT" if "FAULT" in states else ("SUSPECT" if named else "HEALTHY")


def render_html(rec: FlightRecord) -> str:
    """The whole page as one string, plotly.js inline."""
    plotly_offline = require("plotly.offline", "the post-flight report")
    words, named = verdict_words(rec)
    cls = _verdict_class(rec, named)
    figs = [
        ("severity", severity_figure(rec)),
        ("states", states_figure(rec)),
        ("rotors", rotors_figure(rec, named)),
        ("attitude", attitude_figure(rec)),
        ("frame", frame_figure(rec, named)),
        ("path", path_figure(rec)),
    ]
    div = {
        name: f.to_html(
            full_html=False,
            include_plotlyjs=False,
            div_id=f"plot-{name}",
            config={"displaylogo": False, "responsive": True},
        )
        for name, f in figs
    }
    truth = (
        f"<div id='truth'>{html.escape(truth_words(rec.truth))}</div>"
        if rec.truth is not None
        else ""
    )
    title = html.escape(Path(rec.log).name)
    share = f"{100 * rec.unknown_share:.0f} %"
    info = {
        "log": rec.log,
        "vehicle": rec.vehicle or "?",
        "frame": rec.frame.name if rec.frame is not None else "?",
        "rotor channel": rec.channel or "?",
        "UNKNOWN share": share,
        "replay wall time": f"{rec.wall_s:.2f} s",
    }
    tables = "".join(
        _table(t, d)
        for t, d in (
            ("Flight", info),
            ("Model", rec.model),
            ("Calibration", rec.calibration),
            ("In-flight baseline", rec.baseline),
        )
    )
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>fdi-monitor report: {title}</title><style>{CSS}</style>"
        f"<script>{plotly_offline.get_plotlyjs()}</script></head><body>"
        f"<h1>Post-flight report: {title}</h1>"
        f"<div id='verdict' class='{cls}' data-rotors='{','.join(map(str, named))}'>"
        f"{html.escape(words)}</div>{truth}"
        f"{div['severity']}{div['states']}{div['rotors']}{div['attitude']}"
        f"<div class='row'><div>{div['frame']}</div><div>{div['path']}</div></div>"
        f"{tables}<h3>Replay summary (as fdi-monitor --connect prints it)</h3>"
        f"<pre>{html.escape(rec.summary_text)}</pre></body></html>"
    )


def page_names(logs: Sequence[Path]) -> list[str]:
    """One file stem per log, unique: the log's stem, with its parent folders where stems clash."""
    stems = [p.stem for p in logs]
    out = []
    for p, stem in zip(logs, stems, strict=True):
        if stems.count(stem) > 1:
            parts = [s for s in p.resolve().with_suffix("").parts[-3:] if s not in ("/", "")]
            stem = "__".join(parts)
        out.append(re.sub(r"[^A-Za-z0-9_.-]", "_", stem))
    return out


def write_page(rec: FlightRecord, out_dir: Path, stem: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{stem}.html"
    path.write_text(render_html(rec), encoding="utf-8")
    return path
