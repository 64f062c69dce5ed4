"""The PNG summary for chat and issue trackers (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from monitor.report import require
from monitor.report.page import ROTOR_COLOURS, STATE_COLOURS, runs, verdict_words
from monitor.report.record import FlightRecord


def _pyplot() -> Any:
    mpl = require("matplotlib", "the PNG summary")
    mpl.use("Agg")
    return require("matplotlib.pyplot", "the PNG summary")


def _severity_axes(ax: Any, rec: FlightRecord, named: list[int]) -> None:
    t = rec.t_s
    for k in range(rec.rotor_count):
        c = ROTOR_COLOURS[k % len(ROTOR_COLOURS)]
        hit = (k + 1) in named
        ax.plot(
            t, 100 * rec.severity[:, k], color=c, lw=2.0 if hit else 0.8, label=f"rotor {k + 1}"
        )
        if hit:
            ax.fill_between(
                t,
                100 * rec.lo[:, k],
                100 * rec.hi[:, k],
                color=c,
                alpha=0.2,
                label=f"rotor {k + 1} 90 % interval",
            )
    for f in rec.truth or []:
        ax.hlines(
            100 * f.severity,
            f.onset_s,
            t[-1] if len(t) else f.onset_s,
            colors="black",
            linestyles="--",
            label=f"truth rotor {f.rotor}",
        )
    ax.axhline(100 * rec.decision.warning_severity, color=STATE_COLOURS["SUSPECT"], ls=":", lw=1)
    ax.axhline(100 * rec.decision.critical_severity, color=STATE_COLOURS["FAULT"], ls="--", lw=1)
    if len(t) and not np.isfinite(rec.severity).any():
        ax.set_xlim(float(t[0]), float(t[-1]))
        ax.set_ylim(0, 20)
        ax.text(0.5, 0.5, "no valid state", transform=ax.transAxes, ha="center", color="grey")
    ax.set_ylabel("severity (% of blade span)")
    ax.legend(fontsize=7, ncol=4, loc="upper left")
    ax.grid(alpha=0.3)


def _state_strip(ax: Any, rec: FlightRecord) -> None:
    for row, values in enumerate(
        [rec.monitor_state] + [[s[k] for s in rec.rotor_states] for k in range(rec.rotor_count)]
    ):
        for t0, t1, state, _ in runs(rec.t_s, values, [""] * len(values)):
            ax.barh(row, t1 - t0, left=t0, color=STATE_COLOURS.get(state, "#444"), height=0.8)
    ax.set_yticks(
        range(rec.rotor_count + 1), ["monitor"] + [f"rotor {k + 1}" for k in range(rec.rotor_count)]
    )
    ax.invert_yaxis()
    ax.set_xlabel("log time (s)")


def _frame_axes(ax: Any, rec: FlightRecord) -> None:
    ax.set_aspect("equal")
    ax.axis("off")
    if rec.frame is None:
        return
    final = {v.rotor: v.state for v in rec.final()}
    truth = {f.rotor for f in rec.truth or []}
    for m in rec.frame.motors:
        x, y = -m.roll, m.pitch
        ax.plot([0, x], [0, y], color="#555", lw=3, zorder=1)
        ax.scatter(
            [x],
            [y],
            s=900,
            color=STATE_COLOURS.get(final.get(m.number, "UNKNOWN")),
            edgecolors="black",
            linewidths=3 if m.number in truth else 0.5,
            zorder=2,
        )
        ax.text(
            x,
            y,
            str(m.number),
            ha="center",
            va="center",
            color="white",
            fontsize=13,
            weight="bold",
            zorder=3,
        )
    ax.annotate(
        "front", xy=(0, 0.82), xytext=(0, 0.6), ha="center", arrowprops={"arrowstyle": "->"}
    )
    ax.set_xlim(-0.8, 0.8)
    ax.set_ylim(-0.8, 0.85)
    ax.set_title(f"{rec.frame.name} (ArduPilot numbering)", fontsize=9)


def write_png(rec: FlightRecord, path: Path) -> Path:
    plt = _pyplot()
    words, named = verdict_words(rec)
    fig = plt.figure(figsize=(11, 6.5), dpi=100)
    grid = fig.add_gridspec(2, 2, width_ratios=[3, 1], height_ratios=[2, 1])
    _severity_axes(fig.add_subplot(grid[0, 0]), rec, named)
    _state_strip(fig.add_subplot(grid[1, 0]), rec)
    _frame_axes(fig.add_subplot(grid[:, 1]), rec)
    fig.suptitle(f"{Path(rec.log).name}: {words}", fontsize=9, wrap=True)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = ["write_png"]
