"""``fdi-monitor --connect URL``: the live daemon (asyncio) and log replay.

Tasks on one event loop, each referenced and awaited at shutdown: ``rx`` (queue -> sans-IO MAVLink
decode -> engine), ``heartbeat`` (1 Hz wall clock, MAV_TYPE_ONBOARD_CONTROLLER, component 191, the
vehicle's system id), ``link-watch`` (link loss on the wall clock -> UNKNOWN; rates asked again on
recovery and after a vehicle reboot), ``watchdog`` (systemd WATCHDOG=1), and a reload task per
SIGHUP. Everything the monitor decides runs on vehicle time (message timestamps), so accelerated
simulations and replays behave as in real time. SIGTERM / SIGINT: clean exit well within 2 s.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Coroutine, Sequence
from pathlib import Path
from typing import IO, Any, TextIO

from prometheus_client import CollectorRegistry

from monitor.cli import EXIT_INTERRUPTED
from monitor.daemon import egress, mavout
from monitor.daemon.config import MonitorConfig, cli_overrides, config_path, load_config
from monitor.daemon.engine import Engine, Evaluation
from monitor.daemon.failures import FailureWatch
from monitor.daemon.link import (
    MavCodec,
    MAVLinkMessage,
    Transport,
    open_transport,
    read_signing_key,
)
from monitor.daemon.metrics import Metrics, MetricsServer
from monitor.daemon.replay import (
    EXIT_NOTHING_JUDGED,
    REPLAY_BATCH,
    Summary,
    emitter,
    is_replay_source,
    model_name,
    noisy_from,
    run_replay,
)
from monitor.daemon.sdnotify import Notifier
from monitor.daemon.startup import check_models
from monitor.decision import MonitorState
from monitor.errors import ConfigError, FdiError
from monitor.logs.decode import MAV_AUTOPILOT_INVALID, MavClock, decode_mavlink
from monitor.model.calibrate import Calibration
from monitor.model.failure import KIND_CODE, Failure, detect_log
from monitor.model.infer import model_picker, noisy_models

log = logging.getLogger(__name__)

LINK_WATCH_S = 0.25
KERNEL_DROPS_S = 1.0
SHUTDOWN_GRACE_S = 1.5


def add_replay_options(p: argparse.ArgumentParser) -> None:
    """The options that choose how a log or a vehicle is judged (config, model, calibration,
    in-flight baseline): ``fdi-monitor --connect`` and ``fdi-monitor report`` take them alike."""
    p.add_argument("--config", metavar="FILE", help="YAML config (default $FDI_CONFIG or /etc)")
    p.add_argument(
        "--model", metavar="PATH", help="ONNX model (default: the shipped one that fits)"
    )
    p.add_argument("--calibration", metavar="FILE", help="airframe calibration YAML")
    baseline = p.add_mutually_exclusive_group()
    baseline.add_argument(
        "--in-flight-baseline",
        action="store_true",
        default=None,
        help="learn each flight's healthy baseline in the air, ESC RPM vehicles too "
        "(in_flight_baseline.enabled; motor-output vehicles learn one by default)",
    )
    baseline.add_argument(
        "--no-in-flight-baseline",
        action="store_false",
        dest="in_flight_baseline",
        help="never learn one, motor-output vehicles included",
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fdi-monitor",
        description="Rotor fault detection daemon: live MAVLink (udpin:, udpout:, tcp:, tcpin:, "
        "serial) or replay of a recorded .bin/.tlog.",
    )
    p.add_argument("--connect", metavar="URL", help="MAVLink connection or a .bin/.tlog to replay")
    add_replay_options(p)
    p.add_argument("--metrics", metavar="HOST:PORT", help="Prometheus exporter (127.0.0.1 default)")
    p.add_argument("--output", metavar="FILE.jsonl", help="one JSON line per evaluated state")
    p.add_argument("--speed", metavar="max|X", help="replay speed: max or X times real time")
    p.add_argument("--log-level", choices=("DEBUG", "INFO", "WARNING", "ERROR"))
    return p


def cli_pairs(args: argparse.Namespace) -> dict[str, str | None]:
    return {
        "link.url": args.connect,
        "model.path": args.model,
        "model.calibration": args.calibration,
        "in_flight_baseline.enabled": None
        if args.in_flight_baseline is None
        else str(args.in_flight_baseline),
        "in_flight_baseline.motor_outputs": "false" if args.in_flight_baseline is False else None,
        "metrics.listen": args.metrics,
        "output.jsonl": args.output,
        "replay.speed": args.speed,
        "log_level": args.log_level,
    }


def make_loader(args: argparse.Namespace) -> Callable[[], MonitorConfig]:
    """Loads the config as at start (file, environment, flags); called again on SIGHUP."""
    cli = cli_overrides(cli_pairs(args))

    def load() -> MonitorConfig:
        return load_config(config_path(args.config, os.environ), os.environ, cli)

    return load


def _stream_group(stream: str, channel: str | None) -> str:
    """The ``fdi_stream_age_seconds`` label of a canonical stream ("" for none)."""
    if stream in ("attitude", "rates", "ekf", "armed"):
        return stream
    if channel == "rpm":
        return "rotors" if stream.startswith("esc") else ""
    return "rotors" if stream == "motors" else ""


class Daemon:
    """One run of the monitor: live over a transport, or a replay; ``run()`` returns the exit code."""

    def __init__(
        self,
        cfg: MonitorConfig,
        reload: Callable[[], MonitorConfig] | None = None,
        *,
        registry: CollectorRegistry | None = None,
        notifier: Notifier | None = None,
        stdout: TextIO | None = None,
    ) -> None:
        self.cfg = cfg
        self._reload_fn = reload
        self.registry = registry if registry is not None else CollectorRegistry()
        self.notifier = notifier if notifier is not None else Notifier.from_env()
        self.stdout = stdout if stdout is not None else sys.stdout
        self.metrics = Metrics(self.registry)
        self.stop = asyncio.Event()
        calibration = Calibration.load(cfg.model.calibration) if cfg.model.calibration else None
        self.replay = is_replay_source(cfg.link.url)
        self.models = model_picker(
            cfg.model.path, cfg.model.models_dir, cfg.model.in_flight_path, cfg.model.several_path
        )
        self.noisy_models = noisy_models(cfg.model.noisy_models_dir, cfg.model.path)
        self.engine = Engine(
            cfg.decision,
            self.models,
            self._on_eval,
            stride=cfg.model.stride,
            batch=REPLAY_BATCH if self.replay and cfg.replay.factor is None else 1,
            stale_s=cfg.link.stale_s,
            live_detect=not self.replay,
            calibration=calibration,
            in_flight_baseline=cfg.in_flight_baseline,
            in_flight_picker=self.models.in_flight,
            several_picker=self.models.several,
            plausibility=cfg.plausibility,
            noisy_models=self.noisy_models,
        )
        self.limiter = mavout.StatusLimiter(cfg.output.statustext_min_interval_s)
        self.failures = FailureWatch(cfg.failure, self._on_failure, self._on_failures_cleared)
        self.summary = Summary(cfg.link.url, 6, replay=self.replay)
        self._jsonl: IO[str] | None = None
        self._emit: Callable[[Evaluation], None] = lambda ev: None
        self._tasks: set[asyncio.Task[Any]] = set()
        # live state
        self.transport: Transport | None = None
        self.codec: MavCodec | None = None
        self.clock = MavClock()
        self.vehicle: tuple[int, int] | None = None  # (system, component) of the autopilot
        self.link_up = False
        self.last_rx = -math.inf  # time.monotonic() of the last vehicle message
        self.boot_ms = 0
        self._reboots = 0
        self._next_nvf_s = -math.inf
        self._last_monitor = MonitorState.UNKNOWN
        self._last_baseline = -1  # the in-flight baseline state last announced
        self._last_noisy = False  # the models for noisy vehicles judge (last announced)
        self._group_t: dict[str, float] = {}  # stream-age group -> newest sample time
        self._group_of: dict[str, str] = {}
        self._group_channel: str | None = None
        self.sent: dict[str, int] = {}  # message type -> count sent
        self.refused = 0  # messages monitor.daemon.egress would not let out
        self.other_systems: set[int] = set()  # autopilots heard that are not the vehicle

    # -- task bookkeeping ------------------------------------------------------------------
    def _spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[Any]:
        task = asyncio.create_task(coro, name=name)
        self._tasks.add(task)
        return task

    # -- entry -----------------------------------------------------------------------------
    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, self.stop.set)
        loop.add_signal_handler(signal.SIGHUP, self._on_sighup)
        server: MetricsServer | None = None
        try:
            addr = self.cfg.metrics.address
            if addr is not None:
                try:
                    server = MetricsServer(self.registry, *addr)
                except OSError as exc:
                    raise ConfigError(
                        f"metrics.listen: cannot bind {addr[0]}:{addr[1]}: {exc}"
                    ) from None
            if self.cfg.output.jsonl:
                try:
                    self._jsonl = await asyncio.to_thread(
                        open, self.cfg.output.jsonl, "w", encoding="utf-8"
                    )
                except OSError as exc:
                    raise ConfigError(f"output.jsonl: {exc}") from None
            self._emit = emitter(self.summary, self._jsonl)
            if self.notifier.watchdog_interval_s:
                self._spawn(self._watchdog(), "watchdog")
            if self.replay:
                return await self._run_replay()
            return await self._run_live()
        finally:
            for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
                loop.remove_signal_handler(sig)
            self.notifier.stopping()
            await self._cancel_tasks()
            if self.transport is not None:
                await self.transport.close()
            if server is not None:
                await asyncio.to_thread(server.close)
            if self._jsonl is not None:
                self._jsonl.close()
            self.notifier.close()

    async def _cancel_tasks(self) -> None:
        tasks = list(self._tasks)
        for t in tasks:
            t.cancel()
        if tasks:
            done = await asyncio.wait(tasks, timeout=SHUTDOWN_GRACE_S)
            for t in done[0]:
                if not t.cancelled() and t.exception() is not None:
                    log.error("task %s failed: %s", t.get_name(), t.exception())
        self._tasks.clear()

    async def _run_replay(self) -> int:
        self.notifier.ready("replaying")
        task = self._spawn(
            run_replay(
                self.cfg.link.url, self.engine, self.summary, self.cfg.replay.factor, self.stop
            ),
            "replay",
        )
        await task
        self._tasks.discard(task)
        self._set_model_metric()
        print(self.summary.text(), file=self.stdout, flush=True)
        await self._replay_failures()
        if self.summary.valid == 0 and not self.stop.is_set():
            log.error(
                "replay judged no state (%s): exit %d",
                self.summary.judgement(),
                EXIT_NOTHING_JUDGED,
            )
            return EXIT_NOTHING_JUDGED
        return 0

    async def _replay_failures(self) -> None:
        """The motor-failure rules over the whole log (``monitor.model.failure.detect_log``),
        after the summary: one line per motor named failed."""
        if self.stop.is_set() or not self.cfg.failure.enabled:
            return
        try:
            found = await asyncio.to_thread(
                detect_log, self.cfg.link.url, self.engine.frame, self.cfg.failure
            )
        except FdiError as exc:
            log.warning("motor failure rules not run on the replay: %s", exc)
            return
        for f in found:
            self._on_failure(f)
        lines = [
            f"  t = {f.t_s:6.1f} s  motor {f.motor} failed ({f.kind}): {f.rule}" for f in found
        ]
        head = f"motor failures ({len(found)}):" if found else "motor failures: none"
        print("\n".join([head, *lines]), file=self.stdout, flush=True)

    async def _run_live(self) -> int:
        cfg = self.cfg
        key = read_signing_key(cfg.link.signing_key_file) if cfg.link.signing_key_file else None
        self.codec = MavCodec(1, cfg.link.component_id, key)
        q: asyncio.Queue[bytes] = asyncio.Queue(maxsize=cfg.link.queue_size)
        await asyncio.to_thread(self.models.preload)
        if self.noisy_models is not None:
            await asyncio.to_thread(self.noisy_models.preload)
        self.transport = open_transport(cfg.link.url, q, cfg.link.baud)
        await self.transport.open()
        log.info("listening on %s", cfg.link.url)
        core = {
            self._spawn(self._rx(q), "rx"),
            self._spawn(self._heartbeat(), "heartbeat"),
            self._spawn(self._link_watch(), "link-watch"),
            self._spawn(self._kernel_drop_watch(), "kernel-drops"),
        }
        self.notifier.ready(f"connected to {cfg.link.url}")
        stopper = self._spawn(self.stop.wait(), "stop")
        done, _ = await asyncio.wait({stopper, *core}, return_when=asyncio.FIRST_COMPLETED)
        failed = [t for t in done if t is not stopper]
        if failed:  # a core task must never end: fail loudly, systemd restarts the service
            for t in failed:
                exc = t.exception()
                log.error("task %s ended: %r", t.get_name(), exc)
            return 1
        log.info("stopping")
        self.summary.domain_error = self.engine.domain_error
        self.summary.model = model_name(self.engine)
        self.summary.noisy_from = noisy_from(self.engine)
        print(self.summary.text(), file=self.stdout, flush=True)
        return 0

    # -- live tasks ------------------------------------------------------------------------
    async def _rx(self, q: asyncio.Queue[bytes]) -> None:
        assert self.codec is not None and self.transport is not None
        codec, metrics = self.codec, self.metrics
        seen_errors = seen_drops = 0
        while True:
            data = await q.get()
            while True:  # everything that arrived meanwhile, in one wake-up
                for msg in codec.feed(data):
                    try:
                        self._handle(msg)
                    except (ValueError, TypeError, KeyError, AttributeError) as exc:
                        codec.parse_errors += 1  # a well-framed message with bad content
                        log.warning("bad %s message skipped: %s", msg.get_type(), exc)
                try:
                    data = q.get_nowait()
                except asyncio.QueueEmpty:
                    break
            if codec.parse_errors != seen_errors:
                metrics.parse_errors.inc(codec.parse_errors - seen_errors)
                seen_errors = codec.parse_errors
            if self.transport.dropped != seen_drops:
                metrics.dropped.inc(self.transport.dropped - seen_drops)
                seen_drops = self.transport.dropped

    async def _kernel_drop_watch(self) -> None:
        """Once a second: datagrams the kernel dropped before the daemon read them (a daemon
        starved of CPU), into ``fdi_kernel_dropped_datagrams_total`` and the log."""
        assert self.transport is not None
        seen = 0
        while True:
            await asyncio.sleep(KERNEL_DROPS_S)
            n = self.transport.kernel_dropped()
            if n > seen:
                if seen == 0 or n // 1000 > seen // 1000:
                    log.warning(
                        "the kernel dropped %d datagrams so far (the daemon fell behind)", n
                    )
                self.metrics.kernel_dropped.inc(n - seen)
                seen = n

    def _handle(self, msg: MAVLinkMessage) -> None:
        mtype = msg.get_type()
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == "HEARTBEAT" and msg.autopilot != MAV_AUTOPILOT_INVALID:
            ours = self.vehicle[0] if self.vehicle is not None else self.cfg.link.system_id
            if ours in (0, src[0]):
                if self.vehicle is None:
                    self._identify(src)
            elif src[0] not in self.other_systems:
                self._other_system(src)
        if self.vehicle is None or src != self.vehicle:
            return  # a ground station, a router, our own echo, another vehicle
        self.metrics.count_message(mtype)
        self.last_rx = time.monotonic()
        if not self.link_up:
            self._link_regained()
        if mtype == "PARAM_VALUE":
            self._on_param(msg)
            return
        tb = getattr(msg, "time_boot_ms", None)
        if tb is not None:
            self.boot_ms = int(tb)
        if self.engine.channel != self._group_channel:
            self._group_channel, self._group_of = self.engine.channel, {}
        for s in decode_mavlink(msg, self.clock, nonfinite=True):
            group = self._group_of.get(s.stream)
            if group is None:
                group = self._group_of[s.stream] = _stream_group(s.stream, self.engine.channel)
            if group:
                self._group_t[group] = s.t_s
            self.engine.push(s)
            self.failures.push(s, self.engine)
        if self.clock.reboots != self._reboots:
            self._reboots = self.clock.reboots
            log.warning("vehicle rebooted: asking for message rates again")
            self.engine.note_input(
                self.clock.now(), "reboot", "vehicle rebooted (time_boot_ms went back)"
            )
            self._request_rates()

    def _on_param(self, msg: MAVLinkMessage) -> None:
        pid = msg.param_id
        name = (pid.decode(errors="replace") if isinstance(pid, bytes) else str(pid)).rstrip("\x00")
        if name in mavout.FRAME_PARAMS and math.isfinite(float(msg.param_value)):
            self.engine.set_param(name, float(msg.param_value))
            self.failures.param(name, float(msg.param_value))

    def _other_system(self, src: tuple[int, int]) -> None:
        """An autopilot of another system id than the vehicle's (or than ``link.system_id``
        before the vehicle is heard): another vehicle, or ours with a changed SYSID_THISMAV.
        Never followed (its data would be judged as our vehicle's); the monitor says so while
        our vehicle is silent."""
        self.other_systems.add(src[0])
        if self.vehicle is None:
            log.warning(
                "an autopilot of system %d is on the link; waiting for system %d (link.system_id)",
                src[0],
                self.cfg.link.system_id,
            )
            return
        log.warning(
            "an autopilot of system %d is on the link; monitoring system %d only (a changed "
            "system id is not followed: restart the monitor to monitor it)",
            src[0],
            self.vehicle[0],
        )

    def _identify(self, src: tuple[int, int]) -> None:
        assert self.codec is not None
        self.vehicle = src
        self.codec.set_system(src[0])
        log.info("vehicle: system %d component %d", *src)

    def _link_regained(self) -> None:
        self.link_up = True
        self.metrics.link_up.set(1)
        log.info("link to the vehicle up: asking for message rates and frame parameters")
        self._request_rates()
        if self.vehicle is not None and not self.engine.params:
            for m in mavout.param_requests(*self.vehicle):
                self._send(m)

    def _request_rates(self) -> None:
        if self.vehicle is None or self.cfg.link.request_rate_hz <= 0:
            return
        for m in mavout.rate_requests(*self.vehicle, self.cfg.link.request_rate_hz):
            self._send(m)

    def _send(self, msg: MAVLinkMessage) -> None:
        if self.transport is None or self.codec is None:
            return
        if not egress.allowed(msg):  # the monitor never commands the vehicle
            self.refused += 1
            log.error("refused to send %s: not a message the monitor may send", msg.get_type())
            return
        self.transport.send(self.codec.encode(msg))
        kind = msg.get_type()
        self.sent[kind] = self.sent.get(kind, 0) + 1

    async def _heartbeat(self) -> None:
        period = 1.0 / self.cfg.link.heartbeat_hz
        while True:
            self._send(mavout.heartbeat())
            await asyncio.sleep(period)

    async def _link_watch(self) -> None:
        while True:
            await asyncio.sleep(LINK_WATCH_S)
            if self.link_up and time.monotonic() - self.last_rx > self.cfg.link.link_timeout_s:
                self.link_up = False
                self.metrics.link_up.set(0)
                log.warning(
                    "no message from the vehicle for %.1f s: link lost",
                    self.cfg.link.link_timeout_s,
                )
                why = "link lost"
                if self.other_systems:
                    ids = ", ".join(map(str, sorted(self.other_systems)))
                    why += f" (an autopilot of system {ids} is heard: a changed system id?)"
                self.engine.tick_wall(why)

    async def _watchdog(self) -> None:
        interval = self.notifier.watchdog_interval_s or 1.0
        while True:
            self.notifier.watchdog()
            await asyncio.sleep(interval)

    # -- reload ----------------------------------------------------------------------------
    def _on_sighup(self) -> None:
        self._spawn(self._reload(), "reload")

    async def _reload(self) -> None:
        task = asyncio.current_task()
        try:
            if self._reload_fn is None:
                log.warning("SIGHUP: no configuration source to reload")
                return
            self.notifier.notify("RELOADING=1", f"MONOTONIC_USEC={time.monotonic_ns() // 1000}")
            try:
                new = await asyncio.to_thread(self._reload_fn)
            except FdiError as exc:
                log.error("reload failed, keeping the old configuration: %s", exc)
                self.notifier.ready("reload failed; old configuration kept")
                return
            self.apply(new)
            self.notifier.ready("configuration reloaded")
        finally:
            if task is not None:
                self._tasks.discard(task)

    def apply(self, new: MonitorConfig) -> None:
        """Take a reloaded configuration; what needs a restart is named in the log."""
        old = self.cfg
        for name, a, b in (
            ("link.url", old.link.url, new.link.url),
            ("model.path", old.model.path, new.model.path),
            ("model.calibration", old.model.calibration, new.model.calibration),
            ("model.in_flight_path", old.model.in_flight_path, new.model.in_flight_path),
            ("model.several_path", old.model.several_path, new.model.several_path),
            ("model.noisy_models_dir", old.model.noisy_models_dir, new.model.noisy_models_dir),
            ("in_flight_baseline", old.in_flight_baseline, new.in_flight_baseline),
            ("plausibility", old.plausibility, new.plausibility),
            ("failure", old.failure, new.failure),
            ("metrics.listen", old.metrics.listen, new.metrics.listen),
            ("output.jsonl", old.output.jsonl, new.output.jsonl),
            ("link.signing_key_file", old.link.signing_key_file, new.link.signing_key_file),
        ):
            if a != b:
                log.warning(
                    "reload: %s changed (%r -> %r): takes effect after a restart", name, a, b
                )
        self.engine.reconfigure(new.decision, new.model.stride, new.link.stale_s)
        self.limiter.min_interval_s = new.output.statustext_min_interval_s
        logging.getLogger().setLevel(new.log_level)
        self.cfg = new
        log.info("configuration reloaded")

    # -- outputs ---------------------------------------------------------------------------
    def _set_model_metric(self) -> None:
        m = self.engine.model
        if m is not None:
            self.metrics.set_model(m.meta.name, m.meta.version, m.meta.rotor_channel)

    def _on_eval(self, ev: Evaluation) -> None:
        metrics = self.metrics
        self._emit(ev)
        metrics.set_rotors(ev.severity, ev.rotor_states, ev.monitor_state)
        metrics.window_fill.set(self.engine.window_fill)
        baseline = self.engine.baseline_state
        metrics.baseline_state.set(baseline)
        metrics.several_state.set(self.engine.several_state)
        metrics.noisy.set(int(self.engine.noisy))
        if ev.severity is not None:
            metrics.inference.observe(ev.inference_s)
        for tr in ev.transitions:
            if tr.is_alert:
                metrics.alert(tr.rotor, tr.new.level)
                log.warning("rotor %d %s: damage %.0f%%", tr.rotor, tr.new.level, 100 * tr.severity)
            else:
                log.info("rotor %d back to %s", tr.rotor, tr.new.level)
        if self.replay:
            return
        self._stream_ages(ev.t_s)
        if self.engine.model is not None and metrics.model_labels is None:
            self._set_model_metric()
        # handed to the models for noisy vehicles, or back
        if self.engine.noisy != self._last_noisy:
            self._last_noisy = self.engine.noisy
            self._set_model_metric()
            self.limiter.offer("noisy", *mavout.noisy_text(self._last_noisy))
        for tr in ev.transitions:
            self.limiter.offer(f"rotor{tr.rotor}", *mavout.transition_text(tr))
        if baseline != self._last_baseline:
            self._last_baseline = baseline
            news = mavout.baseline_text(baseline)
            if news is not None:
                self.limiter.offer("baseline", *news)
        was_unknown = self._last_monitor is MonitorState.UNKNOWN
        self._last_monitor = ev.monitor_state
        is_unknown = ev.monitor_state is MonitorState.UNKNOWN
        if (
            ev.monitor_changed
            and was_unknown != is_unknown
            and not ev.reason.startswith("link lost")
        ):
            self.limiter.offer("monitor", *mavout.monitor_text(ev.monitor_state, ev.reason))
        for sev, text in self.limiter.due(ev.t_s):
            self._send(mavout.statustext(sev, text))
        period = 1.0 / self.cfg.output.named_value_hz
        if ev.t_s >= self._next_nvf_s - 1e-6:
            self._next_nvf_s = max(self._next_nvf_s + period, ev.t_s + period / 2)
            for m in mavout.named_values(self.boot_ms, ev.severity, ev.most_damaged):
                self._send(m)
            for m in mavout.failure_values(self.boot_ms, self.failures.failed):
                self._send(m)

    def _on_failure(self, f: Failure) -> None:
        """A motor named failed (``monitor.daemon.failures``): out at once, past the limiter."""
        self.metrics.set_failed(f.motor, KIND_CODE[f.kind])
        if self.replay:
            return
        self._send(mavout.statustext(*mavout.failure_text(f.text)))
        for m in mavout.failure_values(self.boot_ms, self.failures.failed or [f.motor]):
            self._send(m)

    def _on_failures_cleared(self, motors: list[int]) -> None:
        log.info("disarmed: motors %s no longer named failed", ",".join(map(str, motors)))
        for motor in motors:
            self.metrics.set_failed(motor, 0)

    def _stream_ages(self, now_s: float) -> None:
        for name, child in self.metrics.stream_ages.items():
            t = self._group_t.get(name)
            child.set(math.inf if t is None else max(now_s - t, 0.0))


def main(argv: Sequence[str]) -> int:
    args = build_parser().parse_args(list(argv))
    loader = make_loader(args)
    cfg = loader()
    logging.getLogger().setLevel(cfg.log_level)
    if not cfg.link.url:
        raise ConfigError("link.url: no connection given (--connect URL, FDI_LINK_URL or the file)")
    if is_replay_source(cfg.link.url) and not Path(cfg.link.url).is_file():
        raise ConfigError(f"link.url: {cfg.link.url}: no such log file")
    check_models(cfg.model)  # a missing or corrupt model: refuse to start (exit 2)

    async def go() -> int:
        return await Daemon(cfg, loader).run()

    with contextlib.suppress(KeyboardInterrupt):
        return asyncio.run(go())
    return EXIT_INTERRUPTED
