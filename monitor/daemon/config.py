"""The daemon's configuration: a tree of frozen dataclasses, loaded from YAML and checked at start-up.

Precedence, highest first: command-line flags, environment variables ``FDI_<SECTION>_<KEY>``
(``FDI_DECISION_WARNING_SEVERITY=0.06``, top-level keys as ``FDI_<KEY>``), the YAML file
(``--config FILE``, else ``$FDI_CONFIG``, else ``/etc/fdi-monitor/fdi-monitor.yaml`` when present),
then the defaults below. Every key is validated; an error names it (``ConfigError``).
``deploy/fdi-monitor.example.yaml`` lists every key at its default (a test keeps them in step).
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from monitor.decision import DecisionConfig
from monitor.errors import ConfigError
from monitor.model.baseline import BaselineConfig
from monitor.model.failure import FailureConfig
from monitor.pipeline.plausibility import PlausibilityConfig
from monitor.validate import choice, integer, number, positive, string

ETC_CONFIG = Path("/etc/fdi-monitor/fdi-monitor.yaml")
ENV_PREFIX = "FDI_"
LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
DEFAULT_BAUD = 57600
MAV_COMP_ID_ONBOARD_COMPUTER = 191  # the monitor's MAVLink component id


@dataclass(frozen=True)
class LinkConfig:
    url: str = ""  # udpin:/udpout:/tcp:/tcpin:HOST:PORT, /dev/ttyX[,BAUD], or a .bin/.tlog file
    baud: int = DEFAULT_BAUD  # serial devices whose URL gives no ",BAUD"
    component_id: int = MAV_COMP_ID_ONBOARD_COMPUTER
    heartbeat_hz: float = 1.0
    request_rate_hz: float = 10.0  # SET_MESSAGE_INTERVAL asked for each stream; 0: never ask
    link_timeout_s: float = 3.0  # no vehicle message for this long (wall clock): link lost
    stale_s: float = 1.0  # a stream older than this (vehicle time): inputs stale, UNKNOWN
    queue_size: int = 2048  # bound of the queue between transport and decoder
    signing_key_file: str = ""  # MAVLink 2 signing: 32-byte key file (raw, or hex/base64 text)
    system_id: int = 0  # the vehicle's SYSID_THISMAV; 0: the first autopilot heard

    def __post_init__(self) -> None:
        string(self, "link", "url", "signing_key_file")
        integer(self, "link", "baud", lo=1200, hi=12_000_000)
        integer(self, "link", "system_id", lo=0, hi=255)
        integer(self, "link", "component_id", lo=1, hi=255)
        integer(self, "link", "queue_size", lo=16, hi=1_000_000)
        positive(self, "link", "heartbeat_hz", "link_timeout_s", "stale_s")
        number(self, "link", "request_rate_hz", lo=0.0)


@dataclass(frozen=True)
class ModelConfig:
    path: str = ""  # an .onnx file; "": the shipped model that fits the stream
    models_dir: str = ""  # where shipped models live; "": the project's models/
    calibration: str = ""  # airframe calibration from `fdi-monitor calibrate`
    # the model for after the in-flight baseline is learnt; "": the shipped one that fits (none
    # with `path` set)
    in_flight_path: str = ""
    # the model for several damaged rotors, run beside the vehicle's model; "": the shipped one
    # that fits (none with `path` set); "off": none
    several_path: str = ""
    # the models for a flight noisier than the vehicle's model was trained on (its card's noise
    # domain, monitor.model.noise); "": the project's models/realistic (none with `path` set);
    # "off": none, such a flight reads UNKNOWN
    noisy_models_dir: str = ""
    stride: int = 1  # run the model on every Nth new state

    def __post_init__(self) -> None:
        string(
            self,
            "model",
            "path",
            "models_dir",
            "calibration",
            "in_flight_path",
            "several_path",
            "noisy_models_dir",
        )
        integer(self, "model", "stride", lo=1, hi=10_000)


@dataclass(frozen=True)
class OutputConfig:
    named_value_hz: float = 2.0  # NAMED_VALUE_FLOAT FDI_R1..R6, FDI_MAX, FDI_ROTOR
    statustext_min_interval_s: float = 1.0  # rate limit of STATUSTEXT
    jsonl: str = ""  # one JSON line per evaluated state; "": none

    def __post_init__(self) -> None:
        positive(self, "output", "named_value_hz")
        number(self, "output", "statustext_min_interval_s", lo=0.0)
        string(self, "output", "jsonl")


@dataclass(frozen=True)
class MetricsConfig:
    listen: str = ""  # Prometheus HOST:PORT (or PORT, on 127.0.0.1); "": no metrics server

    def __post_init__(self) -> None:
        string(self, "metrics", "listen")
        if self.listen:
            parse_listen(self.listen)

    @property
    def address(self) -> tuple[str, int] | None:
        return parse_listen(self.listen) if self.listen else None


@dataclass(frozen=True)
class ReplayConfig:
    speed: str = "max"  # "max" (as fast as possible) or a factor of real time, e.g. "5"

    def __post_init__(self) -> None:
        string(self, "replay", "speed")
        parse_speed(self.speed)

    @property
    def factor(self) -> float | None:
        """None for as fast as possible, else the multiple of real time."""
        return parse_speed(self.speed)


@dataclass(frozen=True)
class MonitorConfig:
    link: LinkConfig = field(default_factory=LinkConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    in_flight_baseline: BaselineConfig = field(default_factory=BaselineConfig)
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)
    failure: FailureConfig = field(default_factory=FailureConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    log_level: str = "INFO"

    def __post_init__(self) -> None:
        choice(self, "", "log_level", LOG_LEVELS)


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` or ``PORT`` (on 127.0.0.1)."""
    host, _, port_s = text.rpartition(":")
    host = host or "127.0.0.1"
    try:
        port = int(port_s)
    except ValueError:
        raise ConfigError(f"metrics.listen: expected HOST:PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"metrics.listen: port out of range in {text!r}")
    return host, port


def parse_speed(text: str) -> float | None:
    if text == "max":
        return None
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(f"replay.speed: expected 'max' or a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"replay.speed: must be > 0, got {text!r}")
    return v


# ---- loading -------------------------------------------------------------------------------


def _field_type(cls: type, name: str) -> Any:
    return typing.get_type_hints(cls)[name]


def _convert_text(text: str, typ: Any, key: str) -> object:
    """An environment or command-line string into the field's type."""
    if typ is bool:
        low = text.strip().lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ConfigError(f"{key}: expected a boolean, got {text!r}")
    if typ is int:
        try:
            return int(text)
        except ValueError:
            raise ConfigError(f"{key}: expected an integer, got {text!r}") from None
    if typ is float:
        try:
            return float(text)
        except ValueError:
            raise ConfigError(f"{key}: expected a number, got {text!r}") from None
    return text


def _build(cls: type, data: Mapping[str, Any], prefix: str) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in fields:
            raise ConfigError(f"{prefix}{k}: unknown key (known: {', '.join(fields)})")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        typ = _field_type(cls, name)
        key = prefix + name
        if dataclasses.is_dataclass(typ) and isinstance(typ, type):
            kwargs[name] = _build(typ, value if value is not None else {}, key + ".")
            continue
        if typ is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if typ is str and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = str(value)  # `speed: 5` in YAML
        if typ in (int, float, str, bool) and not isinstance(value, typ):
            raise ConfigError(f"{key}: expected {typ.__name__}, got {value!r}")
        if typ is int and isinstance(value, bool):
            raise ConfigError(f"{key}: expected int, got {value!r}")
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a dataclass __post_init__ comparing a wrong type
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: {exc}") from None


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(dict(out[k]), v)
        else:
            out[k] = v
    return out


def _keys(cls: type, prefix: str = "") -> dict[str, tuple[tuple[str, ...], Any]]:
    """Flat ``SECTION_KEY`` (upper case) -> (path, type) for every leaf key."""
    out: dict[str, tuple[tuple[str, ...], Any]] = {}
    for f in dataclasses.fields(cls):
        typ = _field_type(cls, f.name)
        if dataclasses.is_dataclass(typ) and isinstance(typ, type):
            for k, (path, t) in _keys(typ).items():
                out[f"{f.name.upper()}_{k}"] = ((f.name, *path), t)
        else:
            out[f.name.upper()] = ((f.name,), typ)
    return out


def _nest(path: tuple[str, ...], value: object) -> dict[str, Any]:
    d: dict[str, Any] = {path[-1]: value}
    for p in reversed(path[:-1]):
        d = {p: d}
    return d


def env_overrides(environ: Mapping[str, str]) -> dict[str, Any]:
    """``FDI_*`` variables as a nested mapping; an unknown ``FDI_`` variable is an error."""
    table = _keys(MonitorConfig)
    out: dict[str, Any] = {}
    for name, text in environ.items():
        if not name.startswith(ENV_PREFIX) or name == "FDI_CONFIG":
            continue
        flat = name[len(ENV_PREFIX) :]
        if flat not in table:
            raise ConfigError(f"{name}: unknown configuration variable")
        path, typ = table[flat]
        out = _merge(out, _nest(path, _convert_text(text, typ, ".".join(path) + f" ({name})")))
    return out


def read_yaml(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"config file {path}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(
            f"config file {path}: not valid YAML ({str(exc).splitlines()[0]})"
        ) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path}: expected a mapping at the top level")
    return data


def config_path(cli_path: str | None, environ: Mapping[str, str]) -> Path | None:
    if cli_path:
        return Path(cli_path)
    if environ.get("FDI_CONFIG"):
        return Path(environ["FDI_CONFIG"])
    return ETC_CONFIG if ETC_CONFIG.is_file() else None


def load_config(
    path: Path | None = None,
    environ: Mapping[str, str] | None = None,
    cli: Mapping[str, Any] | None = None,
) -> MonitorConfig:
    """Defaults, then the file, then the environment, then ``cli`` (a nested mapping)."""
    env = os.environ if environ is None else environ
    data: dict[str, Any] = read_yaml(path) if path is not None else {}
    data = _merge(data, env_overrides(env))
    if cli:
        data = _merge(data, cli)
    result: MonitorConfig = _build(MonitorConfig, data, "")
    return result


def cli_overrides(pairs: Mapping[str, str | None]) -> dict[str, Any]:
    """Dotted keys (``"link.url"``) with string values from argparse; None values are skipped."""
    table = {".".join(path): (path, typ) for path, typ in _keys(MonitorConfig).values()}
    out: dict[str, Any] = {}
    for dotted, text in pairs.items():
        if text is None:
            continue
        if dotted not in table:
            raise ConfigError(f"{dotted}: unknown key")
        path, typ = table[dotted]
        out = _merge(out, _nest(path, _convert_text(text, typ, dotted)))
    return out


def as_dict(cfg: MonitorConfig) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


__all__ = [
    "LinkConfig",
    "MetricsConfig",
    "ModelConfig",
    "MonitorConfig",
    "OutputConfig",
    "ReplayConfig",
    "as_dict",
    "cli_overrides",
    "config_path",
    "env_overrides",
    "load_config",
]
