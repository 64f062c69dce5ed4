"""Prometheus metrics of the daemon, on a registry passed in (each test builds a fresh one).

Label values come from small fixed sets (rotor ``1``..``R``, alert level ``warning``/``critical``,
the MAVLink types the daemon reads plus ``other``, the canonical streams), never free text; every
labelled series is created at start so dashboards have data before the first event.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from wsgiref.simple_server import WSGIServer

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, start_http_server

from monitor.decision import MonitorState, RotorState

log = logging.getLogger(__name__)

MESSAGE_TYPES = (
    "HEARTBEAT",
    "ATTITUDE",
    "LOCAL_POSITION_NED",
    "ESC_TELEMETRY_1_TO_4",
    "ESC_TELEMETRY_5_TO_8",
    "SERVO_OUTPUT_RAW",
    "SYS_STATUS",
    "other",
)
STREAMS = ("attitude", "rates", "ekf", "rotors", "armed")
LEVELS = ("warning", "critical")
INFERENCE_BUCKETS_S = (0.0001, 0.0002, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.5)


class Metrics:
    def __init__(self, registry: CollectorRegistry, rotor_count: int = 6) -> None:
        self.registry = registry
        self.rotor_count = rotor_count
        self.severity = Gauge(
            "fdi_rotor_severity_ratio",
            "Estimated blade damage per rotor, fraction of span (NaN while UNKNOWN)",
            ["rotor"],
            registry=registry,
        )
        self.rotor_state = Gauge(
            "fdi_rotor_state",
            "Per-rotor state: -1 unknown, 0 healthy, 1 suspect (warning), 2 fault (critical)",
            ["rotor"],
            registry=registry,
        )
        self.monitor_state = Gauge(
            "fdi_monitor_state",
            "Monitor state: -1 unknown, 0 healthy, 1 suspect, 2 fault",
            registry=registry,
        )
        self.inference = Histogram(
            "fdi_inference_seconds",
            "Model inference time per evaluated state",
            buckets=INFERENCE_BUCKETS_S,
            registry=registry,
        )
        self.messages = Counter(
            "fdi_messages", "MAVLink messages received, by type", ["type"], registry=registry
        )
        self.parse_errors = Counter(
            "fdi_parse_errors", "Corrupt or undecodable MAVLink frames", registry=registry
        )
        self.dropped = Counter(
            "fdi_dropped_chunks", "Received chunks dropped on a full queue", registry=registry
        )
        self.kernel_dropped = Counter(
            "fdi_kernel_dropped_datagrams",
            "UDP datagrams the kernel dropped for a full receive buffer",
            registry=registry,
        )
        self.stream_age = Gauge(
            "fdi_stream_age_seconds",
            "Vehicle-time age of the newest sample of each input stream (+Inf before the first)",
            ["stream"],
            registry=registry,
        )
        self.window_fill = Gauge(
            "fdi_window_fill_ratio", "Fill of the model's state window (1: full)", registry=registry
        )
        self.model_info = Gauge(
            "fdi_model_info",
            "The model in use (value 1)",
            ["name", "version", "channel"],
            registry=registry,
        )
        self.alerts = Counter(
            "fdi_alerts", "Alerts raised, by rotor and level", ["rotor", "level"], registry=registry
        )
        self._add_state_gauges(registry)
        self._set_initial_values(rotor_count)

    def _add_state_gauges(self, registry: CollectorRegistry) -> None:
        """The link's, the in-flight baseline's, the several-rotor model's, the noisy vehicle's
        and the motors'."""
        self.link_up = Gauge("fdi_link_up", "1 while the vehicle is heard", registry=registry)
        self.baseline_state = Gauge(
            "fdi_in_flight_baseline_state",
            "In-flight baseline: -1 off, 0 learning, 1 learnt, 2 abandoned (judged without it)",
            registry=registry,
        )
        self.several_state = Gauge(
            "fdi_several_rotors_state",
            "Model for several damaged rotors: -1 none, 0 beside the vehicle's, 1 publishing",
            registry=registry,
        )
        self.noisy = Gauge(
            "fdi_noisy_vehicle",
            "1 while the flight is judged by the models for noisy vehicles (noisier than the "
            "vehicle's model was trained on)",
            registry=registry,
        )
        self.failed = Gauge(
            "fdi_rotor_failed",
            "1 while the motor is named failed (motor/ESC failure, monitor.model.failure)",
            ["rotor"],
            registry=registry,
        )
        self.failure_kind = Gauge(
            "fdi_rotor_failure_kind",
            "Motor failure kind: 0 none, 1 dead, 2 stuck, 3 intermittent, 4 output forced",
            ["rotor"],
            registry=registry,
        )

    def _set_initial_values(self, rotor_count: int) -> None:
        """Every labelled child present from the start; UNKNOWN, +Inf ages, link down."""
        self._types = frozenset(MESSAGE_TYPES)
        self._msg_children = {t: self.messages.labels(type=t) for t in MESSAGE_TYPES}
        for r in range(1, rotor_count + 1):
            self.severity.labels(rotor=str(r)).set(float("nan"))
            self.rotor_state.labels(rotor=str(r)).set(-1)
            for lvl in LEVELS:
                self.alerts.labels(rotor=str(r), level=lvl)
            self.failed.labels(rotor=str(r)).set(0)
            self.failure_kind.labels(rotor=str(r)).set(0)
        for s in STREAMS:
            self.stream_age.labels(stream=s).set(float("inf"))
        self.monitor_state.set(MonitorState.UNKNOWN.value)
        self.window_fill.set(0.0)
        self.link_up.set(0)
        self.baseline_state.set(-1)
        self.several_state.set(-1)
        self.noisy.set(0)
        self._model_labels: tuple[str, str, str] | None = None
        # label children looked up once: set_rotors runs on every evaluated state
        self._sev = [self.severity.labels(rotor=str(r)) for r in range(1, rotor_count + 1)]
        self._state = [self.rotor_state.labels(rotor=str(r)) for r in range(1, rotor_count + 1)]
        self.stream_ages = {s: self.stream_age.labels(stream=s) for s in STREAMS}

    def count_message(self, msg_type: str) -> None:
        self._msg_children[msg_type if msg_type in self._types else "other"].inc()

    @property
    def model_labels(self) -> tuple[str, str, str] | None:
        """The model metric's (name, version, channel); None before the first model."""
        return self._model_labels

    def set_model(self, name: str, version: str, channel: str) -> None:
        if self._model_labels is not None:
            self.model_info.remove(*self._model_labels)
        self._model_labels = (name, version, channel)
        self.model_info.labels(name=name, version=version, channel=channel).set(1)

    def set_rotors(
        self, severity: Sequence[float] | None, states: Sequence[RotorState], monitor: MonitorState
    ) -> None:
        unknown = monitor is MonitorState.UNKNOWN
        for r in range(self.rotor_count):
            sev = float("nan") if severity is None or r >= len(severity) else float(severity[r])
            self._sev[r].set(sev)
            st = states[r].value if r < len(states) else -1
            if unknown and st == RotorState.HEALTHY.value:
                st = -1  # missing data never reads healthy
            self._state[r].set(st)
        self.monitor_state.set(monitor.value)

    def set_failed(self, rotor: int, kind_code: int) -> None:
        """A motor named failed (kind code of ``monitor.model.failure.KIND_CODE``); 0 clears."""
        if 1 <= rotor <= self.rotor_count:
            self.failed.labels(rotor=str(rotor)).set(1 if kind_code else 0)
            self.failure_kind.labels(rotor=str(rotor)).set(kind_code)

    def alert(self, rotor: int, level: str) -> None:
        if level in LEVELS and 1 <= rotor <= self.rotor_count:
            self.alerts.labels(rotor=str(rotor), level=level).inc()


class MetricsServer:
    """prometheus-client's HTTP exporter (its own thread, off the event loop)."""

    def __init__(self, registry: CollectorRegistry, host: str, port: int) -> None:
        self.server: WSGIServer
        self.thread: threading.Thread
        self.server, self.thread = start_http_server(port, addr=host, registry=registry)
        self.host, self.port = host, int(self.server.server_port)
        log.info("metrics on http://%s:%d/metrics", self.host, self.port)

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(2.0)
