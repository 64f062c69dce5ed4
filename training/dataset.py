"""Datasets: a folder of logs with label files -> windows, through the monitor's batch path only.

Each ``NAME.bin`` (or ``.tlog``) with a label file ``NAME.json`` (``fdi-sitl generate``'s format:
``{"frame", "rotor_count", "faults": [{"rotor", "kind", "severity", "onset_s"}], "seed",
"mission", "wind", "airframe": {"id", ...}}``) becomes windows with ``monitor.logs.readers.load_log``,
``monitor.pipeline.timeline.build_timeline`` and ``monitor.pipeline.window.windows``: there is no second feature code.

Labels: a window's label is the per-rotor severity in effect at its last state. A window whose span
``(t_first, t_last]`` contains a fault onset is a *transition* window: kept for training, scored by
detection delay instead of accuracy. The cache is a folder of ``.npy`` files opened memory-mapped
(``x (W, T, F) float32``, ``y (W, R)``, ``flight (W,)``, ``t_end_s (W,)``, ``transition (W,)``) plus
``meta.json`` (features, frame, rotor channel, rate, flights, class balance, manifest hash).

Splits of a dataset: ``training.splits``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import os
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import FdiError

log = logging.getLogger(__name__)

CACHE_VERSION = 2
LOG_SUFFIXES = (".bin", ".tlog")
SEVERITY_BINS = (0.0, 0.005, 0.02, 0.05, 0.10, 0.15, 0.20, 0.30, 1.0)


@dataclass(frozen=True)
class FlightLabel:
    name: str
    log_path: Path
    frame: str
    rotor_count: int
    faults: tuple[dict[str, Any], ...]
    airframe: str
    wind: str
    mission: str
    raw: dict[str, Any] = field(default_factory=dict)

    def severity_at(self, t_s: npt.NDArray[np.float64]) -> npt.NDArray[np.float32]:
        """Per-rotor severity in effect at each time (n,) -> (n, R)."""
        y = np.zeros((t_s.shape[0], self.rotor_count), dtype=np.float32)
        for f in self.faults:
            if f.get("kind", "tip_loss") != "tip_loss":
                continue
            on = t_s >= float(f.get("onset_s") or 0.0)
            r = int(f["rotor"]) - 1
            y[on, r] = np.maximum(y[on, r], float(f["severity"]))
        return y

    def onsets(self) -> list[float]:
        return [float(f.get("onset_s") or 0.0) for f in self.faults if float(f["severity"]) > 0]

    @property
    def healthy(self) -> bool:
        return not any(float(f["severity"]) > 0 for f in self.faults)


def read_label(path: Path) -> FlightLabel:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FdiError(f"label file {path}: {exc}") from None
    if not isinstance(data, dict) or "faults" not in data:
        raise FdiError(f"label file {path}: no 'faults' list")
    logp = next((path.with_suffix(s) for s in LOG_SUFFIXES if path.with_suffix(s).is_file()), None)
    if logp is None:
        raise FdiError(f"label file {path}: no log {path.stem}.bin/.tlog beside it")
    faults = tuple(dict(f) for f in data.get("faults") or [])
    for f in faults:
        if "rotor" not in f or "severity" not in f:
            raise FdiError(f"label file {path}: a fault lacks 'rotor' or 'severity'")
    airframe = data.get("airframe") or {}
    wind = data.get("wind")
    wind_name = wind.get("level", json.dumps(wind)) if isinstance(wind, dict) else str(wind)
    mission = data.get("mission")
    mission_name = (
        mission.get("kind", json.dumps(mission)) if isinstance(mission, dict) else str(mission)
    )
    return FlightLabel(
        name=path.stem,
        log_path=logp,
        frame=str(data.get("frame", "")),
        rotor_count=int(data.get("rotor_count", 6)),
        faults=faults,
        airframe=str(airframe.get("id", "0")) if isinstance(airframe, dict) else str(airframe),
        wind=wind_name,
        mission=mission_name,
        raw=data,
    )


def list_flights(data_dir: str | Path) -> list[FlightLabel]:
    d = Path(data_dir)
    if not d.is_dir():
        raise FdiError(f"data folder {d} not found")
    labels = []
    for p in sorted(d.glob("*.json")):
        if p.name == "manifest.json":
            continue
        try:
            labels.append(read_label(p))
        except FdiError as exc:
            log.warning("skipped: %s", exc)
    if not labels:
        raise FdiError(f"no labelled logs (NAME.bin + NAME.json) in {d}")
    return labels


def manifest_hash(data_dir: str | Path) -> str:
    """sha256 of ``manifest.json`` if present, else of the label files (name and content)."""
    d = Path(data_dir)
    h = hashlib.sha256()
    man = d / "manifest.json"
    if man.is_file():
        h.update(man.read_bytes())
    else:
        for p in sorted(d.glob("*.json")):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


@dataclass
class FlightWindows:
    """One flight's windows and labels (in memory)."""

    x: npt.NDArray[np.float32]  # (W, T, F)
    y: npt.NDArray[np.float32]  # (W, R)
    t_end_s: npt.NDArray[np.float64]  # (W,)
    transition: npt.NDArray[np.bool_]  # (W,)
    frame: str
    rotor_channel: str
    feature_names: tuple[str, ...]


def frame_name(frame: Any) -> str:
    """``Timeline.frame`` is a ``monitor.pipeline.frames.Frame``; accept a plain name too."""
    return frame if isinstance(frame, str) else str(frame.name)


def flight_windows(label: FlightLabel, cfg: Any) -> FlightWindows:
    """One labelled log -> windows through the monitor batch path, with labels."""
    from monitor.pipeline.window import log_windows

    tl, w = log_windows(label.log_path, cfg)
    x = np.asarray(w.x, dtype=np.float32)
    t_end = np.asarray(w.t_end_s, dtype=np.float64)
    y, t_end, transition = window_labels(label, t_end, cfg)
    return FlightWindows(
        x,
        y,
        t_end,
        transition,
        frame_name(tl.frame),
        str(tl.rotor_channel),
        tuple(tl.feature_names),
    )


def window_labels(
    label: FlightLabel, t_end_s: npt.NDArray[np.float64], cfg: Any
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    span_s = (int(cfg.window) - 1) / float(cfg.rate_hz)
    y = label.severity_at(t_end_s)
    transition = np.zeros(t_end_s.shape[0], dtype=bool)
    for onset in label.onsets():
        transition |= (t_end_s - span_s < onset) & (onset <= t_end_s) & (onset > 0.0)
    return y, t_end_s, transition


@dataclass
class Dataset:
    """A cached dataset (arrays memory-mapped from ``path``)."""

    path: Path
    x: npt.NDArray[np.float32]  # (W, T, F)
    y: npt.NDArray[np.float32]  # (W, R)
    flight: npt.NDArray[np.int32]  # (W,) index into meta["flights"]
    t_end_s: npt.NDArray[np.float64]  # (W,)
    transition: npt.NDArray[np.bool_]  # (W,)
    meta: dict[str, Any]

    def __len__(self) -> int:
        return int(self.y.shape[0])

    @property
    def flights(self) -> list[dict[str, Any]]:
        return list(self.meta["flights"])

    @property
    def feature_names(self) -> tuple[str, ...]:
        return tuple(self.meta["feature_names"])


def pipeline_cfg(rate_hz: float, window: int, stride: int, rotor_channel: str = "auto") -> Any:
    from monitor.pipeline.config import PipelineConfig

    return PipelineConfig(
        rate_hz=rate_hz, window=window, stride=stride, rotor_channel=rotor_channel
    )  # type: ignore[arg-type]


def class_balance(y: npt.NDArray[np.float32], transition: npt.NDArray[np.bool_]) -> dict[str, Any]:
    """Counts of windows: healthy, faulty by rotor (most damaged), by severity bin, transitions."""
    worst = y.max(axis=1) if y.size else np.zeros(0)
    faulty = worst >= 0.005
    by_rotor = np.bincount(np.argmax(y[faulty], axis=1), minlength=y.shape[1]) if y.size else []
    hist, _ = np.histogram(worst, bins=SEVERITY_BINS)
    return {
        "windows": int(y.shape[0]),
        "healthy": int((~faulty).sum()),
        "faulty_by_rotor": [int(v) for v in by_rotor],
        "multi_rotor": int(((y >= 0.005).sum(axis=1) > 1).sum()) if y.size else 0,
        "severity_bins": [
            f"{a:g}-{b:g}" for a, b in zip(SEVERITY_BINS[:-1], SEVERITY_BINS[1:], strict=True)
        ],
        "severity_counts": [int(v) for v in hist],
        "transition": int(transition.sum()),
    }


def build_dataset(
    data_dir: str | Path,
    cache_dir: str | Path | None = None,
    rate_hz: float = 10.0,
    window: int = 100,
    stride: int = 10,
    rebuild: bool = False,
    rotor_channel: str = "auto",
) -> Dataset:
    """Windows of every labelled log in ``data_dir`` (stride ``stride`` states), cached."""
    d = Path(data_dir)
    labels = list_flights(d)
    key = {
        "version": CACHE_VERSION,
        "rate_hz": float(rate_hz),
        "window": int(window),
        "stride": int(stride),
        "rotor_channel": rotor_channel,
        "manifest": manifest_hash(d),
        "flights": [lab.name for lab in labels],
    }
    tag = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:10]
    cache = (
        Path(cache_dir)
        if cache_dir is not None
        else d / ".cache" / f"{rotor_channel}-w{window}s{stride}-{tag}"
    )
    if not rebuild and _cache_key(cache) == key:
        ds = open_dataset(cache)
        log.info("dataset cache %s (%d windows)", cache, len(ds))
        return ds
    cfg = pipeline_cfg(rate_hz, window, stride, rotor_channel)
    parts, flights, skipped = flights_windows(labels, cfg)
    if not parts:
        raise FdiError(f"no usable flight in {d} ({len(skipped)} skipped)")
    return write_dataset(cache, parts, flights, key, d, skipped, replace=rebuild)


def flights_windows(
    labels: Sequence[FlightLabel], cfg: Any
) -> tuple[list[FlightWindows], list[dict[str, Any]], list[str]]:
    """Each flight's windows and its entry in the dataset's ``flights``; a flight that cannot be
    read, or whose frame, rotor channel or features differ from the first one's, is skipped
    (logged, and listed as ``"NAME: why"``)."""
    parts: list[FlightWindows] = []
    flights: list[dict[str, Any]] = []
    skipped: list[str] = []
    for lab in _progress(labels, "windows"):
        try:
            fw = flight_windows(lab, cfg)
        except FdiError as exc:
            log.warning("%s skipped: %s", lab.log_path.name, exc)
            skipped.append(f"{lab.name}: {exc}")
            continue
        ref = parts[0] if parts else fw
        if (fw.frame, fw.rotor_channel, fw.feature_names) != (
            ref.frame,
            ref.rotor_channel,
            ref.feature_names,
        ):
            msg = f"{fw.frame}/{fw.rotor_channel} differs from {ref.frame}/{ref.rotor_channel}"
            log.warning("%s skipped: %s", lab.name, msg)
            skipped.append(f"{lab.name}: {msg}")
            continue
        flights.append(
            {
                "name": lab.name,
                "log": lab.log_path.name,
                "airframe": lab.airframe,
                "wind": lab.wind,
                "mission": lab.mission,
                "healthy": lab.healthy,
                "faults": list(lab.faults),
                "n_windows": int(fw.y.shape[0]),
            }
        )
        parts.append(fw)
    return parts, flights, skipped


def write_dataset(
    cache: Path,
    parts: Sequence[FlightWindows],
    flights: Sequence[dict[str, Any]],
    key: dict[str, Any],
    data_dir: Path,
    skipped: Sequence[str] = (),
    replace: bool = False,
) -> Dataset:
    """Write the per-flight windows as one memory-mappable cache and open it.

    The cache is written into a private folder and renamed into place, so two processes that
    build the same cache at once (two training runs started together) never read each other's
    half-written arrays: the first rename wins and the other process opens that cache (unless
    ``replace``: a rebuild asked for, which replaces whatever is there).
    """
    final = cache
    cache = final.with_name(f"{final.name}.tmp{os.getpid()}")
    shutil.rmtree(cache, ignore_errors=True)
    cache.mkdir(parents=True, exist_ok=True)
    y, tr = _write_arrays(cache, parts, int(key["window"]))
    ref = parts[0]
    meta = {
        "key": key,
        "data_dir": str(data_dir.resolve()),
        "manifest_hash": key["manifest"],
        "frame": ref.frame,
        "rotor_channel": ref.rotor_channel,
        "rotor_count": int(y.shape[1]),
        "feature_names": list(ref.feature_names),
        "rate_hz": float(key["rate_hz"]),
        "window": int(key["window"]),
        "stride": int(key["stride"]),
        "n_windows": int(y.shape[0]),
        "flights": list(flights),
        "skipped": list(skipped),
        "class_balance": class_balance(y, tr),
    }
    (cache / "meta.json").write_text(json.dumps(meta, indent=1))
    if not replace and _cache_key(final) == key:  # another process finished the same first:
        shutil.rmtree(cache, ignore_errors=True)  # its cache stays (it may be reading it)
        log.info("dataset %s: built by another process meanwhile", final)
        return open_dataset(final)
    _rename_into_place(cache, final)
    log.info(
        "dataset %s: %d flights, %d windows (%d skipped)",
        final,
        len(parts),
        y.shape[0],
        len(skipped),
    )
    return open_dataset(final)


def _write_arrays(
    cache: Path, parts: Sequence[FlightWindows], window: int
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.bool_]]:
    """The windows (memory-mapped ``x.npy``), labels, end times, transition flags and flight
    indices of ``parts`` end to end; returns the labels and transition flags."""
    ref = parts[0]
    n = sum(p.y.shape[0] for p in parts)
    t, f = int(ref.x.shape[1]) if ref.x.ndim == 3 else window, len(ref.feature_names)
    xm = np.lib.format.open_memmap(cache / "x.npy", mode="w+", dtype=np.float32, shape=(n, t, f))
    i = 0
    for p in parts:
        xm[i : i + p.y.shape[0]] = p.x
        i += p.y.shape[0]
    xm.flush()
    del xm
    y = np.concatenate([p.y for p in parts]).astype(np.float32)
    tr = np.concatenate([p.transition for p in parts])
    np.save(cache / "y.npy", y)
    np.save(cache / "t_end_s.npy", np.concatenate([p.t_end_s for p in parts]))
    np.save(cache / "transition.npy", tr)
    fl = np.concatenate([np.full(p.y.shape[0], k, np.int32) for k, p in enumerate(parts)])
    np.save(cache / "flight.npy", fl)
    return y, tr


def _rename_into_place(cache: Path, final: Path) -> None:
    """``cache`` renamed to ``final``, replacing a stale cache there; where another process's
    cache lands in between, that one stays and ``cache`` goes."""
    if final.exists():  # a rebuild, or a stale cache of other data
        stale = final.with_name(f"{final.name}.old{os.getpid()}")
        try:
            os.replace(final, stale)
        except OSError:
            pass
        shutil.rmtree(stale, ignore_errors=True)
    try:
        os.replace(cache, final)
    except OSError:  # another process's cache landed in between: use that one
        shutil.rmtree(cache, ignore_errors=True)


def _cache_key(cache: Path) -> Any:
    """The key a finished cache was built for (None where there is none or it is unreadable)."""
    try:
        return json.loads((cache / "meta.json").read_text()).get("key")
    except (OSError, ValueError, AttributeError):
        return None


def open_dataset(cache: str | Path) -> Dataset:
    c = Path(cache)
    try:
        meta = json.loads((c / "meta.json").read_text())
        return Dataset(
            path=c,
            x=np.load(c / "x.npy", mmap_mode="r"),
            y=np.load(c / "y.npy"),
            flight=np.load(c / "flight.npy"),
            t_end_s=np.load(c / "t_end_s.npy"),
            transition=np.load(c / "transition.npy"),
            meta=meta,
        )
    except (OSError, ValueError, KeyError) as exc:
        raise FdiError(f"dataset cache {c} is unreadable ({exc}); rebuild it") from None


def _progress(items: Sequence[Any], desc: str) -> Any:
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is in the train extra; without it, no bar
        return items
    return tqdm(items, desc=desc, unit="log", leave=False, mininterval=1.0)


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(prog="fdi-train dataset", description=__doc__.split("\n")[0])
    parser.add_argument("--data", required=True, help="folder of NAME.bin + NAME.json")
    parser.add_argument("--cache", default=None, help="cache folder (default DATA/.cache/...)")
    parser.add_argument("--stride", type=int, default=10)
    parser.add_argument("--window", type=int, default=100)
    parser.add_argument("--rate-hz", type=float, default=10.0)
    parser.add_argument("--rotor-channel", choices=("auto", "rpm", "pwm"), default="auto")
    parser.add_argument("--rebuild", action="store_true")
    args = parser.parse_args(list(argv))
    ds = build_dataset(
        args.data,
        args.cache,
        args.rate_hz,
        args.window,
        args.stride,
        args.rebuild,
        args.rotor_channel,
    )
    summary = {k: ds.meta[k] for k in ("frame", "rotor_channel", "n_windows", "class_balance")}
    summary["flights"] = len(ds.flights)
    summary["cache"] = str(ds.path)
    print(json.dumps(summary, indent=1))
    return 0
